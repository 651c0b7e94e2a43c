"""The page in a real browser: the system's Chromium driven by Playwright over 127.0.0.1.

Skipped, with the reason, where Playwright or Chromium is missing or cannot start.
"""

from __future__ import annotations

import os
import shutil

import numpy as np
import pytest

from mirrorsim.faces.world import DEMO_LAYOUT

CHROMIUM = os.environ.get("MIRRORSIM_CHROMIUM", "/usr/bin/chromium")


@pytest.fixture(scope="module")
def playwright():
    """One Playwright per module: its sync API runs an event loop, so never two at once."""
    sync_api = pytest.importorskip("playwright.sync_api", reason="playwright is not installed")
    if not (os.path.exists(CHROMIUM) or shutil.which(CHROMIUM)):
        pytest.skip(f"no Chromium at {CHROMIUM} (apt-get install chromium)")
    with sync_api.sync_playwright() as pw:
        yield pw


def _launch(pw, args):
    try:
        return pw.chromium.launch(executable_path=CHROMIUM, args=args, headless=True)
    except Exception as exc:  # any launch failure is a reason to skip, not a failure
        pytest.skip(f"Chromium at {CHROMIUM} cannot start: {str(exc)[:200]}")


@pytest.fixture(scope="module")
def browser(playwright):
    b = _launch(playwright, ["--no-sandbox", "--disable-gpu"])
    yield b
    b.close()


def test_page_shows_scene_dialogue_bars_and_lexicon(browser, app, world, tmp_path):
    import cv2

    from mirrorsim.faces.load import serve_in_thread

    with serve_in_thread(app) as address:
        page = browser.new_page(viewport={"width": 1400, "height": 900})
        page.goto(f"http://{address}/")
        page.wait_for_selector("#overlay polygon.outline", timeout=15_000)
        assert page.locator("#overlay polygon.outline").count() == len(DEMO_LAYOUT)
        labels = page.locator("#overlay text.label").all_text_contents()
        assert any("red circle" in t for t in labels) and len(labels) == len(DEMO_LAYOUT)
        words = page.locator("#lexicon li").count()
        assert words == len(world.language.lexicon.items) + len(world.language.lexicon.spatial)
        assert page.locator("#lexicon .swatch").count() >= 4
        assert page.locator("#bars .bar-row").count() == world.repertoire.n_models
        # a vague command: the robot asks and points; "yes" settles it
        page.fill("#command", "grasp the red one")
        page.click("#send")
        page.wait_for_selector("#pointing line", timeout=10_000)
        page.wait_for_function("!document.getElementById('yes').disabled", timeout=10_000)
        assert "Is it" in page.locator("#log").inner_text()
        page.click("#yes")
        page.wait_for_selector("#overlay polygon.acted", timeout=10_000)
        assert "I grasp" in page.locator("#log").inner_text()
        # the recording plays: the bars move and the goal is decided
        page.click("#play")
        page.wait_for_function(
            "document.getElementById('decision').textContent.includes('goal:')", timeout=30_000
        )
        assert "cup-B" in page.locator("#decision").inner_text()
        widths = page.eval_on_selector_all(
            "#bars .bar > div", "els => els.map(e => parseFloat(e.style.width) || 0)"
        )
        assert max(widths) > 50.0
        shot = tmp_path / "page.png"
        page.screenshot(path=str(shot), full_page=True)
        box = page.locator("#scene-image").bounding_box()
        page.close()
    img = cv2.imread(str(shot))
    assert img is not None
    x0, y0 = int(box["x"]), int(box["y"])
    scene = img[y0 : y0 + int(box["height"]), x0 : x0 + int(box["width"])]
    # a non-blank scene: the table's shading and the coloured objects, not one flat colour
    assert scene.shape[0] > 400 and scene.std() > 10.0
    hsv = cv2.cvtColor(scene, cv2.COLOR_BGR2HSV)
    assert (hsv[..., 1] > 120).mean() > 0.03  # saturated pixels: the coloured shapes
    keep = os.environ.get("MIRRORSIM_SCREENSHOT")
    if keep:
        shutil.copy(shot, keep)
    assert np.isfinite(scene).all()


def test_page_hears_a_spoken_command_through_the_microphone(playwright, app, tmp_path):
    """Chromium's fake microphone plays a WAV that espeak-ng said; the page records it,
    resamples it to 16 kHz and the server hears the command."""
    import wave

    from mirrorsim.faces import speech
    from mirrorsim.faces.load import serve_in_thread

    if speech.espeak_path() is None:
        pytest.skip("espeak-ng is not installed (apt-get install espeak-ng)")
    said = tmp_path / "said.wav"
    pcm = speech.read_wav(speech.speak("point at the blue square", voice="en-us+f2"))
    silence = bytes(2 * 16000)
    with wave.open(str(said), "wb") as w:
        w.setnchannels(1), w.setsampwidth(2), w.setframerate(16000)
        w.writeframes(silence[: 2 * 4000] + pcm + silence * 3)
    seconds = len(pcm) / 32000 + 0.25 + 0.6
    flags = [
        "--no-sandbox",
        "--use-fake-ui-for-media-stream",
        "--use-fake-device-for-media-stream",
        f"--use-file-for-fake-audio-capture={said}",
    ]
    b = _launch(playwright, flags)
    try:
        with serve_in_thread(app) as address:
            page = b.new_page()
            page.goto(f"http://{address}/")
            page.wait_for_selector("#overlay polygon.outline", timeout=15_000)
            page.hover("#talk")
            page.mouse.down()
            page.wait_for_timeout(int(1000 * seconds))
            page.mouse.up()
            page.wait_for_function(
                "document.getElementById('log').textContent.includes('(heard')", timeout=60_000
            )
            text = page.locator("#log").inner_text()
    finally:
        b.close()
    assert "(heard) point at the blue square" in text, text
    assert "I point the blue square" in text
