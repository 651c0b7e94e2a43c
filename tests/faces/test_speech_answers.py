"""Issue 13: while a question is pending, a sentence that is not yes or no is not an answer.

The yes / no grammar used to hear the rest of a longer sentence as silence ("is it raining
outside" as "yes" at confidence -1.0); an answer's word must now cover
:data:`~mirrorsim.faces.speech.ANSWER_COVER` of the speech the phone loop hears.
"""

from __future__ import annotations

import pytest

pytest.importorskip("pocketsphinx", reason="pocketsphinx is not installed")

from mirrorsim.faces import speech  # noqa: E402
from mirrorsim.faces.grammar import grammar_searches  # noqa: E402

needs_espeak = pytest.mark.skipif(
    speech.espeak_path() is None, reason="espeak-ng is not installed (apt-get install espeak-ng)"
)

# (sentence, voice, rate, pitch): taken as yes / no before the cover rule (heldout2 --quick)
UNRELATED = (
    ("is it raining outside", "en-gb-x-gbclan", 130, 30),
    ("see you later", "en-gb-scotland", 130, 30),
    ("switch off the radio", "en-gb-x-gbclan", 130, 70),
)


def test_the_answer_search_holds_yes_and_no_alone():
    text = "#JSGF V1.0;\npublic <utterance> = <answer> | <command>;\n<answer> = yes | no;\n"
    s = grammar_searches(text)
    assert s["any"] == text
    assert "public <utterance> = <answer>;" in s["answer"]
    assert "public <utterance> = <command>;" in s["command"]


@needs_espeak
def test_an_unrelated_sentence_is_unheard_while_yes_and_no_are_heard(world):
    lex = world.language.lexicon
    cover, before = speech.Hearing(lex), speech.Hearing(lex, answer_cover=0.0)
    for text, voice, rate, pitch in UNRELATED:
        wav = speech.speak(text, rate=rate, pitch=pitch, voice=voice)
        # without the rule the yes / no grammar takes it (so this test can fail) ...
        assert before.listen(wav, expect="answer").text in speech.YES_NO, text
        # ... with it the sentence is unheard: the dialogue asks again
        heard = cover.listen(wav, expect="answer")
        assert heard.text == "", (text, heard)
        for answer in speech.YES_NO:
            wav = speech.speak(answer, rate=rate, pitch=pitch, voice=voice)
            assert cover.listen(wav, expect="answer").text == answer, (answer, voice)
