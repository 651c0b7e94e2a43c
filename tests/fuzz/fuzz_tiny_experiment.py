"""A tiny experiment module for the sweep's fuzz tests (``mirrorsim sweep
fuzz_tiny_experiment``): it follows the contract of :mod:`mirrorsim.experiments.base` and runs
in a millisecond, so that a sweep the fuzzer lets through costs nothing."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from mirrorsim.experiments.base import Comparison, ExperimentResult

NAME = "fuzz-tiny"
TITLE = "A tiny experiment for the fuzz tests"
THESIS = "none"
CHAPTER = 0


def main(
    seed: int = 0,
    out: Path = Path("out"),
    quick: bool = False,
    size: int = 2,
    scale: float = 1.0,
    label: str = "a",
) -> ExperimentResult:
    """The mean of ``size`` normal draws times ``scale``."""
    rng = np.random.default_rng(seed)
    value = float(scale * rng.standard_normal(max(size, 1)).mean())
    return ExperimentResult(
        NAME,
        TITLE,
        THESIS,
        f"mean of {size} draws ({label})",
        figures={"value": value},
        comparisons=[Comparison("mean", value)],
    )
