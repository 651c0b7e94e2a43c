"""Pronunciations of the grammar's words in several English accents (issue 13, session 6).

PocketSphinx's dictionary (CMUdict) has one US pronunciation of most words ("grasp" G R AE
S P); a Scottish, Lancastrian, West Midlands or New York speaker says many of the
lexicon's words otherwise ("grasp" G R AA S P, "blue" B L AH UW, "no" N AW). espeak-ng
knows how each of its English accents says a word: :func:`accent_pronunciations` asks it
(``espeak-ng -q --ipa --sep=_ -v ACCENT``, one word a line) and maps its IPA phonemes to the
acoustic model's phones (:data:`IPA_TO_CMU`); :class:`~mirrorsim.faces.speech.Hearing`
adds the ones the dictionary does not have as alternative pronunciations ("grasp(2)").

The accents are espeak-ng's own English ones (:data:`ACCENTS`), not the voices of any
benchmark set: a person's accent is not known before they speak.
"""

from __future__ import annotations

import subprocess
from collections.abc import Iterable, Sequence

__all__ = ["ACCENTS", "IPA_TO_CMU", "ipa_to_cmu", "accent_pronunciations"]

#: espeak-ng's English accents (its ``gmw/en*`` voices).
ACCENTS = (
    "en-us",
    "en-gb",
    "en-gb-scotland",
    "en-gb-x-gbclan",
    "en-gb-x-gbcwmd",
    "en-gb-x-rp",
    "en-us-nyc",
    "en-029",
)

#: espeak-ng's IPA phonemes (as ``--sep`` separates them, stress marks removed) to the
#: phones of PocketSphinx's US English model. Vowels without a US counterpart go to the
#: nearest one (Scottish and Lancastrian monophthongs "oː", "eː" to OW, EY; the West
#: Midlands diphthongs "ʌʊ", "əu", "ei" to AW, OW, EY).
IPA_TO_CMU = {
    # consonants
    "b": "B", "d": "D", "dʒ": "JH", "f": "F", "ɡ": "G", "g": "G", "h": "HH", "j": "Y",
    "k": "K", "l": "L", "m": "M", "n": "N", "ŋ": "NG", "p": "P", "r": "R", "ɹ": "R",
    "ɾ": "D", "s": "S", "ʃ": "SH", "t": "T", "tʃ": "CH", "θ": "TH", "ð": "DH", "v": "V",
    "w": "W", "z": "Z", "ʒ": "ZH", "x": "K", "ʔ": "T", "ɬ": "L",
    # syllabic consonants
    "əl": "AH L", "ən": "AH N", "əm": "AH M", "l̩": "AH L", "n̩": "AH N",
    # vowels
    "a": "AE", "æ": "AE", "aa": "AE", "a:": "AA", "aː": "AA", "ɑ": "AA", "ɑː": "AA",
    "ɒ": "AA", "ɔ": "AO", "ɔː": "AO", "ʌ": "AH", "ə": "AH", "ɐ": "AH", "ɜ": "ER",
    "ɜː": "ER", "ɚ": "ER", "əɹ": "ER", "ɝ": "ER", "ɛ": "EH", "e": "EH", "ɛə": "EH",
    "eə": "EH", "ɛɹ": "EH R", "ɪ": "IH", "ᵻ": "IH", "i": "IY", "iː": "IY", "iə": "IY AH",
    "ɪɹ": "IH R", "ɪə": "IH AH", "ʊ": "UH", "u": "UW", "uː": "UW", "ʉ": "UW", "ʉː": "UW",
    "ʊə": "UH AH", "ʊɹ": "UH R",
    # diphthongs
    "aɪ": "AY", "ɑɪ": "AY", "əɪ": "ER", "eɪ": "EY", "eː": "EY", "ei": "EY", "ɔɪ": "OY",
    "oɪ": "OY", "aʊ": "AW", "ʌʊ": "AW", "oʊ": "OW", "əʊ": "OW", "oː": "OW", "o": "OW",
    "əu": "OW",
}  # fmt: skip


def ipa_to_cmu(phonemes: Iterable[str]) -> str | None:
    """The CMU phones of espeak-ng's IPA phonemes (stress and syllable marks dropped).

    Parameters
    ----------
    phonemes : iterable of str
        One word's phonemes as ``espeak-ng --ipa --sep=_`` separates them.

    Returns
    -------
    str or None
        Space-separated phones, or None when a phoneme is not in :data:`IPA_TO_CMU`.
    """
    out = []
    for p in phonemes:
        p = p.replace("ˈ", "").replace("ˌ", "").replace(".", "").strip()
        if not p:
            continue
        cmu = IPA_TO_CMU.get(p)
        if cmu is None:
            return None
        out.append(cmu)
    return " ".join(out) or None


def accent_pronunciations(
    words: Iterable[str], *, accents: Sequence[str] = ACCENTS, exe: str = "espeak-ng"
) -> dict[str, list[str]]:
    """How espeak-ng's accents say each word, in the acoustic model's phones.

    Parameters
    ----------
    words : iterable of str
        Single words (no spaces).
    accents : sequence of str
        espeak-ng voices (:data:`ACCENTS`).
    exe : str
        The espeak-ng program.

    Returns
    -------
    dict of str to list of str
        For each word, its distinct pronunciations (space-separated CMU phones) in the
        order the accents first gave them; a word espeak-ng says as more than one word, or
        with a phoneme :data:`IPA_TO_CMU` does not map, gets none from that accent.

    Raises
    ------
    RuntimeError
        espeak-ng fails for an accent.
    """
    words = [w for w in dict.fromkeys(words) if w and " " not in w]
    found: dict[str, list[str]] = {w: [] for w in words}
    if not words:
        return found
    for accent in accents:
        proc = subprocess.run(
            [exe, "-q", "--ipa", "--sep=_", "-v", accent],
            input="\n".join(words) + "\n",
            capture_output=True,
            text=True,
            timeout=30,
            check=False,
        )
        lines = [ln.strip() for ln in proc.stdout.splitlines() if ln.strip()]
        if proc.returncode != 0 or len(lines) != len(words):
            raise RuntimeError(
                f"espeak-ng -v {accent} --ipa gave {len(lines)} lines for {len(words)} words: "
                f"{proc.stderr[:200]}"
            )
        for word, line in zip(words, lines, strict=True):
            if " " in line:
                continue
            phones = ipa_to_cmu(line.split("_"))
            if phones and phones not in found[word]:
                found[word].append(phones)
    return found
