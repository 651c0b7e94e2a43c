"""Teacher styles written independently of the learner and of ``language/teacher.py`` (issue 8).

Each module is self-contained (it imports nothing from mirrorsim) and provides ``NAME``,
``DESCRIPTION``, ``write_corpus``, ``write_tests`` and ``listen``; ``docs/teacher-styles.md``
gives the interface. :data:`HELD_OUT` is kept out of all development of the learner and run
once, at the end of a round of work; :data:`RETIRED` are former held-out styles, run once as
such and open to development since (they run when named, not by default).
"""

from __future__ import annotations

import importlib
from types import ModuleType

__all__ = ["DEVELOPMENT", "HELD_OUT", "RETIRED", "STYLES", "load"]

#: Styles the learner is developed on; they run by default.
DEVELOPMENT: tuple[str, ...] = ("formal_edge", "casual_hand")
#: Held out until its round of work ended, measured once then, open to development since:
#: ``heldout`` (run at the end of session 3), ``heldout_2`` (run at the end of session 4) and
#: ``heldout_3`` (run at the end of session 5).
RETIRED: tuple[str, ...] = ("heldout", "heldout_2", "heldout_3")
#: The style nobody developing the learner has opened or run: ``heldout_4``, written in
#: session 6 by an engineer who read only docs/teacher-styles.md, issue 8, thesis sections
#: 4.3-4.5 and this registry. It runs once, at the end of a round of work, and then joins
#: :data:`RETIRED`.
HELD_OUT: str = "heldout_4"
STYLES: tuple[str, ...] = (*DEVELOPMENT, *RETIRED, HELD_OUT)


def load(name: str) -> ModuleType:
    """The style module called ``name`` (one of :data:`STYLES`)."""
    if name not in STYLES:
        raise ValueError(f"unknown teacher style {name!r}; expected one of {', '.join(STYLES)}")
    return importlib.import_module(f"{__name__}.{name}")
