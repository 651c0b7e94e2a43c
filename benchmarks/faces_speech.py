"""The voice's closed loop (issue 13): espeak-ng speaks, PocketSphinx hears.

    python benchmarks/faces_speech.py [--quick] [--commands 4] [--seed 0]

espeak-ng says "yes", "no" and commands over the demo lexicon's words (seeded, as
:func:`mirrorsim.faces.speech.commands_of` draws them) in each voice, rate (words per
minute) and pitch of the grid; the WAVs (16 kHz mono) are heard by

* mirrorsim: :class:`mirrorsim.faces.speech.Hearing`, PocketSphinx's shipped US English
  acoustic model restricted to the lexicon's JSGF grammar;
* peer "open vocabulary": the same decoder with the package's general English language
  model (``en-us.lm.bin``), no grammar.

Rates: yes/no answers heard exactly; command words heard right (1 - (S + D + I) / N); whole
commands heard exactly. Goals (issue 13): >= 95 % of answers and >= 90 % of command words.
The goal is judged over every voice of the grid; each voice is also reported alone.
"""

from __future__ import annotations

import argparse
import sys
import time

VOICES = ("en-us", "en-us+m3", "en-us+f2", "en-us+klatt", "en-us+klatt2", "en-gb")
RATES = (130, 175, 220)
PITCHES = (30, 50, 70)


class _OpenVocabulary:
    """PocketSphinx with its general English language model (the peer)."""

    def __init__(self) -> None:
        import pocketsphinx as ps

        ps.set_loglevel("FATAL")
        self._d = ps.Decoder(samprate=16000, loglevel="FATAL")

    def hear(self, wav, name=None, expect="any") -> str:  # no grammar: expect is not used
        from mirrorsim.faces.speech import read_wav

        d = self._d
        d.start_utt()
        d.process_raw(read_wav(wav, name), full_utt=True)
        d.end_utt()
        hyp = d.hyp()
        return "" if hyp is None else " ".join(hyp.hypstr.split())


def _rates(utts):
    from mirrorsim.faces.speech import word_errors

    ans = [u for u in utts if u.kind == "answer"]
    cmd = [u for u in utts if u.kind == "command"]
    n = sum(len(u.said.split()) for u in cmd)
    e = sum(word_errors(u.said.split(), u.heard.split()) for u in cmd)
    return (
        sum(u.heard == u.said for u in ans) / max(len(ans), 1),
        1 - e / max(n, 1),
        sum(u.heard == u.said for u in cmd) / max(len(cmd), 1),
        len(ans),
        len(cmd),
    )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="rates 140, 210; pitches 35, 65")
    ap.add_argument("--commands", type=int, default=4, help="commands per voice, rate, pitch")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--no-peer", action="store_true", help="skip the (slow) open-vocabulary peer")
    args = ap.parse_args(argv)
    from mirrorsim.faces.speech import Hearing, closed_loop, espeak_path
    from mirrorsim.faces.world import demo_world

    if espeak_path() is None:
        print("espeak-ng is not installed (apt-get install espeak-ng): nothing measured")
        return 1
    rates, pitches = ((140, 210), (35, 65)) if args.quick else (RATES, PITCHES)
    lex = demo_world(args.seed).language.lexicon
    print(
        f"voices {', '.join(VOICES)}; rates {rates} wpm; pitches {pitches}; {args.commands} commands each"
    )
    print(
        f"{'hearer':16s} {'voice':13s} {'answers':>8s} {'cmd words':>10s} {'commands':>9s} {'n':>8s}"
    )
    rows = []
    hearers = [("mirrorsim", lambda: Hearing(lex)), ("open vocabulary", _OpenVocabulary)]
    for name, make in hearers[:1] if args.no_peer else hearers:
        t0 = time.perf_counter()
        res = closed_loop(
            lex,
            voices=VOICES,
            rates=rates,
            pitches=pitches,
            commands=args.commands,
            seed=args.seed,
            hearing=make(),
        )
        rows.append((name, res))
        for voice in (*VOICES, "all"):
            utts = [u for u in res.utterances if voice in ("all", u.voice)]
            a, w, c, na, nc = _rates(utts)
            print(
                f"{name:16s} {voice:13s} {100 * a:7.1f}% {100 * w:9.1f}% {100 * c:8.1f}% {na:>3d}+{nc:<4d}"
            )
        print(
            f"{name:16s} {len(res.utterances)} utterances in {time.perf_counter() - t0:.1f} s",
            flush=True,
        )
    ours = rows[0][1]
    if not args.no_peer:
        peer = rows[1][1]
        print(
            f"command words: {100 * ours.command_words_right:.1f}% = "
            f"{ours.command_words_right / max(peer.command_words_right, 1e-9):.2f} x the open vocabulary's"
        )
    print(
        f"goal answers >= 95 %: {100 * ours.answers_right:.1f}% "
        f"{'met' if ours.answers_right >= 0.95 else 'NOT met'}; "
        f"goal command words >= 90 %: {100 * ours.command_words_right:.1f}% "
        f"{'met' if ours.command_words_right >= 0.90 else 'NOT met'}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
