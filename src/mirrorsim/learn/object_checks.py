"""The checks that decide whether an identified object can be believed (thesis 2.4, 2.6.1).

Split from :mod:`mirrorsim.learn.identification` (which fits; this module judges):

1. **How well the model explains the data** (:func:`innovation_diagnostics`): the one-step
   innovations ``e_t = y_t - E[y_t | y_<t]`` standardised by their covariance ``S_t``
   must be white (Ljung-Box test) and their normalised squares ``e_t^T S_t^-1 e_t`` must
   average ``p`` (NIS, within the chi-square interval).
2. **What the data determine** (:func:`check_data`, :func:`excitation`): too few samples or
   no motion are refused before fitting; after fitting, the information matrix of
   ``(log M, log B, log K)`` (the inverse posterior covariance in relative units) must be
   well conditioned, or the data do not excite the object, and the reason names the force
   band missing (below, near or above the resonance ``f0``).
3. **Physical checks** (:func:`problems_of`): ``M <= 0``, ``B < 0`` or ``K < 0`` for a
   passive object, a parameter whose posterior standard deviation exceeds its estimate, and
   one whose relative standard deviation exceeds :data:`POOR_REL_STD` (20 %): refused
   unless the caller allows uncertain estimates (:func:`verdict`).

The command line (``mirrorsim learn object``) maps a refusal of kind ``"data"`` to exit
code 2 and the other problems to exit code 3 (docs/object-learning.md).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray
from scipy import stats

__all__ = [
    "NotExcited",
    "Problem",
    "InnovationDiagnostics",
    "innovation_diagnostics",
    "check_data",
    "excitation",
    "excitation_order",
    "problems_of",
    "judge_estimate",
    "verdict",
    "EXCITATION_MAX_COND",
    "MIN_EQUATIONS_PER_UNKNOWN",
    "MIN_EXCITATION_RATIO",
    "POOR_REL_STD",
    "UNCERTAIN_KINDS",
    "UNDETERMINED_REL_STD",
    "MISFIT_P",
    "misfit_problem",
]

Array = NDArray[np.float64]

#: Largest condition number of the relative information matrix of (M, B, K) for which the
#: data are said to excite the object: above it one combination of the parameters is
#: determined more than 1000 times worse (in relative standard deviation) than another.
EXCITATION_MAX_COND = 1e6
#: A data set must have at least this many observed values per unknown (M, B, K and the
#: initial state of every trial).
MIN_EQUATIONS_PER_UNKNOWN = 2.0
#: A parameter whose relative posterior std (the fit's own estimate of its uncertainty: the
#: Cramer-Rao bound is unknown to a user) exceeds this is "poorly determined": the estimate
#: is refused (exit 3) unless the user asks for it (``allow_uncertain``, ``--allow-uncertain``
#: on the command line), and then it is written flagged. 20 % is where issue 10's goal stops
#: demanding an answer (std within 1.5x the bound wherever the bound is below 20 %); its
#: 2-sigma interval is then wider than +-40 %.
POOR_REL_STD = 0.2
#: Smallest ratio of :func:`excitation_order` accepted (the force must be persistently
#: exciting of order 3: more than one sinusoid, or a constant part).
MIN_EXCITATION_RATIO = 1e-3
#: The posterior standard deviation of a relative combination above which it is not
#: determined (100 %), used by the excitation check together with the conditioning.
UNDETERMINED_REL_STD = 1.0


class NotExcited(ValueError):
    """The data cannot determine M, B and K; the message says what is missing."""


class Problem(NamedTuple):
    """Something wrong with an estimate.

    Attributes
    ----------
    kind : str
        ``"nonphysical"``, ``"undetermined"``, ``"poorly-determined"``,
        ``"not-converged"`` or ``"misfit"`` (each exit 3, see :func:`verdict`).
    message : str
    parameters : tuple of str
        The parameters concerned (``"M"``, ``"B"``, ``"K"``).
    """

    kind: str
    message: str
    parameters: tuple[str, ...] = ()


class InnovationDiagnostics(NamedTuple):
    """How well the fitted model explains the data through its one-step innovations.

    Attributes
    ----------
    n : int
        Innovations used (observed steps over all trials).
    lags : int
        Lags of the Ljung-Box test.
    ljung_box : float
        ``Q = N (N + 2) sum_k r_k^2 / (N - k)`` summed over the output components.
    ljung_box_p : float
        Its p-value (chi-square with ``p * lags`` degrees of freedom); small: the
        innovations are correlated, the model misses part of the dynamics.
    nis : float
        Mean normalised innovation squared ``e_t^T S_t^-1 e_t`` (``p`` when the model and
        the noise are right).
    nis_interval : tuple of float
        The central 95 % interval of the mean NIS under the model (chi-square with ``p N``
        degrees of freedom, divided by ``N``).
    """

    n: int
    lags: int
    ljung_box: float
    ljung_box_p: float
    nis: float
    nis_interval: tuple[float, float]

    @property
    def white(self) -> bool:
        """Ljung-Box p-value at least 0.01."""
        return bool(self.ljung_box_p >= 0.01)

    @property
    def nis_ok(self) -> bool:
        """Mean NIS inside its 95 % interval."""
        return bool(self.nis_interval[0] <= self.nis <= self.nis_interval[1])


# --------------------------------------------------------------------------- diagnostics


def innovation_diagnostics(
    innovations: Sequence[Array], covs: Sequence[Array], *, lags: int = 20
) -> InnovationDiagnostics:
    """Ljung-Box whiteness test and mean NIS of one-step innovations.

    Parameters
    ----------
    innovations : sequence of ndarray, shape (T_k, p)
        ``e_t = y_t - E[y_t | y_<t]`` of each trial (observed steps only).
    covs : sequence of ndarray, shape (T_k, p, p)
        Their covariances ``S_t``.
    lags : int
        Ljung-Box lags ``h`` (fewer when the trials are short).

    Returns
    -------
    InnovationDiagnostics
    """
    zs, nis = [], []
    for e, S in zip(innovations, covs, strict=True):
        L = np.linalg.cholesky(S)
        z = np.linalg.solve(L, e[..., None])[..., 0]
        zs.append(z)
        nis.append(np.sum(z * z, axis=1))
    n = int(sum(z.shape[0] for z in zs))
    p = zs[0].shape[1]
    nis_all = np.concatenate(nis)
    mean_nis = float(nis_all.mean())
    lo, hi = stats.chi2.ppf([0.025, 0.975], p * n) / n
    h = int(max(1, min(lags, min(z.shape[0] for z in zs) // 4)))
    Q = 0.0
    for j in range(p):
        denom = sum(float(np.sum((z[:, j] - 0.0) ** 2)) for z in zs)
        for k in range(1, h + 1):
            num = sum(float(np.sum(z[k:, j] * z[:-k, j])) for z in zs if z.shape[0] > k)
            r = num / denom if denom > 0 else 0.0
            Q += r * r / (n - k * len(zs))
    Q *= n * (n + 2)
    pval = float(stats.chi2.sf(Q, p * h))
    return InnovationDiagnostics(n, h, float(Q), pval, mean_nis, (float(lo), float(hi)))


# --------------------------------------------------------------------------- checks


def check_data(trials: Sequence[tuple[Array, Array]], dt: float) -> None:
    """Refuse data that cannot determine M, B, K whatever the learner does.

    Raises
    ------
    NotExcited
        Fewer than :data:`MIN_EQUATIONS_PER_UNKNOWN` observed values per unknown (M, B, K
        and the two initial-state values of each trial); outputs that never change (the
        object does not move); a force that never changes; a force that is a single
        sinusoid (:func:`excitation_order` below :data:`MIN_EXCITATION_RATIO`).
    """
    n_obs = sum(2 * y.shape[0] for _, y in trials)
    unknowns = 3 + 2 * len(trials)
    if n_obs < MIN_EQUATIONS_PER_UNKNOWN * unknowns:
        n_steps = sum(y.shape[0] for _, y in trials)
        raise NotExcited(
            f"{n_steps} samples in {len(trials)} trial(s) are too few: {n_obs} observed values "
            f"for {unknowns} unknowns (M, B, K and the initial state of each trial); at least "
            f"{int(np.ceil(MIN_EQUATIONS_PER_UNKNOWN * unknowns / 2))} samples are needed, "
            "and many more to determine them well"
        )
    if all(np.ptp(y, axis=0).max() == 0.0 for _, y in trials):
        raise NotExcited(
            "the object does not move: y and ydot are constant in every trial, so the data say "
            "nothing about M, B and K; record trials in which the force moves the object"
        )
    if all(np.ptp(u) == 0.0 for u, _ in trials):
        raise NotExcited(
            f"the force is constant (u = {trials[0][0][0]:g}) in every trial: M, B and K cannot "
            "be told apart; use a force that varies (a multisine, a chirp, steps)"
        )
    ratio, f_c = excitation_order(trials, dt)
    if ratio < MIN_EXCITATION_RATIO:
        raise NotExcited(
            f"the force is a single sinusoid (about {f_c:.3g} Hz, no constant part): it "
            "determines K - M (2 pi f)^2 and B, not M and K apart (the force is not "
            "persistently exciting of order 3); add a second frequency or a constant offset"
        )


def excitation_order(trials: Sequence[tuple[Array, Array]], dt: float) -> tuple[float, float]:
    """How far the forces are from determining only two real numbers (a single sinusoid).

    A sinusoid of frequency ``f`` fixes the transfer function at one frequency (two real
    numbers) for three unknowns; a constant part or a second frequency adds the third.
    The test: the smallest over the largest singular value of the matrix of rows
    ``(u_t, u_{t+s}, u_{t+2s})`` (all trials), ``s`` a quarter period of the force's RMS
    frequency ``f_c`` and its doublings ``2s, 4s, ...`` while a trial is longer than
    ``2s + 3``, the largest over the lags; it is zero exactly when every force is one
    sinusoid (no offset).

    Returns
    -------
    ratio : float
        ``sigma_3 / sigma_1`` (0 to 1).
    f_c : float
        The force's RMS frequency (Hz).
    """
    num = den = 0.0
    for u, _ in trials:
        if u.shape[0] < 4:
            continue
        U = np.abs(np.fft.rfft(u - u.mean())) ** 2
        f = np.fft.rfftfreq(u.shape[0], dt)
        num += float(np.sum(f * f * U))
        den += float(np.sum(U))
    if den == 0:
        return 1.0, 0.0
    f_c = float(np.sqrt(num / den))
    step = max(1, int(round(1.0 / (4.0 * f_c * dt)))) if f_c > 0 else 1
    ratios = []
    # a sinusoid obeys u_{t+2s} = 2 cos(2 pi f s dt) u_{t+s} - u_t at every lag s; a slowly
    # varying force (a short record of a slow chirp, whose leakage puts f_c far above its
    # band) is nearly a ramp at a short lag but not at a long one: the best of the lags
    # s, 2s, 4s, ... (while rows remain) is taken
    while True:
        rows = [
            np.column_stack([u[: -2 * step], u[step:-step], u[2 * step :]])
            for u, _ in trials
            if u.shape[0] > 2 * step + 3
        ]
        if not rows:
            break
        sv = np.linalg.svd(np.concatenate(rows), compute_uv=False)
        ratios.append(float(sv[-1] / sv[0]) if sv[0] > 0 else 0.0)
        step *= 2
    if not ratios:
        return 1.0, f_c
    return max(ratios), f_c


def _bands(trials: Sequence[tuple[Array, Array]], dt: float, f0: float) -> Array:
    """Fraction (3,) of the force's variance below f0/2, in [f0/2, 2 f0], above 2 f0."""
    power = np.zeros(3)
    for u, _ in trials:
        if u.shape[0] < 4:
            continue
        U = np.abs(np.fft.rfft(u - u.mean())) ** 2
        f = np.fft.rfftfreq(u.shape[0], dt)
        power += [
            U[f < 0.5 * f0].sum(),
            U[(f >= 0.5 * f0) & (f <= 2.0 * f0)].sum(),
            U[f > 2.0 * f0].sum(),
        ]
    tot = power.sum()
    return power / tot if tot > 0 else power


def excitation(
    mbk: Array, cov: Array, trials: Sequence[tuple[Array, Array]], dt: float
) -> tuple[float, Array, str | None]:
    """The conditioning of the relative information matrix and, if poor, what is missing.

    Parameters
    ----------
    mbk : ndarray, shape (3,)
        Estimates of M, B, K.
    cov : ndarray, shape (3, 3)
        Their posterior covariance.
    trials : sequence of (u, y)
    dt : float

    Returns
    -------
    cond : float
        Condition number of ``R^-1``, ``R = diag(1/|theta|) cov diag(1/|theta|)`` (the
        information of (log M, log B, log K)); ``inf`` when singular.
    worst : ndarray, shape (3,)
        The least determined direction (unit vector in relative units).
    reason : str or None
        Why the data do not excite the object, or ``None`` when they do: the worst
        direction's relative standard deviation exceeds :data:`UNDETERMINED_REL_STD` and
        the conditioning exceeds :data:`EXCITATION_MAX_COND`.
    """
    scale = np.abs(mbk)
    scale = np.where(scale > 0, scale, np.inf)
    R = cov / np.outer(scale, scale)
    if not np.all(np.isfinite(R)):
        return (
            np.inf,
            np.array([1.0, 0.0, 0.0]),
            (
                "the estimate is at a boundary (a parameter is zero or infinite): the data do "
                "not determine M, B and K"
            ),
        )
    lam, vec = np.linalg.eigh(0.5 * (R + R.T))
    lam = np.clip(lam, 1e-300, None)
    cond = float(lam[-1] / lam[0])
    worst = vec[:, -1]
    worst_std = float(np.sqrt(lam[-1]))
    if not (cond > EXCITATION_MAX_COND and worst_std > UNDETERMINED_REL_STD):
        return cond, worst, None
    names = ("M", "B", "K")
    involved = [names[i] for i in np.flatnonzero(np.abs(worst) > 0.3)]
    combo = " and ".join(involved)
    if mbk[0] > 0 and mbk[2] > 0:
        f0 = float(np.sqrt(mbk[2] / mbk[0]) / (2 * np.pi))
        frac = _bands(trials, dt, f0)
        band_of = {
            "K": (0, f"below the resonance (under {0.5 * f0:.3g} Hz)"),
            "B": (1, f"near the resonance f0 = {f0:.3g} Hz ({0.5 * f0:.3g}-{2 * f0:.3g} Hz)"),
            "M": (2, f"above the resonance (over {2 * f0:.3g} Hz)"),
        }
        missing = [
            f"{100 * frac[i]:.2g} % of the force's power {where}"
            for name in involved
            for i, where in (band_of[name],)
        ]
        detail = "; ".join(missing)
        hint = (
            f"the data do not excite the object: the combination of {combo} is not "
            f"determined (relative std {100 * worst_std:.3g} %, information matrix condition "
            f"number {cond:.3g}); the force has {detail}; add force content there "
            "(e.g. a chirp or multisine through those frequencies)"
        )
    else:
        hint = (
            f"the data do not excite the object: the combination of {combo} is not determined "
            f"(relative std {100 * worst_std:.3g} %, information matrix condition number "
            f"{cond:.3g}); use forces that move the object at several frequencies"
        )
    return cond, worst, hint


def problems_of(mbk: Array, std: Array, converged: bool, n_iter: int) -> tuple[Problem, ...]:
    """Non-physical values, undetermined parameters and non-convergence of an estimate.

    Parameters
    ----------
    mbk, std : ndarrays, shape (3,)
    converged : bool
    n_iter : int

    Returns
    -------
    tuple of Problem
        ``nonphysical`` for ``M <= 0``, ``B < 0`` or ``K < 0``; ``undetermined`` for each
        parameter whose posterior std exceeds ``|estimate|``; ``poorly-determined`` for
        each other parameter whose std exceeds :data:`POOR_REL_STD` ``|estimate|`` (the
        message gives each estimate, its std and relative std against the threshold);
        ``not-converged``.
    """
    names = ("M", "B", "K")
    out = []
    bad = []
    if not mbk[0] > 0:
        bad.append(f"M = {mbk[0]:.4g} kg <= 0")
    if mbk[1] < 0:
        bad.append(f"B = {mbk[1]:.4g} N s/m < 0")
    if mbk[2] < 0:
        bad.append(f"K = {mbk[2]:.4g} N/m < 0")
    if bad:
        bad_names = tuple(s.split(" ", 1)[0] for s in bad)
        out.append(
            Problem(
                "nonphysical",
                "non-physical estimate for a passive object: "
                + ", ".join(bad)
                + "; check the units and sign of u, y and ydot and that the force excites "
                "the object",
                bad_names,
            )
        )
    und = tuple(n for n, m, s in zip(names, mbk, std, strict=True) if not s <= abs(m))
    if und:
        out.append(
            Problem(
                "undetermined",
                "not determined by the data (posterior std larger than the estimate): "
                + ", ".join(
                    f"{n} = {mbk[i]:.4g} +- {std[i]:.3g}" for i, n in enumerate(names) if n in und
                ),
                und,
            )
        )
    poor = tuple(
        n
        for n, m, s in zip(names, mbk, std, strict=True)
        if n not in und and s > POOR_REL_STD * abs(m)
    )
    if poor:
        out.append(
            Problem(
                "poorly-determined",
                f"poorly determined (relative std above {100 * POOR_REL_STD:.3g} %): "
                + ", ".join(
                    f"{n} = {mbk[i]:.4g} +- {std[i]:.3g} ({100 * std[i] / abs(mbk[i]):.3g} %)"
                    for i, n in enumerate(names)
                    if n in poor
                ),
                poor,
            )
        )
    if not converged:
        out.append(
            Problem(
                "not-converged",
                f"the learner stopped after {n_iter} passes without converging; the estimate "
                "is not a maximum of the likelihood",
            )
        )
    return tuple(out)


def judge_estimate(
    mbk: Array,
    std: Array,
    cov: Array,
    converged: bool,
    n_iter: int,
    trials: Sequence[tuple[Array, Array]],
    dt: float,
) -> tuple[tuple[Problem, ...], float, Array]:
    """The checks of a fitted estimate, whichever model fitted it.

    Parameters
    ----------
    mbk, std : ndarrays, shape (3,)
    cov : ndarray, shape (3, 3)
    converged : bool
    n_iter : int
    trials : sequence of (u, y)
    dt : float

    Returns
    -------
    problems : tuple of Problem
        :func:`problems_of`.
    cond : float
        :func:`excitation`'s condition number.
    relative_std : ndarray, shape (3,)
        ``std / |mbk|``.

    Raises
    ------
    NotExcited
        :func:`excitation` finds the data do not excite the object.
    """
    problems = problems_of(mbk, std, converged, n_iter)
    cond, _, reason = excitation(mbk, cov, trials, dt)
    if reason is not None:
        raise NotExcited(reason)
    with np.errstate(divide="ignore", invalid="ignore"):
        rel = std / np.abs(mbk)
    return problems, cond, rel


#: Ljung-Box p-value below which the zero-order-hold fit's innovations say the model does not
#: explain the data (a ``"misfit"``, exit 3): on 14 fits of the benchmark's exact-world cells
#: the smallest p was 0.055; a recording whose sensors lag (``msd_lab``'s ``sensor_delay``) gave
#: p = 0 with B 20.7 % off.
MISFIT_P = 1e-3


def misfit_problem(diag: InnovationDiagnostics) -> Problem | None:
    """A ``"misfit"`` problem when the innovations are not white (p below :data:`MISFIT_P`).

    Used for the zero-order-hold model (:mod:`mirrorsim.learn.continuous`), whose model is
    the exact sampled object: correlated innovations then mean the recording departs from it
    (a sensor lag, a force that is not held, unmodelled dynamics) and the estimate is refused.
    """
    if diag.ljung_box_p >= MISFIT_P:
        return None
    return Problem(
        "misfit",
        f"the model does not explain the data: its one-step innovations are correlated "
        f"(Ljung-Box p = {diag.ljung_box_p:.3g} < {MISFIT_P:g} over {diag.lags} lags); the "
        "recording departs from a mass-spring-damper with the force held over each step "
        "(a sensor delay or lag, a force that varies within a step, other dynamics)",
    )


#: Problems about how well the data determine the estimate (refused unless
#: ``allow_uncertain``).
UNCERTAIN_KINDS = ("undetermined", "poorly-determined")


def verdict(
    problems: Sequence[Problem],
    *,
    allow_nonphysical: bool = False,
    allow_uncertain: bool = False,
) -> tuple[int, tuple[Problem, ...]]:
    """The exit code of ``mirrorsim learn object`` for an estimate's problems.

    Parameters
    ----------
    problems : sequence of Problem
        From :func:`problems_of` (``ObjectFit.problems``).
    allow_nonphysical : bool
        Accept a non-physical estimate (it stays flagged in ``problems``).
    allow_uncertain : bool
        Accept an estimate whose M, B or K is undetermined or poorly determined (relative
        std above :data:`POOR_REL_STD`); it stays flagged.

    Returns
    -------
    code : int
        0 accepted; 3 refused: non-physical (unless ``allow_nonphysical``), any of M, B, K
        undetermined or with a relative std above :data:`POOR_REL_STD` (unless
        ``allow_uncertain``), not converged, or a misfit (:func:`misfit_problem`). (Exit 2, data that do not excite the
        object, is raised earlier as :class:`NotExcited`.)
    reasons : tuple of Problem
        The problems that refuse it.
    """
    reasons = tuple(
        p
        for p in problems
        if (p.kind == "nonphysical" and not allow_nonphysical)
        or p.kind in ("not-converged", "misfit")
        or (p.kind in UNCERTAIN_KINDS and not allow_uncertain)
    )
    return (3 if reasons else 0), reasons
