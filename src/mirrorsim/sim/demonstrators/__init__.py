"""Simulated demonstrators written independently of ``sim/demonstrator.py`` (issue 9), test sets only.

Each style module implements the interface described in ``docs/demonstrator-styles.md``:
``NAME``, ``DESCRIPTION``, ``LABELS``, ``DIM`` and ``write_recordings(path, n_per_label=20,
seed=0)``, which writes one CSV in the DEMOS.csv layout (``trial,label,t,x,y[,z]``). The modules
import nothing from mirrorsim.

Styles
------
lognormal_table
    2-D, a seated person at a table seen from above: sigma-lognormal reaches, hesitations,
    wipe, tap and retract; a jittery 25-40 Hz tracker with noise, outliers and missing frames.
tremor_3d
    3-D, a standing person at a workbench: non-minimum-jerk reaches over obstacles,
    pick-and-place, stirring, physiological tremor; a smoothed 30 Hz tracker.
pedestrians
    2-D, people crossing a 40 m square toward one of four exits round a fountain, every
    0.4 s, 10-20 cm tracker noise; also writes the square's SCENE.json (``write_scene``),
    for scene-built repertoires.

Held out
--------
kitchen_counter (``HELD_OUT``)
    3-D, a cook at a kitchen counter: a 3-link arm moved in joint space (skewed bell-shaped
    submovements), reaches, carries that share their first half, stirring, shaking, wiping,
    opening a jar; a 15 Hz depth tracker. Not in ``STYLES``: run only when asked for
    (``benchmarks/real_motion.py --sets heldout``).

Examples
--------
>>> from mirrorsim.sim import demonstrators
>>> style = demonstrators.load("tremor_3d")
>>> style.DIM
3
"""

from __future__ import annotations

import importlib
from types import ModuleType

STYLES: tuple[str, ...] = ("lognormal_table", "tremor_3d", "pedestrians")
#: The held-out style: loadable, but not among the ``STYLES`` that run by default.
HELD_OUT: str = "kitchen_counter"


def load(name: str) -> ModuleType:
    """Import one style module by name.

    Parameters
    ----------
    name : str
        One of ``STYLES`` or ``HELD_OUT``.

    Returns
    -------
    types.ModuleType
        The module, with ``NAME``, ``DESCRIPTION``, ``LABELS``, ``DIM`` and ``write_recordings``.

    Raises
    ------
    ValueError
        If ``name`` is neither in ``STYLES`` nor ``HELD_OUT``.
    """
    known = (*STYLES, HELD_OUT)
    if name not in known:
        raise ValueError(f"unknown demonstrator style {name!r}; known: {', '.join(known)}")
    return importlib.import_module(f"{__name__}.{name}")


__all__ = ["HELD_OUT", "STYLES", "load"]
