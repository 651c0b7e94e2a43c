"""A tiny experiment for the sweep tests: the contract of mirrorsim.experiments.base, fast.

It draws a few numbers from its seed (so equal seeds give equal results whatever worker runs
them) and, when the file named by ``MIRRORSIM_TEST_DIE`` exists and the seed is 3, deletes it
and kills its own process: a worker that dies in the middle of a task, once.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import numpy as np

from mirrorsim.experiments.base import Comparison, ExperimentResult

NAME = "tiny"
TITLE = "A tiny experiment"
THESIS = "none"
CHAPTER = 99


def main(
    seed: int = 0, out: Path = Path("out"), quick: bool = False, scale: float = 1.0
) -> ExperimentResult:
    flag = os.environ.get("MIRRORSIM_TEST_DIE")
    if flag and seed == 3 and Path(flag).exists():
        Path(flag).unlink()
        os._exit(1)
    time.sleep(0.05 if quick else 0.3)
    x = scale * np.random.default_rng(seed).normal(size=50)
    return ExperimentResult(
        NAME,
        TITLE,
        THESIS,
        "draws from the seed",
        figures={"mean": float(x.mean()), "draws": x[:3].tolist()},
        comparisons=[Comparison("largest draw", float(x.max())), Comparison("right", "3/4")],
    )
