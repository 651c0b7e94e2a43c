"""``mirrorsim ground learn CORPUS.jsonl --out LEXICON.json`` (thesis 4.3).

Registered into the shared ``ground`` group by :func:`register` (called from
``mirrorsim.language.cli_learning``). Heavy imports stay inside the command.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from mirrorsim.io import InputError
from mirrorsim.language.cli_group import ground

__all__ = ["register", "learn_command"]


def learn_command(
    corpus: Annotated[
        Path, typer.Argument(help="A JSON Lines corpus (mirrorsim ground corpus writes one).")
    ],
    out: Annotated[Path, typer.Option("--out", help="Where to write the lexicon (JSON).")],
    threshold: Annotated[
        float, typer.Option("--threshold", help="Least Bhattacharyya distance of a grounded word.")
    ] = 0.3,
    min_count: Annotated[int, typer.Option("--min-count", help="Least occurrences of a word.")] = 3,
    folds: Annotated[
        int,
        typer.Option(
            "--folds",
            help="Also cross-validate with K folds (by speaker where the corpus names them): "
            "writes OUT's name with .cv.json.",
        ),
    ] = 0,
    seed: Annotated[int, typer.Option("--seed", help="Random seed of the folds.")] = 0,
    workers: Annotated[
        int | None,
        typer.Option("--workers", help="Run the folds on a local Dask cluster of N workers."),
    ] = None,
    scheduler: Annotated[
        str | None,
        typer.Option("--scheduler", help="Run the folds on the Dask cluster at this address."),
    ] = None,
) -> None:
    """Learn the grounded lexicon (words, categories, syntax, spatial terms) from CORPUS."""
    from mirrorsim.language.corpus import read_corpus, require_samples
    from mirrorsim.language.lexicon import LearnParams, learn_lexicon

    if min_count < 1:
        raise InputError(
            f"--min-count: expected a positive integer, found {min_count}", field="--min-count"
        )
    if not threshold >= 0:
        raise InputError(
            f"--threshold: expected a non-negative number, found {threshold}", field="--threshold"
        )
    if folds and folds < 2:
        raise InputError(f"expected 2 or more folds (or 0: none), found {folds}", field="--folds")
    if (workers is not None or scheduler is not None) and not folds:
        raise InputError("--workers and --scheduler run the folds: give --folds K", field="--folds")
    if workers is not None and workers < 1:
        raise InputError(f"expected an integer >= 1, found {workers}", field="--workers")
    data = require_samples(read_corpus(corpus, progress=True))
    if folds > len(data):
        raise InputError(
            f"expected at most {len(data)} folds (the samples read), found {folds}", field="--folds"
        )
    for line, reason in data.skipped:
        typer.echo(f"{corpus}:{line}: skipped: {reason}", err=True)
    try:
        lex, report = learn_lexicon(
            data,
            LearnParams(min_count=min_count, threshold=threshold),
            progress=True,
            return_report=True,
        )
    except ValueError as exc:
        raise InputError(f"nothing could be learned: {exc}", path=corpus) from None
    if not lex.items and not lex.spatial:
        raise InputError(
            "nothing could be learned: no word is grounded in any channel", path=corpus
        )
    lex.save(out)
    reasons = ", ".join(f"{k}: {v}" for k, v in data.skip_reasons().items()) or "none"
    learner = ", ".join(f"{k}: {v}" for k, v in report.set_aside.items()) or "none"
    cats = lex.categories()
    typer.echo(
        f"lexicon: {out} from {len(data)} samples ({len(data.skipped)} lines skipped: {reasons}); "
        f"{len(data.spread)} kept as multiple-instance bags (pointing spread over several objects); "
        f"set aside by the learner: {learner}; "
        f"{lex.meta['n_simple']} simple, {lex.meta['n_complex']} complex, "
        f"{lex.meta['n_spatial_examples']} relation examples; {lex.meta['seconds']:.2f} s"
    )
    for channel, words in cats.items():
        typer.echo(f"  {channel}: {' '.join(words) if words else '-'}")
    typer.echo(f"  ungrounded: {' '.join(lex.ungrounded) if lex.ungrounded else '-'}")
    if folds:
        _cross_validate(data, folds, min_count, threshold, seed, out, workers, scheduler)


def _cross_validate(data, folds, min_count, threshold, seed, out, workers, scheduler) -> None:
    import numpy as np

    from mirrorsim.io import atomic_write_json
    from mirrorsim.language.cross_validation import cross_validate
    from mirrorsim.language.lexicon import LearnParams

    cv = cross_validate(
        data.samples,
        folds,
        LearnParams(min_count=min_count, threshold=threshold),
        np.random.default_rng(seed),
        scheduler=scheduler,
        workers=workers,
    )
    doc = cv.summary()
    path = out.with_name(out.stem + ".cv.json")
    atomic_write_json(path, doc)
    src = doc["target_source"]
    if "mean_accuracy" not in doc:
        typer.echo(f"cross-validation: no held-out sample has a target to score; {path}")
        return
    lo, hi = doc["ci95"]
    typer.echo(
        f"cross-validation ({doc['n_folds']} folds by {doc['split']}): referent found from the "
        f"words alone in {100 * doc['mean_accuracy']:.1f} % of held-out descriptions per fold "
        f"(95 % interval {100 * lo:.1f}-{100 * hi:.1f} %; pooled {100 * doc['pooled_accuracy']:.1f} % "
        f"of {doc['scored']}; targets: {src['corpus']} from the corpus, {src['pointing']} from "
        f"the pointing); {path}"
    )


def register(app: typer.Typer) -> None:
    """Add ``learn`` to the ``ground`` group (idempotent)."""
    del app
    if not any(getattr(c, "name", None) == "learn" for c in ground.registered_commands):
        ground.command("learn")(learn_command)
