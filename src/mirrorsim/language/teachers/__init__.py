"""Teacher styles written independently of the learner and of ``language/teacher.py`` (issue 8).

Each module is self-contained (it imports nothing from mirrorsim) and provides ``NAME``,
``DESCRIPTION``, ``write_corpus``, ``write_tests`` and ``listen``; ``docs/teacher-styles.md``
gives the interface. :data:`HELD_OUT` was kept out of all development of the learner.
"""

from __future__ import annotations

import importlib
from types import ModuleType

__all__ = ["DEVELOPMENT", "HELD_OUT", "STYLES", "load"]

DEVELOPMENT: tuple[str, ...] = ("formal_edge", "casual_hand")
HELD_OUT: str = "heldout"
STYLES: tuple[str, ...] = (*DEVELOPMENT, HELD_OUT)


def load(name: str) -> ModuleType:
    """The style module called ``name`` (one of :data:`STYLES`)."""
    if name not in STYLES:
        raise ValueError(f"unknown teacher style {name!r}; expected one of {', '.join(STYLES)}")
    return importlib.import_module(f"{__name__}.{name}")
