"""The package's warnings, defined once and re-exported where they are issued.

:class:`ConvergenceWarning` is issued by the iterative learners of chapter 2: trajectory
learning (:func:`mirrorsim.learn.trajectory.trajectory_learner`, at ``max_iter``) and MOSAIC's
expectation propagation (:class:`mirrorsim.learn.mosaic.MosaicLearner`, at ``max_sweeps``).
``mirrorsim.learn.trajectory.ConvergenceWarning`` and ``mirrorsim.learn.mosaic.ConvergenceWarning``
are this class, so one filter catches both.
"""

from __future__ import annotations

__all__ = ["ConvergenceWarning"]


class ConvergenceWarning(UserWarning):
    """An iteration stopped at its limit (``max_iter``, ``max_sweeps``) before its tolerance."""
