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
to say it again) rather than taken as the grammar's nearest sentence.

:func:`closed_loop` is the test of the pair: espeak-ng says answers and commands at several
rates, pitches and voices, PocketSphinx hears them, and the rates of words heard right are
counted (``benchmarks/faces_speech.py``; ``tests/faces/test_speech.py``).

A WAV that is not 16 kHz mono 16-bit PCM is an :class:`~mirrorsim.io.InputError` naming the
file and what it is.
"""

from __future__ import annotations

import io
import json
import math
import re
import shutil
import subprocess
import wave
from collections.abc import Callable, Iterable, Iterator, Sequence
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from mirrorsim.io import InputError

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
    "Utterance",
    "LoopResult",
    "loop_rates",
    "closed_loop",
    "word_errors",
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
_YES_NO = ("yes", "no")
_SPOKEN_VERBS = ("point at", "show me", "grasp", "take", "pick up", "give me", "get")
_RELATIONS = {
    "left": ("left of", "to the left of"),
    "right": ("right of", "to the right of"),
    "above": ("above",),
    "below": ("below",),
    "near": ("near",),
}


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


def _words(lexicon: Any) -> dict[str, list[str]]:
    by: dict[str, list[str]] = {}
    for word, item in lexicon.items.items():
        by.setdefault(item.channel, []).append(word)
    by["spatial"] = sorted(getattr(lexicon, "spatial", {}) or {})
    return {k: sorted(v) for k, v in by.items()}


def grammar(lexicon: Any, known: Iterable[str] | None = None) -> tuple[str, tuple[str, ...]]:
    """A JSGF grammar of answers and commands over the lexicon's words.

    Parameters
    ----------
    lexicon : Lexicon
    known : iterable of str, optional
        The words the pronouncing dictionary holds; others are left out.

    Returns
    -------
    (str, tuple of str)
        The grammar's text and the lexicon words left out.
    """
    ok = None if known is None else set(known)
    by = _words(lexicon)
    left_out: list[str] = []

    def alt(words: Sequence[str]) -> str | None:
        keep = [w for w in words if ok is None or all(p in ok for p in w.split())]
        left_out.extend(w for w in words if w not in keep and " " not in w)
        return "(" + " | ".join(keep) + ")" if keep else None

    parts = []
    for channel in ("size", "colour"):
        a = alt(by.get(channel, []))
        if a:
            parts.append(f"[{a}]")
    shape = alt([*by.get("shape", []), "one", "object"])
    other = [c for c in by if c not in ("size", "colour", "shape", "spatial")]
    for channel in other:
        a = alt(by[channel])
        if a:
            parts.append(f"[{a}]")
    np_rule = " ".join([*parts, shape or ""]).strip()
    rel = alt([p for w in by.get("spatial", []) for p in _RELATIONS.get(w, (w,))])
    left_out = sorted(set(left_out))
    lines = [
        "#JSGF V1.0;",
        "grammar mirrorsim;",
        "public <utterance> = <answer> | <command>;",
        "<answer> = yes | no;",
        f"<verb> = {alt(_SPOKEN_VERBS)};",
        f"<np> = [the] {np_rule};",
        f"<command> = <verb> <np> [{rel} <np>];" if rel else "<command> = <verb> <np>;",
    ]
    return "\n".join(lines) + "\n", tuple(left_out)


def _sentences(jsgf: str) -> re.Pattern[str]:
    """A regular expression matching exactly the sentences of a grammar :func:`grammar` wrote.

    The decoder returns its best partial path when no path reaches the grammar's end (a
    "point at" for a cut-off command): a hypothesis is taken only when it is a whole sentence.
    """
    rules = dict(re.findall(r"^(?:public )?<(\w+)> = (.*);$", jsgf, flags=re.M))

    def expand(name: str) -> str:
        out = []
        for tok in re.findall(r"<\w+>|[\[\]()|]|[^\s\[\]()|<>;]+", rules[name]):
            if tok.startswith("<"):
                out.append(f"(?:{expand(tok[1:-1])})")
            else:
                out.append(
                    {"[": "(?:", "]": ")?", "(": "(?:"}.get(
                        tok, tok if tok in ")|" else re.escape(tok) + " "
                    )
                )
        return "".join(out)

    return re.compile(expand("utterance"))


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
    """

    text: str
    confidence: float
    hypothesis: str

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
        Confidence under which a hypothesis is rejected (``-inf`` takes every one).
    seed : int
        Seeds the noise floor: each utterance draws from ``default_rng(seed)``, so two new
        Hearings hear a WAV alike. The decoder's cepstral mean adapts over the utterances it
        hears (resetting it with ``set_cmn`` did not make a rehearing identical), so a WAV
        heard after others can score slightly differently (confidence -3.07 against -3.08).
    """

    def __init__(
        self,
        lexicon: Any,
        *,
        noise_floor: float = NOISE_FLOOR,
        reject_below: float = REJECT_BELOW,
        seed: int = 0,
    ) -> None:
        import os

        import pocketsphinx as ps

        if not (noise_floor >= 0 and math.isfinite(noise_floor)):
            raise ValueError(f"noise_floor must be a finite number >= 0, not {noise_floor!r}")
        self.noise_floor = float(noise_floor)
        self.reject_below = float(reject_below)
        self.seed = int(seed)
        ps.set_loglevel("FATAL")
        self._decoder = ps.Decoder(samprate=RATE, lm=None, loglevel="FATAL")
        words = (
            {w for ws in _words(lexicon).values() for phrase in ws for w in phrase.split()}
            | {w for p in _SPOKEN_VERBS for w in p.split()}
            | set(_YES_NO)
        )
        words |= {w for ps_ in _RELATIONS.values() for p in ps_ for w in p.split()}
        words |= {"the", "one", "object"}
        known = {w for w in words if self._decoder.lookup_word(w) is not None}
        text, self.unheard = grammar(lexicon, known)
        self.grammar = text
        self._decoder.add_jsgf_string("any", text)
        # while a question is pending the dialogue takes only yes or no: a grammar of those
        # alone (in the full grammar a clipped "no" could end inside a command's path)
        answers = text.replace(
            "public <utterance> = <answer> | <command>;", "public <utterance> = <answer>;"
        )
        self._decoder.add_jsgf_string("answer", answers)
        commands = text.replace(
            "public <utterance> = <answer> | <command>;", "public <utterance> = <command>;"
        )
        self._decoder.add_jsgf_string("command", commands)
        self._whole = {
            "any": _sentences(text),
            "answer": _sentences(answers),
            "command": _sentences(commands),
        }
        # the garbage model: any sequence of phones, against which a grammar path is scored
        phones = os.path.join(ps.get_model_path(), "en-us-phone.lm.bin")
        self._decoder.add_allphone_file("phones", phones)

    def _samples(self, source: Path | bytes, name: str | None) -> bytes:
        pcm = read_wav(source, name)
        if self.noise_floor == 0 or not pcm:
            return pcm
        x = np.frombuffer(pcm, dtype="<i2").astype(float)
        x += np.random.default_rng(self.seed).normal(0.0, self.noise_floor, x.shape)
        return np.clip(np.round(x), -32768, 32767).astype("<i2").tobytes()

    def _decode(self, search: str, pcm: bytes) -> tuple[str, float | None]:
        """The best sentence of a search and its acoustic log likelihood (nats), or ("", None)."""
        d = self._decoder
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
        text, ascr = self._decode(expect, pcm)
        whole = self._whole[expect]
        if ascr is not None and not whole.fullmatch(text + " "):
            # a path that went one word on into the trailing noise ("grasp the red one
            # right"): the whole sentence before that word (on the development set this
            # took 97.8 % of the command words against 96.4 %, no more wrong ones)
            head = text.rsplit(" ", 1)[0]
            if " " in text and whole.fullmatch(head + " "):
                text = head
        if ascr is None or not whole.fullmatch(text + " "):
            return Heard("", -math.inf, text)
        frames = max(self._decoder.n_frames(), 1)
        _, free = self._decode("phones", pcm)
        confidence = (ascr - (ascr if free is None else free)) / frames
        return Heard("" if confidence < self.reject_below else text, confidence, text)

    def hear(self, source: Path | bytes, name: str | None = None, expect: str = "any") -> str:
        """The words heard in a 16 kHz mono WAV ("" when nothing in the grammar was heard, or
        the hypothesis was rejected: see :meth:`listen`).

        ``expect`` is ``"answer"`` (yes / no: a question is pending), ``"command"`` or
        ``"any"``.
        """
        return self.listen(source, name, expect).text


def word_errors(said: Sequence[str], heard: Sequence[str]) -> int:
    """Substitutions + deletions + insertions between two word sequences (Levenshtein)."""
    prev = list(range(len(heard) + 1))
    for i, a in enumerate(said, start=1):
        cur = [i] + [0] * len(heard)
        for j, b in enumerate(heard, start=1):
            cur[j] = min(prev[j] + 1, cur[j - 1] + 1, prev[j - 1] + (a != b))
        prev = cur
    return prev[-1]


class Utterance(NamedTuple):
    """One utterance of the closed loop: what was said, how, and what was heard.

    ``kind`` is ``"answer"``, ``"command"`` or ``"distractor"`` (a sentence outside the
    grammar, which should be rejected); ``heard`` is "" when nothing was taken, and
    ``rejected`` tells whether a hypothesis was found and refused for its confidence.
    """

    kind: str
    said: str
    heard: str
    voice: str
    rate: int
    pitch: int
    confidence: float = math.nan
    rejected: bool = False


class LoopResult(NamedTuple):
    """Rates of :func:`closed_loop` (shares of utterances, or of words for the commands).

    Attributes
    ----------
    utterances : tuple of Utterance
    answers_right : float
        Share of yes/no answers heard exactly.
    command_words_right : float
        ``1 - (S + D + I) / N`` over the words of all commands (word accuracy; a command
        heard as nothing counts all of its words deleted).
    commands_right : float
        Share of commands heard exactly.
    answers_wrong, answers_unheard : float
        Shares of answers heard as something else, and heard as nothing (rejected or no
        path): a request to say it again, not a wrong answer.
    command_words_wrong, command_words_unheard : float
        ``(S + D + I) / N`` over the commands heard as something, and the words of the
        commands heard as nothing over ``N``; the three command-word shares add up to 1.
    distractors_refused : float
        Share of out-of-grammar sentences heard as nothing (nan without any).
    """

    utterances: tuple[Utterance, ...]
    answers_right: float
    command_words_right: float
    commands_right: float
    answers_wrong: float = math.nan
    answers_unheard: float = math.nan
    command_words_wrong: float = math.nan
    command_words_unheard: float = math.nan
    distractors_refused: float = math.nan


def loop_rates(utterances: Sequence[Utterance]) -> LoopResult:
    """The rates of :class:`LoopResult` over some utterances (e.g. one voice's)."""
    answers = [u for u in utterances if u.kind == "answer"]
    cmds = [u for u in utterances if u.kind == "command"]
    others = [u for u in utterances if u.kind == "distractor"]
    n_words = max(sum(len(u.said.split()) for u in cmds), 1)
    n_ans = max(len(answers), 1)
    wrong = sum(word_errors(u.said.split(), u.heard.split()) for u in cmds if u.heard)
    unheard = sum(len(u.said.split()) for u in cmds if not u.heard)
    return LoopResult(
        tuple(utterances),
        sum(u.heard == u.said for u in answers) / n_ans,
        1.0 - (wrong + unheard) / n_words,
        sum(u.heard == u.said for u in cmds) / max(len(cmds), 1),
        sum(bool(u.heard) and u.heard != u.said for u in answers) / n_ans,
        sum(not u.heard for u in answers) / n_ans,
        wrong / n_words,
        unheard / n_words,
        sum(not u.heard for u in others) / len(others) if others else math.nan,
    )


def commands_of(lexicon: Any, n: int, rng: np.random.Generator) -> list[str]:
    """``n`` commands over the lexicon's words, as a person would say them (seeded)."""
    by = _words(lexicon)
    colours, shapes = by.get("colour", []), by.get("shape", [])
    rels = [p for w in by.get("spatial", []) for p in _RELATIONS.get(w, (w,))]
    out = []
    for _ in range(n):
        verb = str(rng.choice(_SPOKEN_VERBS))
        np1 = f"the {rng.choice(colours)} {rng.choice(shapes)}" if colours and shapes else "the one"
        if rels and rng.random() < 0.35:
            np2 = f"the {rng.choice(colours)} {rng.choice(shapes)}"
            out.append(f"{verb} {np1} {rng.choice(rels)} {np2}")
        else:
            out.append(f"{verb} {np1}")
    return out


def closed_loop(
    lexicon: Any,
    *,
    voices: Sequence[str] = ("en-us", "en-gb"),
    rates: Sequence[int] = (140, 175, 210),
    pitches: Sequence[int] = (35, 65),
    commands: int = 4,
    seed: int = 0,
    hearing: Hearing | None = None,
    distractors: Sequence[str] = (),
) -> LoopResult:
    """espeak-ng says yes, no, ``commands`` commands and the ``distractors`` (sentences
    outside the grammar) in every voice, rate and pitch; PocketSphinx hears them. Returns
    the rates (see :class:`LoopResult`).

    The answers are heard as while a question is pending (yes / no only), the commands and
    distractors as while none is.

    Raises
    ------
    RuntimeError
        espeak-ng is not installed.
    """
    hearing = Hearing(lexicon) if hearing is None else hearing
    rng = np.random.default_rng(seed)
    utts = []
    for voice in voices:
        for rate in rates:
            for pitch in pitches:
                said = [("answer", a) for a in _YES_NO]
                said += [("command", c) for c in commands_of(lexicon, commands, rng)]
                said += [("distractor", d) for d in distractors]
                for kind, text in said:
                    wav = speak(text, rate=rate, pitch=pitch, voice=voice)
                    expect = "answer" if kind == "answer" else "command"
                    name = f"<{voice} {rate} {pitch}>"
                    if isinstance(hearing, Hearing):
                        h = hearing.listen(wav, name=name, expect=expect)
                        utt = Utterance(
                            kind, text, h.text, voice, rate, pitch, h.confidence, h.rejected
                        )
                    else:  # any object with hear(wav, name, expect) -> str (a peer)
                        utt = Utterance(
                            kind, text, hearing.hear(wav, name, expect), voice, rate, pitch
                        )
                    utts.append(utt)
    return loop_rates(utts)


def speech_lines(
    lines: Iterable[str],
    hearing: Hearing,
    pending: Callable[[], bool],
    emit: Callable[[dict[str, Any]], None],
) -> Iterator[str]:
    """The dialogue's JSON Lines from spoken input: each line a WAV file's path (or text).

    A line naming a ``.wav`` file is heard (as an answer while ``pending()``, else as a
    command) and ``{"heard": ..., "wav": ...}`` is emitted first; a line that is already a
    JSON message passes unchanged; other text is taken as typed. A bad WAV is emitted as
    ``{"error": ...}`` and the session goes on.
    """
    for lineno, raw in enumerate(lines, start=1):
        text = raw.strip()
        if not text:
            continue
        if text.startswith("{"):
            yield text
            continue
        if text.lower().endswith(".wav"):
            expect = "answer" if pending() else "command"
            try:
                heard = hearing.hear(Path(text), expect=expect)
            except InputError as exc:
                emit({"error": f"line {lineno}: {exc}"})
                continue
            emit({"heard": heard, "wav": text})
            if not heard:
                emit({"say": "I did not catch that. Please say it again."})
                continue
            text = heard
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
        speech_lines(lines, hearing, lambda: asked[0], emit),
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
