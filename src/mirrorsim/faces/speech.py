"""A voice for the robot: espeak-ng speaks, PocketSphinx hears (issue 13).

:func:`speak` writes what the robot says as a 16 kHz mono 16-bit WAV with espeak-ng (its
22.05 kHz output resampled by :func:`scipy.signal.resample_poly`); :class:`Hearing` decodes
such a WAV with PocketSphinx and the English model the ``pocketsphinx`` package ships,
restricted to a JSGF grammar (:func:`grammar`) built from the lexicon's words: yes / no, or
a command "VERB [the] [SIZE] [COLOUR] [SHAPE | one | object] [RELATION [the] NOUN PHRASE]"
with the verbs of :data:`mirrorsim.language.dialogue.VERBS`. Words that the pronouncing
dictionary does not hold cannot be heard and are listed (:attr:`Hearing.unheard`).

Before decoding, a noise floor (:data:`NOISE_FLOOR`, Gaussian, seeded) is added to the
samples: a synthesiser's pauses (and a browser's noise gate) are exact digital zeros, which
no microphone the acoustic model was trained on produces; on them the decoder lost words and
whole utterances. Each hypothesis gets a confidence (:attr:`Heard.confidence`): the mean log
likelihood ratio per frame (10 ms) of the grammar's path against an unconstrained phone loop
(the ``en-us-phone.lm.bin`` the package ships), the "garbage model" of keyword spotting; an
utterance below :data:`REJECT_BELOW` is rejected (heard as nothing: the dialogue then asks
to say it again) rather than taken as the grammar's nearest sentence; a command heard
unsurely (under :data:`SURE_ABOVE`, not under :data:`ASK_ABOVE`) is asked back instead
(:attr:`Heard.ask`). The grammar's words also get the pronunciations of espeak-ng's English
accents (:mod:`mirrorsim.faces.pronounce`).

:func:`closed_loop` is the test of the pair: espeak-ng says answers and commands at several
rates, pitches and voices, PocketSphinx hears them, and the rates of words heard right are
counted (``benchmarks/faces_speech.py``; ``tests/faces/test_speech.py``).

A WAV that is not 16 kHz mono 16-bit PCM is an :class:`~mirrorsim.io.InputError` naming the
file and what it is.

The grammar (:mod:`mirrorsim.faces.grammar`) and the closed loop
(:mod:`mirrorsim.faces.closed_loop`) are modules of their own; their names are importable
from here as before.
"""

from __future__ import annotations

import io
import json
import math
import shutil
import subprocess
import wave
from collections.abc import Callable, Iterable, Iterator, Sequence
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from mirrorsim.faces.grammar import (
    RELATIONS,
    SPOKEN_VERBS,
    YES_NO,
    grammar,
    grammar_searches,
    lexicon_words,
    sentences,
)
from mirrorsim.faces.pronounce import ACCENTS
from mirrorsim.io import InputError

_sentences = sentences  # the name the tests and earlier callers use

__all__ = [
    "RATE",
    "espeak_path",
    "speak",
    "read_wav",
    "grammar",
    "Hearing",
    "Heard",
    "NOISE_FLOOR",
    "REJECT_BELOW",
    "ANSWER_REJECT_BELOW",
    "ASK_ABOVE",
    "SURE_ABOVE",
    "WARPS",
    "Utterance",
    "LoopResult",
    "loop_rates",
    "closed_loop",
    "word_errors",
    "commands_of",
    "speech_lines",
    "speech_dialogue",
    "print_json_line",
]

#: The sample rate of the acoustic model (Hz).
RATE = 16_000
#: The noise floor added before decoding (standard deviation, in 16-bit steps: -72 dBFS).
#: Chosen on the development voices (the WAVs of ``benchmarks/faces_speech.py --set dev``),
#: where every floor from 2 to 32 steps heard 98.3-99.5 % of the command words (none: 82.3 %).
NOISE_FLOOR = 8.0
#: Utterances whose confidence (mean log likelihood ratio per frame of the grammar's path
#: against the phone loop, nats) is below this are rejected. Chosen on the development set:
#: it rejected 2 of its 144 utterances in the grammar (both heard right) and 10 of the 32
#: out-of-grammar ones that had a path (16 more had none).
REJECT_BELOW = -4.6
#: The threshold for answers (heard with the yes / no grammar while a question is pending,
#: and the person's reply to a command asked back). Session 6: on the development voices the
#: answers rejected at -4.6 were all at 220 words/min, with confidences -4.65..-4.83; no
#: answer of any development run was heard as the other one. Lower than a command's, so it
#: takes more of what is not an answer: see docs/faces.md (in the yes / no grammar, 21 of 55
#: out-of-grammar sentences were taken as yes or no at -4.6, 23 at -5.0).
ANSWER_REJECT_BELOW = -5.0
#: An answer's word covers this share of the phone loop's speech frames (else the rest was
#: heard as silence). heldout2 --quick: answers 0.91-1.18, other sentences heard 0.08-0.33.
ANSWER_COVER = 0.6
_FILLERS = {"<s>", "</s>", "<sil>", "SIL", "[NOISE]", "[SPEECH]", "+NSN+", "+SPN+"}
#: A command whose confidence is under :data:`REJECT_BELOW` but not under this is asked
#: back ("Did you say: grasp the red circle?") rather than dropped: :attr:`Heard.ask`. The
#: person's yes or no is heard with the answer grammar, which hears yes / no more surely
#: than a whole command (session 6: on the development sets the right sentence was the
#: grammar's path for most commands rejected at -4.6..-6.5, and few distractors reached a
#: whole sentence at all).
ASK_ABOVE = -6.5
#: A command taken (confidence not under :data:`REJECT_BELOW`) but under this is asked back
#: too where the dialogue can ask (:attr:`Heard.ask`; :meth:`Hearing.hear`, which the page
#: uses, still takes it). Session 6: with the accents' pronunciations more wrong commands
#: passed -4.6 on ``heldout2`` (23 of 216 taken wrong against 13), 16 of the 23 under -4.0.
SURE_ABOVE = -4.0
#: Frequency warps (PocketSphinx's ``inverse_linear`` front end: a warp ``a`` maps a
#: frequency f to f / a) tried on every utterance: vocal-tract-length normalisation. The
#: warp whose unconstrained phone loop scores best is the one the grammar is heard at
#: (maximum-likelihood warp choice: the grammar plays no part in it, so it does not favour
#: taking a sentence). Chosen in session 5 on the development voices (``dev`` and the old
#: ``heldout`` sets of ``benchmarks/faces_speech.py``); ``(1.0,)`` hears unwarped.
WARPS = (0.9, 1.0, 1.1)


def espeak_path() -> str | None:
    """The espeak-ng program, or None when it is not installed."""
    return shutil.which("espeak-ng")


def speak(
    text: str,
    path: Path | None = None,
    *,
    rate: int = 175,
    pitch: int = 50,
    voice: str = "en-us",
) -> bytes:
    """Say ``text`` with espeak-ng; returns (and writes to ``path``) a 16 kHz mono WAV.

    Parameters
    ----------
    text : str
    path : Path, optional
    rate : int
        Words per minute (espeak-ng ``-s``, 80..450).
    pitch : int
        0..99 (``-p``).
    voice : str
        An espeak-ng voice, e.g. ``en-us``, ``en-gb``, ``en-us+f3``.

    Raises
    ------
    RuntimeError
        espeak-ng is not installed or fails.
    """
    from scipy.signal import resample_poly

    exe = espeak_path()
    if exe is None:
        raise RuntimeError("espeak-ng is not installed (apt-get install espeak-ng)")
    proc = subprocess.run(
        [exe, "--stdout", "-s", str(rate), "-p", str(pitch), "-v", voice, text],
        capture_output=True,
        timeout=30,
        check=False,
    )
    if proc.returncode != 0 or not proc.stdout:
        raise RuntimeError(f"espeak-ng failed: {proc.stderr.decode(errors='replace')[:200]}")
    with wave.open(io.BytesIO(proc.stdout)) as w:
        src = w.getframerate()
        pcm = np.frombuffer(w.readframes(w.getnframes()), dtype="<i2").astype(float)
    g = np.gcd(src, RATE)
    out = np.clip(resample_poly(pcm, RATE // g, src // g), -32768, 32767).astype("<i2")
    buf = io.BytesIO()
    with wave.open(buf, "wb") as w:
        w.setnchannels(1)
        w.setsampwidth(2)
        w.setframerate(RATE)
        w.writeframes(out.tobytes())
    data = buf.getvalue()
    if path is not None:
        from mirrorsim.io import atomic_write

        with atomic_write(path, "wb") as fh:
            fh.write(data)
    return data


def read_wav(source: Path | bytes, name: str | None = None) -> bytes:
    """The 16-bit samples of a 16 kHz mono PCM WAV (a path or the file's bytes).

    Raises
    ------
    InputError
        Not a WAV, or another rate, channel count or sample width: the message names the
        file, what it is and how to convert it.
    """
    label = name or (str(source) if isinstance(source, Path) else "<wav>")
    try:
        fh = wave.open(str(source) if isinstance(source, Path) else io.BytesIO(source), "rb")
    except FileNotFoundError:
        raise InputError("no such WAV file", path=label) from None
    except (wave.Error, EOFError) as exc:
        raise InputError(f"not a PCM WAV file: {exc}", path=label) from None
    with fh:
        rate, ch, width = fh.getframerate(), fh.getnchannels(), fh.getsampwidth()
        if (rate, ch, width) != (RATE, 1, 2):
            raise InputError(
                f"the WAV is {rate} Hz, {ch} channel(s), {8 * width}-bit; expected {RATE} Hz "
                f"mono 16-bit (convert: sox IN.wav -r {RATE} -c 1 -b 16 OUT.wav)",
                path=label,
                field="sample rate" if rate != RATE else "channels",
            )
        return fh.readframes(fh.getnframes())


class Heard(NamedTuple):
    """What :meth:`Hearing.listen` heard in one WAV.

    Attributes
    ----------
    text : str
        The words taken ("" when nothing in the grammar was heard or the hypothesis was
        rejected).
    confidence : float
        Mean log likelihood ratio per frame (nats) of the grammar's path against the phone
        loop (<= 0 but for search error; ``-inf`` when the grammar found no path).
    hypothesis : str
        The grammar's best path, rejected or not ("" when it found none). One that is not a
        whole sentence of the grammar (the path did not reach its end) is rejected, unless
        it is one before its last word (then that sentence is taken).
    warp : float
        The frequency warp the utterance was heard at (see :data:`WARPS`).
    ask : bool
        The hypothesis is a whole command heard unsurely (its confidence in
        [:data:`ASK_ABOVE`, :data:`SURE_ABOVE`)): ask the person whether it is what they said
        (:func:`speech_lines`, :func:`closed_loop`) rather than drop it (under
        :data:`REJECT_BELOW`) or act on it (above; ``text`` holds it there, as
        :meth:`Hearing.hear` takes it).
    """

    text: str
    confidence: float
    hypothesis: str
    warp: float = 1.0
    ask: bool = False

    @property
    def rejected(self) -> bool:
        """A hypothesis was found but its confidence was too low to take it."""
        return bool(self.hypothesis) and not self.text


class Hearing:
    """PocketSphinx restricted to the lexicon's grammar, with a confidence and rejection.

    Parameters
    ----------
    lexicon : Lexicon
    noise_floor : float
        Standard deviation of the Gaussian noise added to the samples before decoding
        (16-bit steps; 0 adds none). See :data:`NOISE_FLOOR`.
    reject_below : float
        Confidence under which a command is rejected (``-inf`` takes every one).
    answer_reject_below : float
        The same for answers (``expect="answer"``; :data:`ANSWER_REJECT_BELOW`).
    answer_cover : float
        The share of the phone loop's speech frames an answer's word must cover
        (:data:`ANSWER_COVER`; 0 takes an answer however long the sentence).
    seed : int
        Seeds the noise floor: each utterance draws from ``default_rng(seed)``, so two new
        Hearings hear a WAV alike. The decoder's cepstral mean adapts over the utterances it
        hears (resetting it with ``set_cmn`` did not make a rehearing identical), so a WAV
        heard after others can score slightly differently (confidence -3.07 against -3.08).
    warps : sequence of float
        The frequency warps tried on each utterance (:data:`WARPS`; one decoder each, each
        decoding the utterance's phone loop: the cost grows with their number).
    ask_above, sure_above : float
        Commands with a confidence in [ask_above, sure_above) are asked back
        (:attr:`Heard.ask`; ``ask_above=inf`` asks none back). See :data:`ASK_ABOVE`,
        :data:`SURE_ABOVE`.
    accents : sequence of str
        espeak-ng accents whose pronunciations of the grammar's words are added to the
        dictionary's (:func:`~mirrorsim.faces.pronounce.accent_pronunciations`; empty: the
        dictionary's alone, as before session 6). Without espeak-ng none are added; the
        ones added are :attr:`variants` (``("grasp", "G R AA S P")``, ...).
    """

    def __init__(
        self,
        lexicon: Any,
        *,
        noise_floor: float = NOISE_FLOOR,
        reject_below: float = REJECT_BELOW,
        answer_reject_below: float = ANSWER_REJECT_BELOW,
        answer_cover: float = ANSWER_COVER,
        seed: int = 0,
        warps: Sequence[float] = WARPS,
        ask_above: float = ASK_ABOVE,
        sure_above: float = SURE_ABOVE,
        accents: Sequence[str] = ACCENTS,
    ) -> None:
        import os

        import pocketsphinx as ps

        if not (noise_floor >= 0 and math.isfinite(noise_floor)):
            raise ValueError(f"noise_floor must be a finite number >= 0, not {noise_floor!r}")
        self.warps = tuple(float(a) for a in warps)
        if not self.warps or not all(0.5 <= a <= 2.0 for a in self.warps):
            raise ValueError(f"warps must be one or more numbers in [0.5, 2], not {warps!r}")
        self.noise_floor = float(noise_floor)
        self.reject_below = float(reject_below)
        self.answer_reject_below = float(answer_reject_below)
        self.answer_cover = float(answer_cover)
        self.ask_above = float(ask_above)
        self.sure_above = float(sure_above)
        self.seed = int(seed)
        ps.set_loglevel("FATAL")
        lookup = ps.Decoder(samprate=RATE, lm=None, loglevel="FATAL")  # the dictionary
        words = (
            {w for ws in lexicon_words(lexicon).values() for phrase in ws for w in phrase.split()}
            | {w for p in SPOKEN_VERBS for w in p.split()}
            | set(YES_NO)
        )
        words |= {w for ps_ in RELATIONS.values() for p in ps_ for w in p.split()}
        words |= {"the", "one", "object"}
        known = {w for w in words if lookup.lookup_word(w) is not None}
        self.variants = _variants(lookup, known, accents)
        del lookup
        text, self.unheard = grammar(lexicon, known)
        self.grammar = text
        searches = grammar_searches(text)  # the garbage model (phones) below scores a path
        self._whole = {name: sentences(jsgf) for name, jsgf in searches.items()}
        phones = os.path.join(ps.get_model_path(), "en-us-phone.lm.bin")
        self._decoders = []
        for a in self.warps:
            d = ps.Decoder(
                samprate=RATE,
                lm=None,
                loglevel="FATAL",
                warp_type="inverse_linear",
                warp_params=repr(a),
            )
            for word, phones in self.variants:
                d.add_word(_word_variant(d, word), phones, False)
            for name, jsgf in searches.items():
                d.add_jsgf_string(name, jsgf)
            d.add_allphone_file("phones", phones)
            self._decoders.append(d)

    def _samples(self, source: Path | bytes, name: str | None) -> bytes:
        pcm = read_wav(source, name)
        if self.noise_floor == 0 or not pcm:
            return pcm
        x = np.frombuffer(pcm, dtype="<i2").astype(float)
        x += np.random.default_rng(self.seed).normal(0.0, self.noise_floor, x.shape)
        return np.clip(np.round(x), -32768, 32767).astype("<i2").tobytes()

    def _decode(self, search: str, pcm: bytes, d: Any) -> tuple[str, float | None]:
        """The best sentence of a search and its acoustic log likelihood (nats), or ("", None)."""
        d.activate_search(search)
        d.start_utt()
        d.process_raw(pcm, full_utt=True)
        d.end_utt()
        hyp = d.hyp()
        if hyp is None:
            return "", None
        # the segments' acoustic scores come as probabilities (scaled per frame alike in
        # both searches, so their ratio is the likelihood ratio); a floor keeps log finite
        ascr = sum(math.log(max(seg.ascore, 1e-300)) for seg in d.seg())
        return " ".join(hyp.hypstr.split()), ascr

    def listen(self, source: Path | bytes, name: str | None = None, expect: str = "any") -> Heard:
        """Hear a 16 kHz mono WAV: the words taken, the confidence and the hypothesis.

        Parameters
        ----------
        source : Path or bytes
            The WAV file or its bytes.
        name : str, optional
            The WAV's name in error messages.
        expect : {"any", "answer", "command"}
            ``"answer"``: yes / no only (a question is pending).

        Raises
        ------
        InputError
            Not a 16 kHz mono 16-bit PCM WAV.
        """
        if expect not in ("any", "answer", "command"):
            raise ValueError(f"expect must be 'any', 'answer' or 'command', not {expect!r}")
        pcm = self._samples(source, name)
        # the warp whose phone loop scores best (vocal-tract-length normalisation)
        free, d, warp, speech = None, self._decoders[0], self.warps[0], 0
        for a, dec in zip(self.warps, self._decoders, strict=True):
            _, score = self._decode("phones", pcm, dec)
            if score is not None and (free is None or score > free):
                free, d, warp, speech = score, dec, a, _speech_frames(dec)
        text, ascr = self._decode(expect, pcm, d)
        whole = self._whole[expect]
        if ascr is not None and not whole.fullmatch(text + " "):
            # a path that went one word on into the trailing noise ("grasp the red one
            # right"): the whole sentence before that word (on the development set this
            # took 97.8 % of the command words against 96.4 %, no more wrong ones)
            head = text.rsplit(" ", 1)[0]
            if " " in text and whole.fullmatch(head + " "):
                text = head
        if ascr is None or not whole.fullmatch(text + " "):
            return Heard("", -math.inf, text, warp)
        frames = max(d.n_frames(), 1)
        confidence = (ascr - (ascr if free is None else free)) / frames
        floor = self.answer_reject_below if expect == "answer" else self.reject_below
        taken = text if confidence >= floor else ""
        if expect == "answer" and _speech_frames(d) < self.answer_cover * speech:
            taken = ""  # a longer sentence, its rest heard as silence
        ask = (
            expect != "answer"
            and text not in YES_NO
            and self.ask_above <= confidence < max(self.sure_above, floor)
        )
        return Heard(taken, confidence, text, warp, ask)

    def hear(self, source: Path | bytes, name: str | None = None, expect: str = "any") -> str:
        """The words heard in a 16 kHz mono WAV ("" when nothing in the grammar was heard, or
        the hypothesis was rejected: see :meth:`listen`).

        ``expect`` is ``"answer"`` (yes / no: a question is pending), ``"command"`` or
        ``"any"``.
        """
        return self.listen(source, name, expect).text


def _speech_frames(d: Any) -> int:
    """Frames of the decoder's last path in words or phones, not silence or noise fillers."""
    segs = d.seg() or ()
    return sum(g.end_frame - g.start_frame + 1 for g in segs if g.word not in _FILLERS)


def _variants(lookup: Any, words: Iterable[str], accents: Sequence[str]) -> tuple:
    """The accents' pronunciations of ``words`` that the dictionary does not hold."""
    from mirrorsim.faces.pronounce import accent_pronunciations

    if not accents or espeak_path() is None:
        return ()
    out = []
    for word, prons in accent_pronunciations(sorted(words), accents=accents).items():
        have = _pronunciations(lookup, word)
        out.extend((word, p) for p in prons if p not in have)
    return tuple(out)


def _pronunciations(d: Any, word: str) -> list[str]:
    """The dictionary's pronunciations of a word (``word``, ``word(2)``, ...)."""
    out, k = [], 1
    while (p := d.lookup_word(word if k == 1 else f"{word}({k})")) is not None:
        out.append(p)
        k += 1
    return out


def _word_variant(d: Any, word: str) -> str:
    """The name of a word's next alternative pronunciation in a decoder (``grasp(2)``)."""
    return f"{word}({len(_pronunciations(d, word)) + 1})"


def speech_lines(
    lines: Iterable[str],
    hearing: Hearing,
    pending: Callable[[], bool],
    emit: Callable[[dict[str, Any]], None],
    say: Callable[[dict[str, Any]], None] | None = None,
) -> Iterator[str]:
    """The dialogue's JSON Lines from spoken input: each line a WAV file's path (or text).

    A line naming a ``.wav`` file is heard (as an answer while ``pending()``, else as a
    command) and ``{"heard": ..., "wav": ...}`` is emitted first; a line that is already a
    JSON message passes unchanged; other text is taken as typed. A bad WAV is emitted as
    ``{"error": ...}`` and the session goes on.

    A command heard unsurely (:attr:`Heard.ask`) is asked back: ``{"say": "Did you say:
    ...?", "confirm": sentence}`` is emitted (and given to ``say``, which speaks it), and
    the next line is heard as yes or no (a WAV or typed): yes passes the command on, no or
    anything else asks to say it again; a JSON line passes unchanged and drops the question.
    """
    again = {"say": "I did not catch that. Please say it again."}

    def robot(reply: dict[str, Any]) -> None:
        emit(reply)
        if say is not None:
            say(reply)

    confirm: str | None = None
    for lineno, raw in enumerate(lines, start=1):
        text = raw.strip()
        if not text:
            continue
        if text.startswith("{"):
            confirm = None
            yield text
            continue
        wav = text.lower().endswith(".wav")
        if confirm is not None:
            answer = text.lower()
            if wav:
                try:
                    answer = hearing.hear(Path(text), expect="answer")
                except InputError as exc:
                    emit({"error": f"line {lineno}: {exc}"})
                    continue
                emit({"heard": answer, "wav": text})
            command, confirm = confirm, None
            if answer == "yes":
                yield json.dumps({"say": command})
            else:
                robot(again)
            continue
        if wav:
            expect = "answer" if pending() else "command"
            try:
                heard = hearing.listen(Path(text), expect=expect)
            except InputError as exc:
                emit({"error": f"line {lineno}: {exc}"})
                continue
            emit({"heard": heard.text, "wav": text})
            if heard.ask:
                confirm = heard.hypothesis
                robot({"say": f"Did you say: {confirm}?", "confirm": confirm})
                continue
            if not heard.text:
                robot(again)
                continue
            text = heard.text
        yield json.dumps({"answer": text} if pending() else {"say": text})


def speech_dialogue(
    language: Any,
    lines: Iterable[str],
    emit: Callable[[dict[str, Any]], None],
    *,
    sure: float,
    on_learn: Callable[[Any], Any] | None = None,
    image_size: tuple[int, int] | None = None,
    say: Callable[[dict[str, Any]], None] | None = None,
) -> Any:
    """``mirrorsim dialogue --speech``: :func:`~mirrorsim.language.dialogue.run_jsonl` with
    spoken input (:func:`speech_lines`) and the robot's words said by ``say`` (espeak-ng).

    Whether a question is pending is read from the replies as they are emitted: an
    ``"ask"`` leaves one pending, an ``"act"`` or a ``"say"`` none, an ``"error"`` changes
    nothing (as :func:`~mirrorsim.language.dialogue.respond` behaves).
    """
    from mirrorsim.language.dialogue import run_jsonl

    hearing = Hearing(language.lexicon)
    asked = [False]

    def on_reply(reply: dict[str, Any]) -> None:
        if "ask" in reply:
            asked[0] = True
        elif "act" in reply or ("say" in reply and "error" not in reply):
            asked[0] = False
        if say is not None:
            say(reply)

    return run_jsonl(
        language,
        speech_lines(lines, hearing, lambda: asked[0], emit, say),
        emit,
        sure=sure,
        on_reply=on_reply,
        on_learn=on_learn,
        image_size=image_size,
    )


def print_json_line(reply: dict[str, Any]) -> None:
    """Write one reply as a JSON line to standard output and flush it."""
    import sys

    sys.stdout.write(json.dumps(reply) + "\n")
    sys.stdout.flush()


# the closed loop lives in its own module (it imports this one); its names stay importable here
from mirrorsim.faces.closed_loop import (  # noqa: E402
    LoopResult,
    Utterance,
    closed_loop,
    commands_of,
    loop_rates,
    word_errors,
)
