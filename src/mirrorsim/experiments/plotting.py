"""The figure helpers, kept here for the experiments that import them from this place.

They live in :mod:`mirrorsim.plotting`, outside the experiments, so that library code (the
command line, the studies) can draw without importing an experiment.
"""

from mirrorsim.plotting import new_figure, plt, save_figure

__all__ = ["plt", "new_figure", "save_figure"]
