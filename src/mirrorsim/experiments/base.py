"""What every experiment returns and writes.

An experiment is a module of :mod:`mirrorsim.experiments` whose file name is the
experiment's name with ``_`` for ``-`` (``object_dynamics.py`` is ``object-dynamics``). It
defines::

    NAME = "object-dynamics"          # the name on the command line
    TITLE = "Learning an object's dynamics"
    THESIS = "Fig. 2.5"               # the figure or table it reproduces
    CHAPTER = 2

    def main(seed: int = 0, out: Path = Path("out"), quick: bool = False) -> ExperimentResult:
        ...

``main`` writes PNG plots under ``out`` and returns an :class:`ExperimentResult`;
:func:`write_result` (called by the runner, not by ``main``) writes ``out/NAME.json`` with the
figures and the comparison of our numbers with the thesis's. ``quick=True`` must finish in
about 10 s on one core: ``mirrorsim demo`` runs every quick experiment within two minutes.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from mirrorsim.io import atomic_write_json

__all__ = ["Comparison", "ExperimentResult", "write_result"]


@dataclass(frozen=True)
class Comparison:
    """One of our numbers beside the thesis's (or beside a goal of an issue).

    Attributes
    ----------
    quantity : str
        What is measured, e.g. ``"RMS error after 4 iterations"``.
    ours : float or str
        Our measurement.
    thesis : float or str or None
        The thesis's number, if it gives one.
    unit : str
    goal : str
        A target such as ``"<= 0.01"``, if one was set; empty otherwise.
    met : bool or None
        Whether ``ours`` meets ``goal`` (None when there is no goal).
    note : str
        Conditions (link lengths, noise level, ...), so the numbers can be read fairly.
    """

    quantity: str
    ours: float | str
    thesis: float | str | None = None
    unit: str = ""
    goal: str = ""
    met: bool | None = None
    note: str = ""


@dataclass
class ExperimentResult:
    """The outcome of one experiment run.

    Attributes
    ----------
    name, title, thesis : str
        From the experiment module.
    summary : str
        A paragraph of Markdown: what was run and what it shows.
    figures : dict
        The data behind the plots (JSON-serialisable; numpy arrays are converted).
    comparisons : list of Comparison
    plots : list of Path
        PNG files written under the output folder.
    seed : int
    quick : bool
    """

    name: str
    title: str
    thesis: str
    summary: str
    figures: dict[str, Any] = field(default_factory=dict)
    comparisons: list[Comparison] = field(default_factory=list)
    plots: list[Path] = field(default_factory=list)
    seed: int = 0
    quick: bool = False
    seconds: float | None = None

    def to_json(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "title": self.title,
            "thesis": self.thesis,
            "seed": self.seed,
            "quick": self.quick,
            "seconds": self.seconds,
            "summary": self.summary,
            "comparisons": [asdict(c) for c in self.comparisons],
            "plots": [str(p) for p in self.plots],
            "figures": self.figures,
        }


def write_result(result: ExperimentResult, out: Path) -> Path:
    """Write ``out/NAME.json`` atomically and return its path."""
    path = Path(out) / f"{result.name}.json"
    atomic_write_json(path, result.to_json())
    return path
