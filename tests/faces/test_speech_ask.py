"""The voice, session 6: the accents' pronunciations and commands asked back.

Tests that speak or ask espeak-ng for phonemes skip, with the reason, where it is not
installed.
"""

from __future__ import annotations

import json
import math

import pytest

pytest.importorskip("pocketsphinx", reason="pocketsphinx is not installed")

from mirrorsim.faces import pronounce, speech  # noqa: E402

needs_espeak = pytest.mark.skipif(
    speech.espeak_path() is None, reason="espeak-ng is not installed (apt-get install espeak-ng)"
)


def test_ipa_phonemes_map_to_the_models_phones():
    assert pronounce.ipa_to_cmu(["ɡ", "ɹ", "ˈɑː", "s", "p"]) == "G R AA S P"
    assert pronounce.ipa_to_cmu(["s", "ˈɜː", "k", "əl"]) == "S ER K AH L"
    assert pronounce.ipa_to_cmu(["n", "ˈʌʊ"]) == "N AW"
    assert pronounce.ipa_to_cmu(["ʘ", "a"]) is None  # a click: no phone of the model
    assert pronounce.ipa_to_cmu(["ˈ"]) is None


@needs_espeak
def test_espeak_ngs_accents_give_the_words_other_pronunciations():
    got = pronounce.accent_pronunciations(["grasp", "no", "pick up"])
    assert "pick up" not in got  # single words only
    assert got["grasp"][0] == "G R AE S P"  # en-us first: the dictionary's own
    assert "G R AA S P" in got["grasp"]  # the broad a of the British accents
    assert "N AW" in got["no"]  # West Midlands
    with pytest.raises(RuntimeError, match="nosuchvoice"):
        pronounce.accent_pronunciations(["no"], accents=("nosuchvoice",))


@needs_espeak
def test_the_hearing_adds_the_variants_the_dictionary_lacks(world):
    lex = world.language.lexicon
    hearing = speech.Hearing(lex, warps=(1.0,))
    assert ("grasp", "G R AA S P") in hearing.variants
    assert ("grasp", "G R AE S P") not in hearing.variants  # the dictionary's already
    assert speech.Hearing(lex, warps=(1.0,), accents=()).variants == ()


@needs_espeak
def test_an_unsure_command_is_asked_back_and_an_answer_never(world):
    lex = world.language.lexicon
    wav = speech.speak("point at the red circle", voice="en-us", rate=160)
    # every hypothesis under the threshold: a whole command is asked back
    unsure = speech.Hearing(
        lex, warps=(1.0,), reject_below=math.inf, answer_reject_below=math.inf, ask_above=-math.inf
    )
    h = unsure.listen(wav, expect="command")
    assert h.text == "" and h.ask and h.hypothesis == "point at the red circle"
    yes = speech.speak("yes", voice="en-us", rate=160)
    a = unsure.listen(yes, expect="answer")
    assert a.hypothesis == "yes" and a.text == "" and not a.ask
    # taken (the page acts on it) and still asked back where the dialogue can ask
    taken = speech.Hearing(lex, warps=(1.0,), sure_above=math.inf).listen(wav, expect="command")
    assert taken.text == "point at the red circle" and taken.ask
    assert not speech.Hearing(lex, warps=(1.0,), sure_above=-math.inf).listen(wav).ask
    # a floor above its confidence: rejected, not asked
    strict = speech.Hearing(lex, warps=(1.0,), reject_below=math.inf, ask_above=h.confidence + 1)
    s = strict.listen(wav, expect="command")
    assert s.rejected and not s.ask


class _Unsure:
    """A hearing that hears every WAV as an unsure "grasp the red circle" (or its answer)."""

    def __init__(self, answer):
        self.answer = answer
        self.heard = []

    def listen(self, path, name=None, expect="any"):
        self.heard.append((str(path), expect))
        return speech.Heard("", -5.0, "grasp the red circle", 1.0, True)

    def hear(self, path, name=None, expect="any"):
        self.heard.append((str(path), expect))
        return self.answer


@pytest.mark.parametrize(("answer", "passed"), [("yes", True), ("no", False), ("", False)])
def test_speech_lines_ask_an_unsure_command_back(answer, passed):
    out, said = [], []
    hearing = _Unsure(answer)
    lines = list(
        speech.speech_lines(
            ["cmd.wav", "reply.wav"], hearing, lambda: False, out.append, said.append
        )
    )
    assert out[0] == {"heard": "", "wav": "cmd.wav"}
    assert out[1] == {
        "say": "Did you say: grasp the red circle?",
        "confirm": "grasp the red circle",
    }
    assert said[0] == out[1]
    assert hearing.heard == [("cmd.wav", "command"), ("reply.wav", "answer")]
    if passed:
        assert lines == [json.dumps({"say": "grasp the red circle"})]
    else:
        assert lines == [] and said[-1]["say"].startswith("I did not catch that")


def test_a_typed_answer_or_a_json_line_ends_the_question():
    out = []
    typed = list(speech.speech_lines(["a.wav", "yes"], _Unsure("no"), lambda: False, out.append))
    assert typed == [json.dumps({"say": "grasp the red circle"})]
    msg = json.dumps({"say": "point at the blue square"})
    dropped = list(
        speech.speech_lines(["a.wav", msg, "yes"], _Unsure("no"), lambda: False, out.append)
    )
    assert dropped == [msg, json.dumps({"say": "yes"})]


class _AskAll(speech.Hearing):
    """Hears answers as Hearing does, and asks every command or distractor with a path back."""

    def listen(self, source, name=None, expect="any"):
        h = super().listen(source, name, expect)
        if expect == "answer" or not h.hypothesis:
            return h
        return h._replace(text="", ask=True)


@needs_espeak
def test_the_closed_loop_asks_back_and_counts_the_first_hearing_apart(world):
    lex = world.language.lexicon
    unsure = _AskAll(lex, warps=(1.0,))
    grid = {"voices": ("en-us",), "rates": (160,), "pitches": (50,), "commands": 2, "seed": 3}
    res = speech.closed_loop(lex, hearing=unsure, distractors=("open the window",), **grid)
    cmds = [u for u in res.utterances if u.kind == "command"]
    assert all(u.asked for u in cmds) and res.commands_asked >= 2 / 3
    assert res.command_words_right > 0.5  # the person's yes took them
    first = speech.loop_rates(res.utterances, ask_back=False)
    assert first.command_words_right == 0.0 and first.command_words_unheard == 1.0
    assert res.distractors_refused == 1.0  # asked back or not, the person says no
    dropped = speech.closed_loop(lex, hearing=unsure, ask_back=False, **grid)
    assert dropped.command_words_right == 0.0 and dropped.commands_asked == 0.0
