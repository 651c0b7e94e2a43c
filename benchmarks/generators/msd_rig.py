"""A held-out rig: recorded mass-spring-damper trials for ``mirrorsim learn object`` (issue 10).

A cart on a linear rail, tied to the frame by a spring and a dashpot, pushed by a voice-coil
actuator. The amplifier is commanded a force sample by sample and holds it until the next
sample; a laser triangulation sensor reads the position (with its own noise and a fine
quantisation) and the drive's velocity estimator reads the velocity (with its own noise). The
physics is the continuous ``M x'' + B x' + K x = F`` sampled exactly: the matrix exponential
of the state matrix augmented by the held force (scaling and squaring, :func:`expm_small`),
the recursion run as a second-order filter (Cayley-Hamilton; ``scipy.signal.lfilter``).

This module is written apart from the learner and from the other generators (it imports only
numpy, scipy and the standard library) and is held out from the learner's development: it is
run once, by the scorer ``benchmarks/msd_independent.py --generator msd_rig``.

What to expect is decided by the rig's own Cramer-Rao bound on the relative errors of M, B and
K (output error, every trial's initial position and velocity unknown, the recorded force
taken as given, sensitivities by central differences of the exact simulator): ``answer`` where
the largest relative bound is at most ``ANSWER_BELOW``, ``refuse`` from ``REFUSE_ABOVE`` on,
``either`` in between and wherever the recording departs from the documented format (a coil
whose force lags the command, a velocity from a difference quotient). Families that cannot
determine M, B and K at all (the cart clamped, free decay without a force, one sinusoid in
steady state, a constant force at its equilibrium, a handful of samples) are ``refuse``.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.signal import lfilter

CASES: tuple[str, ...] = (
    "prbs",
    "schroeder_multisine",
    "log_chirp",
    "filtered_noise",
    "step_train",
    "pid_tracking",
    "load_cell",
    "force_lbf",
    "force_mN",
    "coil_lag",
    "velocity_by_difference",
    "quasi_static",
    "clamped",
    "free_decay",
    "single_tone",
    "constant_push",
    "too_short",
)
"""The case families, one name each."""

ANSWER_BELOW = 0.07
"""Largest relative Cramer-Rao bound of M, B, K for which an answer is expected."""

REFUSE_ABOVE = 0.35
"""Largest relative Cramer-Rao bound of M, B, K from which a refusal is expected."""

M_RANGE = (0.1, 10.0)
B_RANGE = (0.05, 10.0)
K_RANGE = (0.5, 100.0)
NOISE_RANGE = (0.01, 1.0)
RATES_HZ = (50.0, 100.0, 200.0, 500.0, 1000.0)
MAX_ROWS = 40_000
LBF_IN_N = 4.4482216152605

_REFUSE_BY_DESIGN = {"clamped", "free_decay", "single_tone", "constant_push", "too_short"}
_MISMATCH = {"coil_lag", "velocity_by_difference"}
_CLEAN_FORCES = ("prbs", "schroeder_multisine", "log_chirp", "filtered_noise", "step_train")


# --------------------------------------------------------------------------- physics


def expm_small(a: np.ndarray) -> np.ndarray:
    """Matrix exponential of a small matrix by scaling and squaring of its Taylor series.

    Scaled to a norm of at most 1/4, the series to the 18th power is exact to rounding
    (remainder below 4^-19 / 19!). It needs only matrix products, which stay fast where
    ``scipy.linalg.expm``'s LAPACK calls are slowed by oversubscribed BLAS threads.

    Parameters
    ----------
    a : ndarray, shape (d, d)

    Returns
    -------
    ndarray, shape (d, d)
        ``exp(a)``.
    """
    a = np.asarray(a, dtype=float)
    norm = float(np.abs(a).sum(axis=1).max())
    squarings = max(0, math.ceil(math.log2(norm / 0.25))) if norm > 0.25 else 0
    x = a / 2.0**squarings
    term = np.eye(a.shape[0])
    total = term.copy()
    for k in range(1, 19):
        term = term @ x / k
        total = total + term
    for _ in range(squarings):
        total = total @ total
    return total


def discretise(M: float, B: float, K: float, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold sampling of ``M x'' + B x' + K x = F``.

    Parameters
    ----------
    M, B, K : float
        Mass, damping and stiffness (positive).
    dt : float
        Sampling interval (s); the force is held from ``t`` to ``t + dt``.

    Returns
    -------
    A : ndarray, shape (2, 2)
        State transition of ``(x, v)`` over one interval.
    b : ndarray, shape (2,)
        Response of ``(x, v)`` to a unit force held over one interval.
    """
    aug = np.zeros((3, 3))
    aug[0, 1] = 1.0
    aug[1, 0] = -K / M
    aug[1, 1] = -B / M
    aug[1, 2] = 1.0 / M
    E = expm_small(aug * dt)
    return E[:2, :2], E[:2, 2].copy()


def simulate(A: np.ndarray, b: np.ndarray, u: np.ndarray, x0: np.ndarray) -> np.ndarray:
    """States of ``x_{t+1} = A x_t + b u_t`` from ``x_0``, by a second-order filter.

    By Cayley-Hamilton each state component obeys
    ``x_{t+2} - tr(A) x_{t+1} + det(A) x_t = b u_{t+1} + (A - tr(A) I) b u_t``,
    which ``scipy.signal.lfilter`` runs from ``x_0`` and ``x_1``.

    Parameters
    ----------
    A : ndarray, shape (2, 2)
    b : ndarray, shape (2,)
    u : ndarray, shape (N,)
        Force held over each interval (``u[N-1]`` is not used).
    x0 : ndarray, shape (2,)
        Position and velocity at the first sample.

    Returns
    -------
    ndarray, shape (N, 2)
        Position and velocity at every sample.
    """
    u = np.asarray(u, dtype=float)
    n = u.shape[0]
    x = np.empty((n, 2))
    if n == 0:
        return x
    x[0] = x0
    if n == 1:
        return x
    x[1] = A @ x0 + b * u[0]
    if n == 2:
        return x
    tr = A[0, 0] + A[1, 1]
    det = A[0, 0] * A[1, 1] - A[0, 1] * A[1, 0]
    c = (A - tr * np.eye(2)) @ b
    den = np.array([1.0, -tr, det])
    for i in range(2):
        num = np.array([0.0, b[i], c[i]])
        # the filter's state after inputs u_0, u_1 and outputs x_0, x_1 (lfiltic, inline)
        zi = [b[i] * u[1] + c[i] * u[0] + tr * x[1, i] - det * x[0, i], c[i] * u[1] - det * x[1, i]]
        x[2:, i], _ = lfilter(num, den, u[2:n], zi=zi)
    return x


def _simulate_loop(A: np.ndarray, b: np.ndarray, u: np.ndarray, x0: np.ndarray) -> np.ndarray:
    """The same states as :func:`simulate`, step by step (any state size).

    Parameters
    ----------
    A : ndarray, shape (d, d)
    b : ndarray, shape (d,)
    u : ndarray, shape (N,)
    x0 : ndarray, shape (d,)

    Returns
    -------
    ndarray, shape (N, d)
    """
    n = len(u)
    x = np.empty((n, len(x0)))
    s = np.array(x0, dtype=float)
    for t in range(n):
        x[t] = s
        s = A @ s + b * u[t]
    return x


# --------------------------------------------------------------------------- the bound


def relative_crb(
    M: float,
    B: float,
    K: float,
    dt: float,
    forces: list[np.ndarray],
    starts: list[np.ndarray],
    noise_var: tuple[float, float],
) -> np.ndarray:
    """Cramer-Rao bound on the relative errors of M, B, K (output error).

    The unknowns are ``log M, log B, log K`` and every trial's initial state; the initial
    states are eliminated by a Schur complement per trial. The sensitivities to the log
    parameters are central differences (relative step 1e-4) of the exact simulator.

    Parameters
    ----------
    M, B, K : float
        The true parameters.
    dt : float
        Sampling interval (s).
    forces : list of ndarray, each shape (N_i,)
        The recorded force of each trial, taken as given.
    starts : list of ndarray, each shape (2,)
        The true initial position and velocity of each trial.
    noise_var : tuple of float
        Noise variances of position and velocity.

    Returns
    -------
    ndarray, shape (3,)
        Bounds on the standard deviation of ``log M, log B, log K`` (relative errors);
        ``inf`` where the information is singular.
    """
    theta = np.log([M, B, K])
    w = 1.0 / np.asarray(noise_var, dtype=float)
    h = 1e-4
    A, b = discretise(M, B, K, dt)
    plus_minus = []
    for k in range(3):
        pair = []
        for sign in (1.0, -1.0):
            th = theta.copy()
            th[k] += sign * h
            pair.append(discretise(*np.exp(th), dt))
        plus_minus.append(pair)
    J = np.zeros((3, 3))
    for u, x0 in zip(forces, starts, strict=True):
        n = len(u)
        if n < 2:
            continue
        S = np.empty((n, 2, 3))
        for k, ((Ap, bp), (Am, bm)) in enumerate(plus_minus):
            S[:, :, k] = (simulate(Ap, bp, u, x0) - simulate(Am, bm, u, x0)) / (2 * h)
        zero = np.zeros(n)
        X = np.stack(
            [
                simulate(A, b, zero, np.array([1.0, 0.0])),
                simulate(A, b, zero, np.array([0.0, 1.0])),
            ],
            axis=2,
        )
        G = np.concatenate([S, X], axis=2)  # (n, 2, 5)
        info = np.einsum("tia,i,tib->ab", G, w, G)
        Jpp, Jpx, Jxx = info[:3, :3], info[:3, 3:], info[3:, 3:]
        try:
            J += Jpp - Jpx @ np.linalg.solve(Jxx, Jpx.T)
        except np.linalg.LinAlgError:
            J += Jpp
    J = 0.5 * (J + J.T)
    evals = np.linalg.eigvalsh(J)
    if evals[0] <= 1e-12 * max(evals[-1], 1e-300):
        return np.full(3, np.inf)
    cov = np.linalg.inv(J)
    return np.sqrt(np.clip(np.diag(cov), 0.0, None))


# --------------------------------------------------------------------------- forces


def _log_uniform(rng: np.random.Generator, lo: float, hi: float) -> float:
    return float(np.exp(rng.uniform(np.log(lo), np.log(hi))))


def _force(kind: str, n: int, dt: float, f0: float, rng: np.random.Generator) -> np.ndarray:
    """A commanded force of unit RMS, held over each sample.

    Parameters
    ----------
    kind : str
        One of ``_CLEAN_FORCES``.
    n : int
        Samples.
    dt : float
        Sampling interval (s).
    f0 : float
        Undamped natural frequency of the cart (Hz), around which the force is placed.
    rng : numpy.random.Generator

    Returns
    -------
    ndarray, shape (n,)
    """
    t = np.arange(n) * dt
    fs = 1.0 / dt
    f_hi = min(5.0 * f0, 0.2 * fs)
    if kind == "prbs":
        mean_hold = float(np.clip(fs / (6.0 * f0), 1.0, max(1.0, n / 10)))
        u = np.empty(n)
        level = rng.choice([-1.0, 1.0])
        i = 0
        while i < n:
            hold = int(rng.geometric(1.0 / mean_hold))
            u[i : i + hold] = level
            level = -level
            i += hold
    elif kind == "schroeder_multisine":
        T = n * dt
        k_lo = max(1, int(np.floor(f0 / 4.0 * T)))
        k_hi = max(k_lo + 3, int(np.ceil(min(4.0 * f0, 0.2 * fs) * T)))
        n_lines = int(rng.integers(4, 13))
        ks = np.unique(np.round(np.geomspace(k_lo, k_hi, n_lines)).astype(int))
        phases = -np.pi * np.arange(len(ks)) * (np.arange(len(ks)) - 1) / len(ks)
        u = np.sum(np.sin(2 * np.pi * np.outer(t, ks) / T + phases), axis=1)
    elif kind == "log_chirp":
        fa, fb = f0 / 5.0, f_hi
        if rng.random() < 0.5:
            fa, fb = fb, fa
        T = max(n * dt, dt)
        rate = np.log(fb / fa) / T
        phase = 2 * np.pi * fa * (np.expm1(rate * t) / rate)
        u = np.sin(phase + rng.uniform(0, 2 * np.pi))
    elif kind == "filtered_noise":
        fc = rng.uniform(2.0, 5.0) * f0
        a = float(np.exp(-2 * np.pi * fc * dt))
        u = lfilter([1.0 - a], [1.0, -a], rng.standard_normal(n))
    elif kind == "step_train":
        u = np.empty(n)
        i = 0
        while i < n:
            hold = max(1, int(rng.uniform(0.5, 3.0) / (f0 * dt)))
            u[i : i + hold] = rng.uniform(-1.0, 1.0)
            i += hold
    else:  # pragma: no cover - a programming error
        raise ValueError(f"msd_rig: unknown force kind {kind!r}")
    u = u - (u.mean() if kind in ("filtered_noise",) else 0.0)
    rms = float(np.sqrt(np.mean(u**2)))
    return u / rms if rms > 0 else u


# --------------------------------------------------------------------------- the CSV


def _csv(trials: list[dict], dt: float, interleave: bool) -> str:
    """TRIALS.csv (header ``trial,t,u,y,ydot``), the rows of the trials interleaved or not."""
    blocks, order = [], []
    for tr in trials:
        k = np.arange(len(tr["u"]))
        t = tr["t0"] + k * dt
        blocks.append(np.column_stack([np.full(len(k), tr["id"]), t, tr["u"], tr["y"], tr["ydot"]]))
        order.append(np.column_stack([k, np.full(len(k), tr["id"])]))
    rows = np.concatenate(blocks)
    if interleave:  # step 0 of every trial, then step 1 of every trial, ...
        keys = np.concatenate(order)
        rows = rows[np.lexsort((keys[:, 1], keys[:, 0]))]
    line = "%d,%.10g,%.10g,%.10g,%.10g\n"
    return "trial,t,u,y,ydot\n" + (line * rows.shape[0]) % tuple(rows.ravel().tolist())


# --------------------------------------------------------------------------- cases


def _rate(f0: float, rng: np.random.Generator) -> float:
    ok = [r for r in RATES_HZ if 20 * f0 <= r <= 400 * f0]
    if not ok:
        ok = [min((r for r in RATES_HZ if r >= 20 * f0), default=RATES_HZ[-1])]
    return float(rng.choice(ok))


def _sizes(rng: np.random.Generator) -> tuple[int, int]:
    n_trials = int(round(_log_uniform(rng, 1.0, 30.0)))
    steps = int(round(_log_uniform(rng, 100.0, 5000.0)))
    n_trials = max(1, min(n_trials, MAX_ROWS // steps))
    return n_trials, steps


def _pid_trial(
    A: np.ndarray,
    b: np.ndarray,
    n: int,
    dt: float,
    gains: tuple[float, float, float],
    ref: np.ndarray,
    x0: np.ndarray,
    noise_sd: tuple[float, float],
    rng: np.random.Generator | None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The rig's PID position loop: force from the noisy readings at ``t``, held to ``t+dt``."""
    kp, kd, ki = gains
    a00, a01, a10, a11 = (float(v) for v in A.ravel())
    b0, b1 = float(b[0]), float(b[1])
    sy, sv = noise_sd
    e = rng.standard_normal((n, 2)) * [sy, sv] if rng is not None else np.zeros((n, 2))
    rdot = np.gradient(ref, dt)
    x, v = float(x0[0]), float(x0[1])
    states = np.empty((n, 2))
    u = np.empty(n)
    integ = 0.0
    for t in range(n):
        states[t, 0], states[t, 1] = x, v
        y, yd = x + e[t, 0], v + e[t, 1]
        err = ref[t] - y
        integ += err * dt
        f = kp * err + kd * (rdot[t] - yd) + ki * integ
        u[t] = f
        x, v = a00 * x + a01 * v + b0 * f, a10 * x + a11 * v + b1 * f
    return u, states, states + e


def make_case(family: str, seed: int) -> dict:
    """One recorded set of trials of the rig.

    Parameters
    ----------
    family : str
        One of :data:`CASES`.
    seed : int
        Seed of the case's ``numpy.random.Generator``; the same family and seed give the
        same case.

    Returns
    -------
    dict
        ``csv_text`` (TRIALS.csv, header ``trial,t,u,y,ydot``), ``dt`` (s), ``truth``
        (``M``, ``B``, ``K`` in the units the CSV's force and position imply), ``noise_var``
        (``[var_y, var_ydot]`` of the readings), ``expect`` (``answer``, ``refuse`` or
        ``either``), ``notes`` (what was recorded, the units, the bound), and ``crb``
        (the relative Cramer-Rao bounds of M, B, K, ``inf`` where singular).

    Raises
    ------
    ValueError
        If ``family`` is not in :data:`CASES`.
    """
    if family not in CASES:
        raise ValueError(f"msd_rig: unknown family {family!r}; expected one of {', '.join(CASES)}")
    index = CASES.index(family)
    rng = np.random.default_rng([int(seed), index, 0x6D7364])
    M = _log_uniform(rng, *M_RANGE)
    B = _log_uniform(rng, *B_RANGE)
    K = _log_uniform(rng, *K_RANGE)
    f0 = math.sqrt(K / M) / (2 * math.pi)
    fs = _rate(f0, rng)
    dt = 1.0 / fs
    var_total = _log_uniform(rng, *NOISE_RANGE)
    var_v = _log_uniform(rng, *NOISE_RANGE)
    quant = 0.05 * math.sqrt(var_total)  # the laser's output resolution
    var_y = var_total - quant**2 / 12.0  # its Gaussian noise; with the rounding, var_total
    noise_var = [var_total, var_v]
    snr = _log_uniform(rng, *((0.5, 5.0) if family == "quasi_static" else (1.0, 30.0)))
    target_rms = snr * math.sqrt(var_y)
    n_trials, steps = _sizes(rng)
    if family == "too_short":
        n_trials, steps = 1, int(rng.integers(2, 9))
    if family == "quasi_static":
        n_trials = min(n_trials, 3)
    A, b = discretise(M, B, K, dt)
    w0 = 2 * math.pi * f0
    interleave = bool(rng.random() < 0.3) and family != "too_short"
    first_id = int(rng.integers(0, 2))
    clocked = bool(rng.random() < 0.5)
    kind = family if family in _CLEAN_FORCES else str(rng.choice(_CLEAN_FORCES))

    starts: list[np.ndarray] = []
    trials: list[dict] = []
    extra = ""
    gains = (0.0, 0.0, 0.0)
    if family == "pid_tracking":
        guess = np.exp(rng.uniform(np.log(0.5), np.log(2.0), 3)) * [M, B, K]
        wc = rng.uniform(1.0, 3.0) * w0
        kp = max(guess[0] * wc**2 - guess[2], 0.0)
        kd = max(2 * 0.7 * guess[0] * wc - guess[1], 0.0)
        ki = 0.1 * kp * wc
        gains = (kp, kd, ki)
        extra = (
            f"; PID gains kp={kp:.4g} kd={kd:.4g} ki={ki:.4g} from a model guessed "
            f"M,B,K = {guess[0]:.3g},{guess[1]:.3g},{guess[2]:.3g}, fed the noisy readings"
        )

    f_tone = f0 * _log_uniform(rng, 0.3, 3.0)
    for _ in range(n_trials):
        n = steps if family == "too_short" else max(100, int(steps * rng.uniform(0.5, 1.0)))
        moving = family not in ("clamped", "constant_push", "quasi_static") and (
            family == "free_decay" or rng.random() < 0.5
        )
        x0 = (
            np.array([rng.standard_normal(), w0 * rng.standard_normal()]) * target_rms
            if moving
            else np.zeros(2)
        )
        obs = None
        if family == "pid_tracking":
            levels = _force("step_train", n, dt, f0 / 2.0, rng)
            a = float(np.exp(-w0 * dt))
            ref = lfilter([(1 - a) ** 2], [1.0, -2 * a, a * a], levels)
            _, unit, _ = _pid_trial(A, b, n, dt, gains, ref, np.zeros(2), (0.0, 0.0), None)
            scale = target_rms / max(float(np.sqrt(np.mean(unit[:, 0] ** 2))), 1e-300)
            noise_sd = (math.sqrt(var_y), math.sqrt(var_v))
            u, states, obs = _pid_trial(A, b, n, dt, gains, ref * scale, x0, noise_sd, rng)
        elif family == "clamped":
            u = _force(kind, n, dt, f0, rng) * K * target_rms
            states = np.zeros((n, 2))
        elif family == "free_decay":
            u = np.zeros(n)
            states = simulate(A, b, u, x0)
        elif family == "single_tone":
            H = 1.0 / (K - M * (2 * math.pi * f_tone) ** 2 + 1j * B * 2 * math.pi * f_tone)
            amp = target_rms * math.sqrt(2) / abs(H)
            # the steady state of the held tone: x_t = Re(amp e^{i(w t + phase)} (zI - A)^-1 b)
            z = np.exp(2j * math.pi * f_tone * dt)
            Hd = np.linalg.solve(z * np.eye(2) - A, b.astype(complex))
            arg = 2 * math.pi * f_tone * dt * np.arange(n) + rng.uniform(0, 2 * np.pi)
            u = amp * np.cos(arg)
            states = amp * np.real(np.outer(np.exp(1j * arg), Hd))
            x0 = states[0].copy()
        elif family == "constant_push":
            level = target_rms * K * float(rng.choice([-1.0, 1.0]))
            u = np.full(n, level)
            x0 = np.array([level / K, 0.0])
            states = simulate(A, b, u, x0)
        elif family == "coil_lag":
            u = _force(kind, n, dt, f0, rng)
            tau = rng.uniform(0.2, 1.0) * dt
            aug = np.zeros((4, 4))
            aug[0, 1] = 1.0
            aug[1, 0], aug[1, 1], aug[1, 2] = -K / M, -B / M, 1.0 / M
            aug[2, 2], aug[2, 3] = -1.0 / tau, 1.0 / tau
            E = expm_small(aug * dt)
            A3, b3 = E[:3, :3], E[:3, 3].copy()
            unit = _simulate_loop(A3, b3, u, np.zeros(3))
            u = u * target_rms / max(float(np.sqrt(np.mean(unit[:, 0] ** 2))), 1e-300)
            states = _simulate_loop(A3, b3, u, np.array([x0[0], x0[1], u[0]]))[:, :2]
            extra = f"; the coil's force lags the command (first order, tau = {tau / dt:.2f} dt)"
        else:
            if family == "quasi_static":  # 2-4 sinusoids at 2-10 % of the resonance
                t = np.arange(n) * dt
                fq = f0 * rng.uniform(0.02, 0.1, int(rng.integers(2, 5)))
                ph = rng.uniform(0, 2 * np.pi, len(fq))
                u = np.sum(np.sin(2 * np.pi * np.outer(t, fq) + ph), axis=1)
                rms = float(np.sqrt(np.mean(u**2)))
                u = u / rms
                # start in the sinusoids' steady state, Re(c (zI - A)^-1 b), no transient
                x0 = np.zeros(2)
                for f, p in zip(fq, ph, strict=True):
                    z = np.exp(2j * np.pi * f * dt)
                    Hd = np.linalg.solve(z * np.eye(2) - A, b.astype(complex))
                    x0 = x0 + np.real(-1j * np.exp(1j * p) * Hd) / rms
            else:
                u = _force(kind, n, dt, f0, rng)
            unit = simulate(A, b, u, x0 if family == "quasi_static" else np.zeros(2))
            gain = target_rms / max(float(np.sqrt(np.mean(unit[:, 0] ** 2))), 1e-300)
            u = u * gain
            if family == "quasi_static":
                x0 = x0 * gain
            states = simulate(A, b, u, x0)
            if family == "velocity_by_difference":
                # the encoder one sample before the first row gives the first quotient
                xm1 = np.linalg.solve(A, x0 - b * u[0])
                prev = np.concatenate([[xm1[0]], states[:-1, 0]])
                states = np.column_stack([states[:, 0], (states[:, 0] - prev) / dt])
                extra = "; velocity = backward difference of an encoder, (x_t - x_{t-1}) / dt"
        starts.append(np.asarray(x0, dtype=float))
        trials.append({"u": np.asarray(u, dtype=float), "states": states, "obs": obs, "n": n})
    # readings
    u_written_list = []
    for i, tr in enumerate(trials):
        n = tr["n"]
        if tr["obs"] is not None:  # the PID loop's own readings, which it acted on
            y = tr["obs"][:, 0].copy()
            yd = tr["obs"][:, 1].copy()
        else:
            y = tr["states"][:, 0] + rng.standard_normal(n) * math.sqrt(var_y)
            yd = tr["states"][:, 1] + rng.standard_normal(n) * math.sqrt(var_v)
        y = np.round(y / quant) * quant
        u_w = tr["u"].copy()
        if family == "load_cell":
            rho = rng.uniform(0.003, 0.01)
            u_w = u_w + rng.standard_normal(n) * rho * float(np.sqrt(np.mean(u_w**2)))
            if i == 0:
                extra = f"; force read by a load cell with noise {100 * rho:.2g} % of its RMS"
        u_written_list.append(u_w)
        t0 = round(float(rng.uniform(0.0, 100.0)), 3) if clocked else 0.0
        trials[i].update({"id": first_id + i, "t0": t0, "y": y, "ydot": yd})

    # the bound, from the force as written in newtons
    if family in ("clamped", "too_short"):  # nothing of M, B, K is in the readings
        crb = np.full(3, np.inf)
    else:
        crb = relative_crb(M, B, K, dt, u_written_list, starts, (noise_var[0], noise_var[1]))
    worst = float(np.max(crb))
    lengths = [tr["n"] for tr in trials]

    unit_factor, unit_name = 1.0, "N"
    if family == "force_mN":
        unit_factor, unit_name = 1000.0, "mN"
    elif family == "force_lbf":
        unit_factor, unit_name = 1.0 / LBF_IN_N, "lbf"
    for tr, u_w in zip(trials, u_written_list, strict=True):
        tr["u"] = u_w * unit_factor
    truth = {"M": M * unit_factor, "B": B * unit_factor, "K": K * unit_factor}

    if family in _REFUSE_BY_DESIGN or worst >= REFUSE_ABOVE:
        expect = "refuse"
    elif family in _MISMATCH or worst > ANSWER_BELOW:
        expect = "either"
    else:
        expect = "answer"

    what = {
        "clamped": "the cart clamped by its brake while the coil pushes: the readings are noise",
        "free_decay": "the cart released from a displaced state with the coil off (u = 0)",
        "single_tone": "one sinusoid, one frequency in every trial, recorded in its steady state",
        "constant_push": "a constant force, the cart at rest at its equilibrium",
        "too_short": "a handful of samples",
        "pid_tracking": "a PID position loop tracking a smoothed staircase reference",
        "quasi_static": f"sinusoids far below the resonance (under {f0 / 10:.3g} Hz) in steady state",
    }.get(family, f"{kind} force commanded and held")
    units = (
        f"force in {unit_name}, position in m, velocity in m/s: M in {unit_name} s^2/m, "
        f"B in {unit_name} s/m, K in {unit_name}/m"
        + (f" (the rig's kg, N s/m, N/m times {unit_factor:.6g})" if unit_factor != 1.0 else "")
    )
    notes = (
        f"rig {family}: {what}{extra}; M={M:.4g} kg, B={B:.4g} N s/m, K={K:.4g} N/m "
        f"(f0 = {f0:.3g} Hz, zeta = {B / (2 * math.sqrt(K * M)):.3g}); {n_trials} trial(s) of "
        f"{min(lengths)}-{max(lengths)} steps at {fs:g} Hz; {units}; readings noise var "
        f"{noise_var[0]:.3g} (y, incl. laser resolution {quant:.3g}), {noise_var[1]:.3g} (ydot); position RMS about "
        f"{snr:.3g} noise std; relative Cramer-Rao bound M {crb[0]:.3g}, B {crb[1]:.3g}, "
        f"K {crb[2]:.3g}"
        + ("; rows of the trials interleaved" if interleave else "")
        + ("; t from the rig's clock" if clocked else "")
    )
    return {
        "csv_text": _csv(trials, dt, interleave),
        "dt": dt,
        "truth": truth,
        "noise_var": noise_var,
        "expect": expect,
        "notes": notes,
        "crb": [float(c) for c in crb],
    }
