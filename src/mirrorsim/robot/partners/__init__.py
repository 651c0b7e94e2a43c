"""Verbs partners: people who show the robot the six verbs and say what they do.

Each partner is a module with the same interface, so the verb learner can be tried on a partner
written by someone other than its own demonstrator (issue 12, item 4):

``NAME`` : str
    The partner's registry name.
``DESCRIPTION`` : str
    Who the partner is and how it moves and speaks.
``VERB_WORDS`` : dict[str, tuple[str, ...]]
    For each of "reach", "take", "push", "point", "stop", "come": the words the partner says
    for it.
``demonstrate(verb, start, objects, target, rng) -> (path, utterance)``
    ``path`` of shape (T, 2), the hand every 0.04 s, 10 <= T <= 150; ``utterance`` a str.

>>> from mirrorsim.robot import partners
>>> partners.available()
('bruno', 'ines')
>>> partners.load("ines").NAME
'ines'
>>> partners.load("bruno").NAME
'bruno'
"""

from __future__ import annotations

import importlib
from types import ModuleType

#: Registry name -> module under ``mirrorsim.robot.partners``.
_PARTNERS = {"ines": "ines", "bruno": "bruno"}

#: What every partner module provides.
INTERFACE = ("NAME", "DESCRIPTION", "VERB_WORDS", "demonstrate")


def available() -> tuple[str, ...]:
    """Names of the registered partners, sorted.

    Returns
    -------
    names : tuple of str
    """
    return tuple(sorted(_PARTNERS))


def load(name: str) -> ModuleType:
    """The partner module registered as ``name``.

    Parameters
    ----------
    name : str
        A name from :func:`available`.

    Returns
    -------
    partner : module
        Has ``NAME``, ``DESCRIPTION``, ``VERB_WORDS`` and ``demonstrate``.

    Raises
    ------
    ValueError
        ``name`` is not registered (the message lists the registered names).
    """
    if name not in _PARTNERS:
        raise ValueError(f"partner: unknown partner {name!r}; registered: {', '.join(available())}")
    module = importlib.import_module(f"{__name__}.{_PARTNERS[name]}")
    missing = [attr for attr in INTERFACE if not hasattr(module, attr)]
    if missing:
        raise ValueError(f"partner {name!r} ({module.__file__}): missing {', '.join(missing)}")
    return module
