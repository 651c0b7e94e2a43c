"""The voice's closed loop (issue 13): espeak-ng speaks, PocketSphinx hears.

    python benchmarks/faces_speech.py [--set issue|dev|heldout|heldout2|heldout3] [--quick] [--commands 4]
                                      [--no-peer] [--no-floor] [--no-reject] [--warps 1.0]
                                      [--no-ask] [--no-accents] [--answer-reject -4.6]
                                      [--answer-cover 0] [--distractors-as-answers]

espeak-ng says "yes", "no", commands over the demo lexicon's words (seeded, as
:func:`mirrorsim.faces.speech.commands_of` draws them) and sentences outside the grammar
(distractors, which should be refused) in each voice, rate (words per minute) and pitch of a
set; the WAVs (16 kHz mono) are heard by

* mirrorsim: :class:`mirrorsim.faces.speech.Hearing`, PocketSphinx's shipped US English
  acoustic model restricted to the lexicon's JSGF grammar, with the noise floor and the
  confidence against the phone loop (``--no-floor`` / ``--no-reject`` turn them off), heard
  at the frequency warp whose phone loop scores best (``--warps``, default
  :data:`~mirrorsim.faces.speech.WARPS`; ``--warps 1.0`` hears unwarped, as session 4 did);
  commands heard unsurely are asked back ("Did you say: ...?", the person's truthful yes or
  no said by espeak-ng in the same voice and heard as an answer; ``--no-ask`` drops them as
  before session 6), and the grammar's words have the pronunciations of espeak-ng's English
  accents besides the dictionary's (``--no-accents``: the dictionary's alone);
* peer "open vocabulary": the same decoder with the package's general English language
  model (``en-us.lm.bin``), no grammar.

The sets. ``dev`` is the one the noise floor and the rejection threshold were chosen on
(voices en-us, en-us+m3, en-us+klatt, en-gb, en-us+f1, en-us+m1; 150 and 200 words/min;
pitch 40 and 60; commands seed 11; its own distractors). ``heldout`` was run once, at the
end: voices no development run used (en-us+f2, en-us+klatt2, en-us+f4, en-us+m5, en-029,
en-gb-x-rp), rates and pitches of the issue's grid, other distractors. ``issue`` is the grid
of the issue's earlier measurements (6 voices x 130/175/220 words/min x pitch 30/50/70,
commands seed 0): its rates, pitches and command draws were not in the development set, two
of its voices (en-us+f2, en-us+klatt2) were not either.

Since session 5 ``heldout``'s voices are development voices too (session 4 looked at its
failures). ``heldout2`` was chosen in session 5 before any change to the decoder, to be run
once after the last one: voices and accents none of the other sets use (the Scottish,
Lancaster, West Midlands and New York City accents, the US voice with the female3 and male4
variants), the issue's rates and pitches, commands seed 23, its own distractors.

Since session 6 every set above is development data (session 6 looked at ``heldout2``'s
failures). ``heldout3`` was written in session 6 before any change: each accent espeak-ng
has here with a variant none of the other sets use (en-gb + female5, Caribbean + male2,
RP + male7, Scottish + klatt3, West Midlands + male6, New York City + Annie; the mbrola
voices are not installed), the issue's rates and pitches, commands seed 41, its own
distractors; it is to be run once, after the last change to the hearing.

Rates: answers heard right / wrong / as nothing; command words right / wrong / in commands
heard as nothing (1 - (S + D + I) / N counts those deleted); whole commands; distractors
refused. Goals (issue 13): >= 95 % of answers and >= 90 % of command words heard right.
``--distractors-as-answers`` also hears each distractor as while a question is pending (the
yes / no grammar) and counts those taken as yes or no; ``--answer-cover 0`` takes an answer
however long the sentence was (as before session 7, :data:`~mirrorsim.faces.speech.ANSWER_COVER`).
"""

from __future__ import annotations

import argparse
import sys
import time

ISSUE = {
    "voices": ("en-us", "en-us+m3", "en-us+f2", "en-us+klatt", "en-us+klatt2", "en-gb"),
    "rates": (130, 175, 220),
    "pitches": (30, 50, 70),
    "seed": 0,
    "distractors": ("open the window", "thank you very much", "can you hear me"),
}
SETS = {
    "issue": ISSUE,
    "dev": {
        "voices": ("en-us", "en-us+m3", "en-us+klatt", "en-gb", "en-us+f1", "en-us+m1"),
        "rates": (150, 200),
        "pitches": (40, 60),
        "seed": 11,
        "distractors": (
            "what time is it",
            "open the door please",
            "hello there",
            "turn on the light",
            "maybe",
            "I don't know",
            "the weather is nice today",
            "stop",
        ),
    },
    "heldout": {
        "voices": ("en-us+f2", "en-us+klatt2", "en-us+f4", "en-us+m5", "en-029", "en-gb-x-rp"),
        "rates": ISSUE["rates"],
        "pitches": ISSUE["pitches"],
        "seed": 5,
        "distractors": (
            "where is my phone",
            "please close the door",
            "good morning",
            "never mind",
        ),
    },
    "heldout2": {
        "voices": (
            "en-gb-scotland",
            "en-gb-x-gbclan",
            "en-gb-x-gbcwmd",
            "en-us-nyc",
            "en-us+f3",
            "en-us+m4",
        ),
        "rates": ISSUE["rates"],
        "pitches": ISSUE["pitches"],
        "seed": 23,
        "distractors": (
            "is it raining outside",
            "switch off the radio",
            "see you later",
            "how are you",
        ),
    },
    # chosen in session 6 before any change (every other set is development data now): each
    # accent with a variant no other set uses; to be run once, after the last change
    "heldout3": {
        "voices": (
            "en-gb+f5",
            "en-029+m2",
            "en-gb-x-rp+m7",
            "en-gb-scotland+klatt3",
            "en-gb-x-gbcwmd+m6",
            "en-us-nyc+Annie",
        ),
        "rates": ISSUE["rates"],
        "pitches": ISSUE["pitches"],
        "seed": 41,
        "distractors": (
            "what is your name",
            "bring me a cup of tea",
            "it is very cold in here",
            "goodbye",
        ),
    },
}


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


def _pct(x: float) -> str:
    return "   -  " if x != x else f"{100 * x:5.1f}%"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--set", choices=sorted(SETS), default="issue", dest="set_")
    ap.add_argument("--quick", action="store_true", help="the first and last rate and pitch")
    ap.add_argument("--commands", type=int, default=4, help="commands per voice, rate, pitch")
    ap.add_argument("--no-peer", action="store_true", help="skip the (slow) open-vocabulary peer")
    ap.add_argument("--no-floor", action="store_true", help="hear without the noise floor")
    ap.add_argument("--no-reject", action="store_true", help="take every hypothesis")
    ap.add_argument("--wrong", action="store_true", help="list what was not heard right")
    ap.add_argument("--no-ask", action="store_true", help="drop unsure commands (not asked back)")
    ap.add_argument(
        "--no-accents", action="store_true", help="the dictionary's pronunciations alone"
    )
    ap.add_argument(
        "--answer-reject",
        type=float,
        default=None,
        help="the answers' threshold (default ANSWER_REJECT_BELOW; -4.6 as before session 6)",
    )
    ap.add_argument(
        "--answer-cover",
        type=float,
        default=None,
        help="share of the speech an answer's word covers (default ANSWER_COVER; 0 as before)",
    )
    ap.add_argument(
        "--distractors-as-answers",
        action="store_true",
        help="count the distractors heard as yes or no while a question is pending",
    )
    ap.add_argument(
        "--warps", default=None, help="frequency warps, comma-separated (default: WARPS)"
    )
    args = ap.parse_args(argv)
    from mirrorsim.faces.speech import (
        WARPS,
        Hearing,
        closed_loop,
        espeak_path,
        loop_rates,
        speak,
    )
    from mirrorsim.faces.world import demo_world

    if espeak_path() is None:
        print("espeak-ng is not installed (apt-get install espeak-ng): nothing measured")
        return 1
    spec = SETS[args.set_]
    rates, pitches = spec["rates"], spec["pitches"]
    if args.quick:
        rates, pitches = (rates[0], rates[-1]), (pitches[0], pitches[-1])
    lex = demo_world(0).language.lexicon
    print(
        f"set {args.set_}: voices {', '.join(spec['voices'])}; rates {rates} wpm; pitches "
        f"{pitches}; {args.commands} commands (seed {spec['seed']}) and "
        f"{len(spec['distractors'])} distractors each"
    )
    options = {"noise_floor": 0.0} if args.no_floor else {}
    if args.no_reject:
        options["reject_below"] = options["answer_reject_below"] = float("-inf")
    if args.warps:
        options["warps"] = tuple(float(a) for a in args.warps.split(","))
    if args.no_accents:
        options["accents"] = ()
    if args.answer_reject is not None:
        options["answer_reject_below"] = args.answer_reject
    if args.answer_cover is not None:
        options["answer_cover"] = args.answer_cover
    print(f"warps {options.get('warps', WARPS)}")
    print(
        f"{'hearer':16s} {'voice':13s} {'answers right/wrong/none':>25s} "
        f"{'cmd words right/wrong/none':>27s} {'commands':>8s} {'refused':>7s} {'asked':>6s}"
    )
    rows = []
    hearers = [("mirrorsim", lambda: Hearing(lex, **options)), ("open vocabulary", _OpenVocabulary)]
    for name, make in hearers[:1] if args.no_peer else hearers:
        t0, c0 = time.perf_counter(), time.process_time()
        res = closed_loop(
            lex,
            voices=spec["voices"],
            rates=rates,
            pitches=pitches,
            commands=args.commands,
            seed=spec["seed"],
            hearing=make(),
            distractors=spec["distractors"],
            ask_back=not args.no_ask,
        )
        rows.append((name, res))
        for voice in (*spec["voices"], "all"):
            r = loop_rates([u for u in res.utterances if voice in ("all", u.voice)])
            print(
                f"{name:16s} {voice:13s} {_pct(r.answers_right)} {_pct(r.answers_wrong)} "
                f"{_pct(r.answers_unheard)}    {_pct(r.command_words_right)} "
                f"{_pct(r.command_words_wrong)} {_pct(r.command_words_unheard)}   "
                f"{_pct(r.commands_right)} {_pct(r.distractors_refused)} "
                f"{_pct(r.commands_asked)}"
            )
        first = loop_rates(res.utterances, ask_back=False)
        print(
            f"{name:16s} first hearing (before asking back): answers {_pct(first.answers_right)} "
            f"right; command words {_pct(first.command_words_right)} right / "
            f"{_pct(first.command_words_wrong)} wrong / {_pct(first.command_words_unheard)} "
            f"unheard; distractors refused {_pct(first.distractors_refused)}"
        )
        n = {
            k: sum(u.kind == k for u in res.utterances) for k in ("answer", "command", "distractor")
        }
        n_all = max(len(res.utterances), 1)
        print(
            f"{name:16s} {n['answer']} answers, {n['command']} commands, {n['distractor']} "
            f"distractors in {time.perf_counter() - t0:.1f} s wall, "
            f"{time.process_time() - c0:.1f} s CPU ({(time.process_time() - c0) / n_all:.3f} s "
            "per utterance in this process: hearing and resampling, espeak-ng not)",
            flush=True,
        )
        if args.wrong:
            for u in res.utterances:
                if (
                    u.heard != u.said
                    and u.kind != "distractor"
                    or u.kind == "distractor"
                    and u.heard
                ):
                    tag = ("asked " if u.asked else "") + ("rejected" if u.rejected else "")
                    print(
                        f"  {u.voice} {u.rate} {u.pitch} {u.said!r} -> {u.heard!r} {tag} "
                        f"{u.confidence:.2f}"
                    )
    if args.distractors_as_answers:
        hearing, taken, said = Hearing(lex, **options), [], 0
        for voice in spec["voices"]:
            for rate in rates:
                for pitch in pitches:
                    for text in spec["distractors"]:
                        wav = speak(text, rate=rate, pitch=pitch, voice=voice)
                        h = hearing.listen(wav, name=f"<{voice} {rate} {pitch}>", expect="answer")
                        said += 1
                        if h.text:
                            taken.append(f"  {voice} {rate} {pitch} {text!r} -> {h.text!r}")
        print(f"distractors heard as answers (yes / no grammar): {len(taken)} of {said}")
        if args.wrong:
            print("\n".join(taken))
    ours = rows[0][1]
    if not args.no_peer:
        peer = rows[1][1]
        print(
            f"command words: {100 * ours.command_words_right:.1f}% = "
            f"{ours.command_words_right / max(peer.command_words_right, 1e-9):.2f} x the open "
            "vocabulary's"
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
