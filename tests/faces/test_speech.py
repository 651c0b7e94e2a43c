"""The voice: espeak-ng speaks, PocketSphinx hears; wrong WAVs are clear errors.

The closed loop skips, with the reason, where espeak-ng is not installed.
"""

from __future__ import annotations

import io
import wave

import numpy as np
import pytest

pytest.importorskip("pocketsphinx", reason="pocketsphinx is not installed")

from mirrorsim.faces import speech  # noqa: E402
from mirrorsim.io import InputError  # noqa: E402

needs_espeak = pytest.mark.skipif(
    speech.espeak_path() is None, reason="espeak-ng is not installed (apt-get install espeak-ng)"
)


@pytest.fixture(scope="module")
def hearing(world):
    return speech.Hearing(world.language.lexicon)


def _wav(rate=16000, channels=1, width=2, seconds=0.2):
    buf = io.BytesIO()
    with wave.open(buf, "wb") as w:
        w.setnchannels(channels)
        w.setsampwidth(width)
        w.setframerate(rate)
        w.writeframes(bytes(int(rate * seconds) * channels * width))
    return buf.getvalue()


def test_the_grammar_holds_the_lexicons_words_and_yes_no(world, hearing):
    g = hearing.grammar
    assert "<answer> = yes | no;" in g
    for word in world.language.lexicon.items:
        assert word in g
    assert "left of" in g and "point at" in g and hearing.unheard == ()


def test_words_the_dictionary_lacks_are_left_out(world):
    text, left_out = speech.grammar(world.language.lexicon, known={"red", "blue", "circle"})
    assert "red" in text and "yellow" not in text and "triangle" not in text
    assert {"yellow", "green", "square", "triangle"} <= set(left_out)


def test_a_wav_at_the_wrong_rate_is_a_clear_error(tmp_path, hearing):
    p = tmp_path / "answer.wav"
    p.write_bytes(_wav(rate=22050))
    with pytest.raises(InputError) as exc:
        hearing.hear(p)
    msg = str(exc.value)
    assert str(p) in msg and "22050 Hz" in msg and "expected 16000 Hz mono 16-bit" in msg
    with pytest.raises(InputError, match="2 channel"):
        speech.read_wav(_wav(channels=2), "stereo.wav")
    with pytest.raises(InputError, match="8-bit"):
        speech.read_wav(_wav(width=1), "bytes.wav")
    with pytest.raises(InputError, match="not a PCM WAV"):
        speech.read_wav(b"RIFF....nope", "junk.wav")
    with pytest.raises(InputError, match="no such WAV"):
        speech.read_wav(tmp_path / "missing.wav")


def test_silence_is_heard_as_nothing_in_the_grammar(hearing):
    heard = hearing.hear(_wav(seconds=1.0))
    assert (
        heard == ""
        or heard in ("yes", "no")
        or heard.split()[0]
        in (
            "point",
            "show",
            "grasp",
            "take",
            "pick",
            "give",
            "get",
        )
    )


def test_word_errors_is_the_edit_distance():
    assert speech.word_errors("a b c".split(), "a b c".split()) == 0
    assert speech.word_errors("a b c".split(), "a c".split()) == 1
    assert speech.word_errors("a b c".split(), "a x c d".split()) == 2
    assert speech.word_errors([], "a b".split()) == 2


@needs_espeak
def test_speak_writes_16k_mono(tmp_path):
    p = tmp_path / "q.wav"
    data = speech.speak("Is it the red circle?", p, rate=160, pitch=40)
    assert p.read_bytes() == data
    with wave.open(str(p)) as w:
        assert (w.getframerate(), w.getnchannels(), w.getsampwidth()) == (16000, 1, 2)
        pcm = np.frombuffer(w.readframes(w.getnframes()), "<i2")
    assert 0.5 < len(pcm) / 16000 < 5 and np.abs(pcm).max() > 1000


@needs_espeak
def test_closed_loop_hears_answers_and_commands(world, hearing):
    res = speech.closed_loop(
        world.language.lexicon,
        voices=("en-us+f2", "en-us+klatt"),
        rates=(140, 200),
        pitches=(35, 65),
        commands=2,
        seed=3,
        hearing=hearing,
    )
    assert len(res.utterances) == 2 * 2 * 2 * 4
    assert {u.rate for u in res.utterances} == {140, 200}
    # a guard below the goals (95 % answers, 90 % command words), which
    # benchmarks/faces_speech.py measures over its whole grid of voices, rates and pitches
    wrong = [u for u in res.utterances if u.heard != u.said]
    assert res.answers_right >= 0.85, wrong
    assert res.command_words_right >= 0.85, wrong


@needs_espeak
def test_dialogue_speech_hears_wav_lines(world, tmp_path):
    import json

    from typer.testing import CliRunner

    from mirrorsim.cli import app
    from mirrorsim.sim.shapes_render import write_png

    write_png(tmp_path / "scene.png", world.image)
    world.language.lexicon.save(tmp_path / "lexicon.json")
    said = {}
    for name, text in (
        ("cmd", "grasp the red one"),
        ("yes", "yes"),
        ("clear", "point at the blue square"),
    ):
        said[name] = tmp_path / f"{name}.wav"
        speech.speak(text, said[name], voice="en-us+f2")
    wrong = tmp_path / "wrong.wav"
    wrong.write_bytes(_wav(rate=22050))
    lines = [str(said["cmd"]), str(wrong), str(said["yes"]), str(said["clear"])]
    res = CliRunner().invoke(
        app,
        [
            "dialogue",
            "--speech",
            "--lexicon",
            str(tmp_path / "lexicon.json"),
            "--image",
            str(tmp_path / "scene.png"),
        ],
        input="\n".join(lines) + "\n",
    )
    assert res.exit_code == 0, res.output
    out = [json.loads(line) for line in res.output.splitlines() if line.startswith("{")]
    heard = [o["heard"] for o in out if "heard" in o]
    assert heard == ["grasp the red one", "yes", "point at the blue square"]
    assert "ask" in out[1]  # the robot asks about the red one, then acts on "yes"
    err = next(o for o in out if "error" in o)
    assert "line 2" in err["error"] and "22050 Hz" in err["error"] and str(wrong) in err["error"]
    acts = [o for o in out if "act" in o]
    assert [a["act"] for a in acts] == ["grasp", "point"]
