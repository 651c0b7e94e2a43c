"""Cross-validation of the lexicon learner on a corpus (``mirrorsim ground learn --folds K``).

Each fold learns a lexicon from the other folds' samples, then reads every held-out
description from its words alone (no pointing) with :func:`understanding.understand` and
checks the referent against the sample's target: the corpus's ``target`` field where it has
one, otherwise the object the gesture made most salient. Folds split by speaker when the
corpus names at least as many speakers as folds (no speaker on both sides), otherwise at
random. A fold is a task for :func:`mirrorsim.studies.executor.map_tasks`, so the folds run
here one after the other or on a Dask cluster with the same results.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np

__all__ = ["CrossValidation", "cross_validate", "fold_indices", "learn_and_test"]


class CrossValidation(NamedTuple):
    """What :func:`cross_validate` measured.

    Attributes
    ----------
    folds : tuple of dict
        Per fold: ``train`` and ``test`` sizes, ``scored`` (held-out samples with a target),
        ``accuracy`` (share of those whose referent was found, or NaN), ``words`` (grounded
        words), ``complex`` (samples the learner judged complex) and ``seconds``.
    split : str
        ``"speaker"`` or ``"random"``.
    target_source : dict
        How many scored targets came from the corpus and how many from the pointing.
    """

    folds: tuple[dict[str, Any], ...]
    split: str
    target_source: dict[str, int]

    def summary(self) -> dict[str, Any]:
        """Mean, sample standard deviation and a 95 % interval of the mean of the accuracy
        over the folds (a t interval), pooled accuracy, and the folds themselves."""
        from scipy import stats

        acc = np.array([f["accuracy"] for f in self.folds], dtype=float)
        acc = acc[np.isfinite(acc)]
        scored = sum(f["scored"] for f in self.folds)
        hits = sum(f["hits"] for f in self.folds)
        out: dict[str, Any] = {
            "n_folds": len(self.folds),
            "split": self.split,
            "target_source": dict(self.target_source),
            "scored": scored,
            "pooled_accuracy": hits / scored if scored else float("nan"),
            "folds": list(self.folds),
        }
        if acc.size:
            sd = float(acc.std(ddof=1)) if acc.size > 1 else float("nan")
            half = (
                float(stats.t.ppf(0.975, acc.size - 1) * sd / np.sqrt(acc.size))
                if acc.size > 1
                else float("nan")
            )
            out.update(
                mean_accuracy=float(acc.mean()),
                sd=sd,
                ci95=[float(acc.mean() - half), float(acc.mean() + half)],
            )
        return out


def fold_indices(
    samples: Sequence[Any], k: int, rng: np.random.Generator
) -> tuple[list[tuple[list[int], list[int]]], str]:
    """``k`` (train, test) index lists over ``samples`` and how they were split.

    Raises
    ------
    ValueError
        If ``k < 2`` or there are fewer samples than folds.
    """
    n = len(samples)
    if k < 2 or k > n:
        raise ValueError(f"expected 2..{n} folds (the number of samples), found {k}")
    speakers = [getattr(s, "speaker", None) for s in samples]
    uniq = sorted({s for s in speakers if s is not None})
    if None not in speakers and len(uniq) >= k:
        groups = np.array_split(rng.permutation(len(uniq)), k)
        member = {uniq[j]: g for g, idx in enumerate(groups) for j in idx}
        which = np.array([member[s] for s in speakers])
        split = "speaker"
    else:
        which = np.empty(n, dtype=int)
        which[rng.permutation(n)] = np.arange(n) % k
        split = "random"
    folds = [
        (np.flatnonzero(which != g).tolist(), np.flatnonzero(which == g).tolist()) for g in range(k)
    ]
    return folds, split


def _target(sample: Any) -> tuple[int | None, str]:
    if sample.target is not None:
        return int(sample.target), "corpus"
    if sample.salience is not None and len(sample.salience):
        return int(np.argmax(sample.salience)), "pointing"
    return None, "none"


def learn_and_test(
    samples: Sequence[Any], train: Sequence[int], test: Sequence[int], params: Any
) -> dict[str, Any]:
    """One fold: learn on ``train``, read ``test`` from the words alone (a task for the executor)."""
    from mirrorsim.language.lexicon import learn_lexicon
    from mirrorsim.language.understanding import understand

    start = time.perf_counter()
    lex = learn_lexicon([samples[i] for i in train], params)
    hits = scored = 0
    sources = {"corpus": 0, "pointing": 0}
    for i in test:
        target, source = _target(samples[i])
        if target is None:
            continue
        scored += 1
        sources[source] += 1
        hits += int(understand(lex, samples[i].objects, samples[i].words).referent == target)
    return {
        "train": len(train),
        "test": len(test),
        "scored": scored,
        "hits": hits,
        "accuracy": hits / scored if scored else float("nan"),
        "words": len(lex.items),
        "complex": int(lex.meta.get("n_complex", 0)),
        "target_source": sources,
        "seconds": time.perf_counter() - start,
    }


def cross_validate(
    samples: Sequence[Any],
    k: int,
    params: Any,
    rng: np.random.Generator,
    *,
    scheduler: str | None = None,
    workers: int | None = None,
) -> CrossValidation:
    """``k``-fold cross-validation of :func:`~mirrorsim.language.lexicon.learn_lexicon`.

    Parameters
    ----------
    samples : sequence of Sample
    k : int
        Number of folds, 2..len(samples).
    params : LearnParams
    rng : numpy.random.Generator
        Draws the split.
    scheduler, workers
        Where the folds run (:func:`mirrorsim.studies.executor.map_tasks`); neither: here.
    """
    from mirrorsim.studies.executor import map_tasks

    folds, split = fold_indices(samples, k, rng)
    rows = map_tasks(
        learn_and_test,
        [(train, test, params) for train, test in folds],
        "folds",
        shared=(list(samples),),
        scheduler=scheduler,
        workers=workers,
    )
    sources = {"corpus": 0, "pointing": 0}
    for r in rows:
        for key, v in r.pop("target_source").items():
            sources[key] += v
    return CrossValidation(tuple(rows), split, sources)
