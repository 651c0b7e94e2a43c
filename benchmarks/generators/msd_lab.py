"""A mass-spring-damper recorded in a lab: TRIALS.csv cases written without mirrorsim.

The object is a point mass on a spring and a damper, ``M x'' + B x' + K x = f(t)`` in
continuous time.  Over one fine time step ``h`` the force is either held (zero-order hold)
or moves linearly between two samples (first-order hold); both are integrated exactly
with the matrix exponential of an augmented system (Van Loan), so the only error is that of
representing a smooth force by straight pieces ``h = dt / 8`` long.  Forces that the lab's
controller holds between samples (multisines, steps, chirps, white noise, a tracking
controller) are exact; a force that varies within a sample (a shaker driven by a continuous
signal that is only sampled at the recording rate) is integrated on the fine grid.

The sensors: a position sensor and a velocity sensor, each read at the sample times with
independent Gaussian noise of a stated variance (0.01-1.0, drawn log-uniform, independently).
Two families model what a real lab may add and say so in ``truth``: a sensor delay (the
readings at ``t`` are those of ``t - d``, ``d`` an eighth to a half of a sample) and a
velocity sensor behind a first-order low-pass (a tachometer, time constant 0.2-2 samples).

Objects: M 0.1-10 kg, B 0.05-10 N s/m, K 0.5-100 N/m, log-uniform; 1-30 trials of 100-5000
steps (log-uniform) at a rate of 50-500 Hz (log-uniform, whole Hz).  ``expect`` comes from
this generator's own Cramer-Rao bound (output error, the initial state of every trial an
unknown, sensitivities by central differences of the simulator): ``"answer"`` when the
bound on every relative error is at most 10 %, ``"refuse"`` above 30 % (and for the
families that determine nothing: a motionless object, a single sinusoid, too few samples),
``"either"`` in between and wherever the recording departs from the documented format
(continuous force, sensor delay, velocity lag, a constant force).

Only numpy, scipy and the standard library are imported.
"""

from __future__ import annotations

import functools
import io
import zlib
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.signal import lfilter

M_RANGE = (0.1, 10.0)
B_RANGE = (0.05, 10.0)
K_RANGE = (0.5, 100.0)
NOISE_VAR_RANGE = (0.01, 1.0)
TRIALS_RANGE = (1, 30)
STEPS_RANGE = (100, 5000)
RATE_RANGE = (50, 500)
SNR_RANGE = (2.0, 40.0)
"""RMS of the noise-free position over the position noise's standard deviation."""
ANSWER_BOUND = 0.10
"""Largest Cramer-Rao relative std of M, B, K for which an answer is expected."""
REFUSE_BOUND = 0.30
"""Above this Cramer-Rao relative std a refusal is expected."""
N_SUB = 8
"""Fine steps per sample for forces that vary within a sample and for sensor delays."""
HEADER = "trial,t,u,y,ydot"

FAMILIES = {
    "multisine": "3-5 sinusoids, held between samples",
    "multisine_continuous": "3-5 sinusoids, continuous, sampled at t (varies within a sample)",
    "steps": "random steps of random dwell, held; rows of the trials interleaved at times",
    "chirp": "logarithmic sine sweep, held between samples",
    "white_noise": "independent Gaussian force each sample, held",
    "closed_loop": "a PD tracking controller with feed-forward from a wrong model guess",
    "force_mN": "multisine written in mN instead of N",
    "force_kN": "multisine written in kN instead of N",
    "sensor_delay": "multisine, both sensors read d = dt/8..dt/2 late",
    "velocity_lag": "multisine, velocity sensor behind a first-order low-pass",
    "constant_force": "a constant force switched on at t = 0 on an object at rest (a step)",
    "motionless": "an object at rest under a constant force (some noise-free)",
    "single_sine": "one sinusoid, same frequency in every trial, steady state",
    "too_few": "1-2 trials of 2-8 samples",
}
CASES: tuple[str, ...] = tuple(FAMILIES)

_MISMATCHED = {"multisine_continuous", "sensor_delay", "velocity_lag", "constant_force"}
_NOTHING_DETERMINED = {"motionless", "single_sine", "too_few"}
_RANDOM_START = {
    "multisine",
    "multisine_continuous",
    "chirp",
    "steps",
    "white_noise",
    "force_mN",
    "force_kN",
    "sensor_delay",
    "velocity_lag",
    "too_few",
}


@dataclass(frozen=True)
class _Sensors:
    delay_sub: int = 0
    """Sensor delay in fine steps of ``dt / n_sub``."""
    lag: float = 0.0
    """Time constant of the velocity sensor's low-pass (s); 0 for none."""


@dataclass(frozen=True)
class _Trial:
    force: np.ndarray
    """Force on the fine grid, shape ``((n + 1) * n_sub + 1,)``, from ``t = -dt``."""
    state0: np.ndarray
    """State at ``t = -dt``, shape ``(2,)`` or ``(3,)`` with a velocity lag."""
    u_csv: np.ndarray
    """The force column as recorded (N), shape ``(n,)``."""


def _loguniform(rng: np.random.Generator, lo: float, hi: float) -> float:
    return float(np.exp(rng.uniform(np.log(lo), np.log(hi))))


def _loguniform_int(rng: np.random.Generator, lo: int, hi: int) -> int:
    return int(min(hi, np.floor(np.exp(rng.uniform(np.log(lo), np.log(hi + 1))))))


def _system(theta: np.ndarray, lag: float) -> tuple[np.ndarray, np.ndarray]:
    """Continuous-time ``A`` and ``b`` of the object (and the velocity filter).

    Parameters
    ----------
    theta : ndarray, shape (3,)
        ``log M, log B, log K``.
    lag : float
        Velocity sensor time constant (s); 0 for a direct velocity sensor.

    Returns
    -------
    A : ndarray, shape (n, n)
    b : ndarray, shape (n,)
        ``n = 2`` (position, velocity) or 3 (and the filtered velocity).
    """
    m, b_, k = np.exp(theta)
    if lag > 0:
        a = np.array([[0.0, 1.0, 0.0], [-k / m, -b_ / m, 0.0], [0.0, 1.0 / lag, -1.0 / lag]])
        return a, np.array([0.0, 1.0 / m, 0.0])
    return np.array([[0.0, 1.0], [-k / m, -b_ / m]]), np.array([0.0, 1.0 / m])


def _expm(a: np.ndarray) -> np.ndarray:
    """Matrix exponential of a small matrix: scaling and squaring of an order-16 Taylor sum.

    The norm is scaled below 1/2 first, so the truncation error is below 1e-20 of the
    result; on the 3x3 to 5x5 matrices here it is far faster than a general Pade routine.
    """
    norm = float(np.abs(a).sum(axis=0).max())
    squarings = max(0, int(np.ceil(np.log2(norm / 0.5)))) if norm > 0 else 0
    x = a / 2.0**squarings
    term = np.eye(a.shape[0])
    total = term.copy()
    for j in range(1, 17):
        term = term @ x / j
        total += term
    for _ in range(squarings):
        total = total @ total
    return total


def _discretise(a: np.ndarray, b: np.ndarray, h: float, linear: bool):
    """Exact transition over ``h`` for a held (``linear=False``) or linear force.

    Returns ``Phi, G0, G1`` with ``s(t + h) = Phi s(t) + G0 f(t) + G1 f(t + h)``.
    """
    n = a.shape[0]
    f = np.zeros((n + 2, n + 2))
    f[:n, :n] = a
    f[:n, n] = b
    f[n, n + 1] = 1.0
    e = _expm(f * h)
    phi = e[:n, :n]
    if not linear:
        return phi, e[:n, n], np.zeros(n)
    g1 = e[:n, n + 1] / h
    return phi, e[:n, n] - g1, g1


def _propagate(phi, g0, g1, force: np.ndarray, s0: np.ndarray) -> np.ndarray:
    """States ``s_j`` for ``s_{j+1} = Phi s_j + G0 f_j + G1 f_{j+1}``, shape ``(len(f), n)``."""
    lam, v = np.linalg.eig(phi)
    if np.linalg.cond(v) < 1e8:
        vinv = np.linalg.inv(v)
        q0, h0, h1 = vinv @ s0, vinv @ g0, vinv @ g1
        q = np.empty((force.size, lam.size), dtype=complex)
        for i, li in enumerate(lam):
            w = np.zeros(force.size, dtype=complex)
            w[1:] = h0[i] * force[:-1] + h1[i] * force[1:]
            q[:, i] = lfilter([1.0], [1.0, -li], w, zi=np.array([q0[i]]))[0]
        return (q @ v.T).real
    s = np.empty((force.size, s0.size))
    s[0] = s0
    for j in range(force.size - 1):
        s[j + 1] = phi @ s[j] + g0 * force[j] + g1 * force[j + 1]
    return s


@functools.lru_cache(maxsize=64)
def _transition(theta: tuple[float, float, float], h: float, linear: bool, lag: float):
    """``_discretise`` of the object ``theta`` (cached: every trial of a case shares it)."""
    return _discretise(*_system(np.asarray(theta), lag), h, linear)


def _observe(theta, trial: _Trial, dt: float, n_sub: int, linear: bool, sensors: _Sensors):
    """Noise-free sensor readings at ``t_k = k dt``, shape ``(n, 2)`` (position, velocity)."""
    key = tuple(float(v) for v in theta)
    phi, g0, g1 = _transition(key, dt / n_sub, linear, sensors.lag)
    s = _propagate(phi, g0, g1, trial.force, trial.state0)
    n = trial.u_csv.size
    idx = (np.arange(n) + 1) * n_sub - sensors.delay_sub
    vel = 2 if sensors.lag > 0 else 1
    return np.column_stack([s[idx, 0], s[idx, vel]])


def _held(u: np.ndarray, u_pre: float, n_sub: int) -> np.ndarray:
    """Fine-grid force for samples ``u`` held from ``t_k`` to ``t_k + dt`` (``u_pre`` before 0)."""
    k = np.arange((u.size + 1) * n_sub + 1) // n_sub - 1
    return np.where(k < 0, u_pre, u[np.clip(k, 0, u.size - 1)])


def _continuous(g: Callable[[np.ndarray], np.ndarray], n: int, dt: float, n_sub: int):
    """Fine-grid force of a continuous signal ``g(t)`` and its samples at ``t_k``."""
    t_fine = -dt + np.arange((n + 1) * n_sub + 1) * (dt / n_sub)
    return g(t_fine), g(np.arange(n) * dt)


def _band(rng: np.random.Generator, f0: float, rate: float, duration: float):
    """Excitation band (Hz): around the resonance, or the issue's fixed 0.2-3 Hz lab band."""
    if rng.uniform() < 0.7:
        lo, hi = f0 * _loguniform(rng, 0.2, 0.7), f0 * _loguniform(rng, 1.5, 5.0)
    else:
        lo, hi = 0.2, 3.0
    hi = min(hi, rate / 5.0)
    lo = min(max(lo, 1.0 / duration), hi / 2.0)
    return lo, hi


def _multisine(rng: np.random.Generator, lo: float, hi: float):
    """A sum of 3-5 sinusoids in ``[lo, hi]`` Hz and its first two derivatives."""
    n = int(rng.integers(3, 6))
    w = 2 * np.pi * np.exp(rng.uniform(np.log(lo), np.log(hi), n))
    amp = rng.uniform(0.5, 1.0, n)
    ph = rng.uniform(0, 2 * np.pi, n)

    def g(t, d=0):
        arg = np.outer(np.atleast_1d(t), w) + ph
        terms = (np.sin, np.cos, lambda x: -np.sin(x))[d](arg) * amp * w**d
        return terms.sum(axis=1)

    return g


def _chirp(rng: np.random.Generator, lo: float, hi: float, duration: float):
    """A logarithmic sweep from ``lo`` to ``hi`` Hz over ``duration`` s."""
    ratio = hi / lo
    ph = rng.uniform(0, 2 * np.pi)

    def g(t):
        return np.sin(
            2 * np.pi * lo * duration / np.log(ratio) * (ratio ** (t / duration) - 1) + ph
        )

    return g


def _steps(rng: np.random.Generator, n: int, dt: float) -> np.ndarray:
    """Random levels in [-1, 1] held for exponential dwell times (mean 0.05-2 s, >= 2 samples)."""
    mean_dwell = max(2.0, _loguniform(rng, 0.05, 2.0) / dt)
    u = np.empty(n)
    k = 0
    while k < n:
        d = max(2, int(rng.exponential(mean_dwell)))
        u[k : k + d] = rng.uniform(-1, 1)
        k += d
    return u


def _closed_loop(rng, theta, dt, n, lo, hi, snr_y, noise):
    """A PD tracking controller with a feed-forward from a wrong guess of the object.

    ``u_k = M' r'' + B' r' + K' r + M' (wc^2 (r - y_k) + 2 0.7 wc (r' - ydot_k))`` with the
    noisy readings ``y_k, ydot_k`` and each of ``M', B', K'`` the truth times a factor
    0.5-2; the force is held over the sample.  Returns the recorded force, shape ``(n,)``.
    """
    guess = np.exp(theta) * np.exp(np.clip(rng.normal(0, 0.4, 3), np.log(0.5), np.log(2)))
    ref = _multisine(rng, lo, min(hi, 1.0 / (20 * dt)))
    t = np.arange(n) * dt
    r, r1, r2 = ref(t), ref(t, 1), ref(t, 2)
    scale = snr_y * np.sqrt(noise[0]) / np.sqrt(np.mean(r**2))
    r, r1, r2 = r * scale, r1 * scale, r2 * scale
    ff = guess[0] * r2 + guess[1] * r1 + guess[2] * r
    a, b = _system(theta, 0.0)
    phi, g0, _ = _discretise(a, b, dt, False)
    wc = (
        2
        * np.pi
        * min(1.0 / (25 * dt), max(2 * np.sqrt(np.exp(theta[2] - theta[0])) / (2 * np.pi), hi))
    )
    e_y, e_v = noise[2], noise[3]
    for _ in range(8):
        kp, kd = guess[0] * wc**2, guess[0] * 2 * 0.7 * wc
        s = np.zeros(2)
        u = np.empty(n)
        for k in range(n):
            u[k] = ff[k] + kp * (r[k] - s[0] - e_y[k]) + kd * (r1[k] - s[1] - e_v[k])
            s = phi @ s + g0 * u[k]
        if np.all(np.isfinite(u)) and np.abs(s[0]) < 1e3 * scale:
            return u
        wc /= 2
    return ff


def _crb(theta, trials, dt, n_sub, linear, sensors, noise_var):
    """Cramer-Rao relative std of M, B, K (output error, initial states unknown), shape (3,)."""
    w = 1.0 / np.sqrt(np.maximum(np.asarray(noise_var, float), 1e-6))
    delta = 1e-4
    j_eff = np.zeros((3, 3))
    n_state = trials[0].state0.size
    for tr in trials:
        cols = []
        for i in range(3):
            step = np.zeros(3)
            step[i] = delta
            plus = _observe(theta + step, tr, dt, n_sub, linear, sensors)
            minus = _observe(theta - step, tr, dt, n_sub, linear, sensors)
            cols.append(((plus - minus) / (2 * delta) * w).ravel())
        for m in range(n_state):
            e = np.zeros(n_state)
            e[m] = 1.0
            free = _Trial(np.zeros_like(tr.force), e, tr.u_csv)
            cols.append((_observe(theta, free, dt, n_sub, linear, sensors) * w).ravel())
        s = np.column_stack(cols)
        j = s.T @ s
        j_eff += j[:3, :3] - j[:3, 3:] @ np.linalg.pinv(j[3:, 3:]) @ j[3:, :3]
    d = np.sqrt(np.maximum(np.diag(j_eff), 1e-300))
    corr = j_eff / np.outer(d, d)
    if not np.all(np.isfinite(corr)) or np.linalg.cond(corr) > 1e12:
        return np.full(3, np.inf)
    return np.sqrt(np.maximum(np.diag(np.linalg.inv(corr)), 0)) / d


def _expect(family: str, crb: np.ndarray) -> str:
    worst = float(np.max(crb))
    if family in _NOTHING_DETERMINED or worst > REFUSE_BOUND:
        return "refuse"
    if family in _MISMATCHED or worst > ANSWER_BOUND:
        return "either"
    return "answer"


def _csv(trials, dt: float, y: list[np.ndarray], unit: float, interleave: bool) -> str:
    rows = []
    for i, (tr, yi) in enumerate(zip(trials, y, strict=True)):
        for k in range(tr.u_csv.size):
            rows.append((k, i + 1, tr.u_csv[k] * unit, yi[k, 0], yi[k, 1]))
    if not interleave:
        rows.sort(key=lambda r: (r[1], r[0]))
    out = io.StringIO()
    out.write(HEADER + "\n")
    for k, i, u, p, v in rows:
        out.write(f"{i},{k * dt:.9g},{u:.9g},{p:.9g},{v:.9g}\n")
    return out.getvalue()


def make_case(family: str, seed: int) -> dict:
    """One recorded experiment of family ``family``, deterministic in ``seed``.

    Parameters
    ----------
    family : str
        One of ``CASES``.
    seed : int
        Seed of the case's ``numpy.random.Generator`` (with the family's name).

    Returns
    -------
    dict
        ``csv_text`` (TRIALS.csv: ``trial,t,u,y,ydot``, ``u`` the force from ``t`` to
        ``t + dt``, ``y, ydot`` the readings at ``t``), ``dt`` (s), ``truth`` (``M, B, K`` in
        the units the CSV's force implies, ``units``, ``f0_hz``, ``sensor_delay_s``,
        ``velocity_lag_s``), ``noise_var`` (``[var_y, var_ydot]``), ``expect``
        (``"answer" | "refuse" | "either"``), ``notes``, ``crb_relative_std``
        (``{"M", "B", "K"}``), ``n_trials``, ``n_steps`` (total samples), ``force_unit_N``
        (the CSV's force unit in N: 1e-3 for mN).
    """
    if family not in FAMILIES:
        raise ValueError(f"unknown family {family!r}; known: {', '.join(CASES)}")
    rng = np.random.default_rng([zlib.crc32(family.encode()), int(seed)])
    theta = np.log(
        [_loguniform(rng, *M_RANGE), _loguniform(rng, *B_RANGE), _loguniform(rng, *K_RANGE)]
    )
    m, b_, k = np.exp(theta)
    f0 = float(np.sqrt(k / m) / (2 * np.pi))
    rate = float(round(_loguniform(rng, *RATE_RANGE)))
    dt = 1.0 / rate
    n_trials = _loguniform_int(rng, *TRIALS_RANGE)
    n_steps = _loguniform_int(rng, *STEPS_RANGE)
    if family == "too_few":
        n_trials, n_steps = int(rng.integers(1, 3)), int(rng.integers(2, 9))
    noise = [_loguniform(rng, *NOISE_VAR_RANGE), _loguniform(rng, *NOISE_VAR_RANGE)]
    if family == "motionless" and seed % 3 == 0:
        noise = [0.0, 0.0]
    snr = _loguniform(rng, *SNR_RANGE)
    lengths = [
        int(
            np.clip(round(n_steps * rng.uniform(0.8, 1.2)), 2 if family == "too_few" else 100, 5000)
        )
        for _ in range(n_trials)
    ]
    if family == "too_few":
        lengths = [n_steps] * n_trials
    duration = n_steps * dt
    lo, hi = _band(rng, f0, rate, duration)
    sensors = _Sensors()
    if family == "sensor_delay":
        sensors = _Sensors(delay_sub=int(rng.integers(1, N_SUB // 2 + 1)))
    elif family == "velocity_lag":
        sensors = _Sensors(lag=_loguniform(rng, 0.2, 2.0) * dt)
    linear = family in {"multisine_continuous", "single_sine"}
    n_sub = N_SUB if (linear or sensors.delay_sub) else 1
    n_state = 3 if sensors.lag > 0 else 2
    w_single = 2 * np.pi * _loguniform(rng, lo, hi)
    level = rng.choice([-1.0, 1.0]) * _loguniform(rng, 0.5, 5.0)

    trials, noises = [], []
    for n in lengths:
        e = rng.normal(size=(2, n)) * np.sqrt(noise)[:, None]
        noises.append(e.T)
        at_rest = rng.uniform() < 0.5
        amp, ph = rng.uniform(0.5, 1.5), rng.uniform(0, 2 * np.pi)
        if family == "multisine_continuous":
            force, u = _continuous(_multisine(rng, lo, hi), n, dt, n_sub)
        elif family == "single_sine":
            force, u = _continuous(
                lambda t, a=amp, p=ph: a * np.cos(w_single * t + p), n, dt, n_sub
            )
        elif family == "chirp":
            force, u = _continuous(_chirp(rng, lo, hi, n * dt), n, dt, 1)
            force = _held(u, u[0], n_sub)
        elif family == "steps":
            u = _steps(rng, n, dt)
            force = _held(u, 0.0 if at_rest else u[0], n_sub)
        elif family == "white_noise":
            u = rng.normal(size=n)
            force = _held(u, 0.0 if at_rest else u[0], n_sub)
        elif family == "closed_loop":
            u = _closed_loop(rng, theta, dt, n, lo, hi, snr, [*noise, e[0], e[1]])
            force = _held(u, 0.0, n_sub)
        elif family in {"constant_force", "motionless"}:
            u = np.full(n, level)
            force = _held(u, 0.0 if family == "constant_force" else level, n_sub)
        else:
            _, u = _continuous(_multisine(rng, lo, hi), n, dt, 1)
            force = _held(u, 0.0 if at_rest else u[0], n_sub)
        s0 = np.zeros(n_state)
        if family == "motionless":
            s0[0] = level / k
        elif family == "single_sine":
            # on the steady state of a cos(w t + p) at t = -dt: no transient to learn from
            h = 1.0 / (k - m * w_single**2 + 1j * b_ * w_single)
            z = amp * np.exp(1j * (ph - w_single * dt))
            s0[:2] = [(h * z).real, (1j * w_single * h * z).real]
        trials.append(_Trial(force, s0, u))

    # Scale the force (and a steady state) so that the position's RMS is `snr` noise
    # standard deviations: the readings are linear in both.
    if family not in {"closed_loop", "motionless"}:
        y0 = np.concatenate(
            [_observe(theta, tr, dt, n_sub, linear, sensors)[:, 0] for tr in trials]
        )
        scale = snr * np.sqrt(noise[0]) / max(float(np.sqrt(np.mean(y0**2))), 1e-300)
        trials = [_Trial(tr.force * scale, tr.state0 * scale, tr.u_csv * scale) for tr in trials]
    if family in _RANDOM_START:
        # half of the trials start in motion (cut from a longer recording)
        for tr in trials:
            if rng.uniform() < 0.5:
                tr.state0[0] = rng.normal(0, 0.5) * snr * np.sqrt(noise[0])
                tr.state0[1:] = rng.normal(0, 0.5) * snr * np.sqrt(noise[0]) * 2 * np.pi * f0

    clean = [_observe(theta, tr, dt, n_sub, linear, sensors) for tr in trials]
    readings = [c + e for c, e in zip(clean, noises, strict=True)]
    crb = _crb(theta, trials, dt, n_sub, linear, sensors, noise)
    expect = _expect(family, crb)
    unit, units = 1.0, "kg, N s/m, N/m (force in N)"
    if family == "force_mN":
        unit, units = 1e3, "mN s^2/m (= g), mN s/m, mN/m (force in mN)"
    elif family == "force_kN":
        unit, units = 1e-3, "kN s^2/m (= t), kN s/m, kN/m (force in kN)"
    interleave = family == "steps" and seed % 3 == 1
    csv_text = _csv(trials, dt, readings, unit, interleave)
    truth = {
        "M": float(m * unit),
        "B": float(b_ * unit),
        "K": float(k * unit),
        "units": units,
        "f0_hz": f0,
        "sensor_delay_s": sensors.delay_sub * dt / n_sub,
        "velocity_lag_s": sensors.lag,
    }
    crb_d = {p: float(c) for p, c in zip("MBK", crb, strict=True)}
    notes = (
        f"{family}: {FAMILIES[family]}; {len(trials)} trial(s), {sum(lengths)} samples at "
        f"{rate:g} Hz; f0 {f0:.3g} Hz; band {lo:.3g}-{hi:.3g} Hz; position SNR {snr:.3g}; "
        f"Cramer-Rao relative std M {crb[0]:.3g}, B {crb[1]:.3g}, K {crb[2]:.3g}"
        + (f"; sensor delay {truth['sensor_delay_s']:.3g} s" if sensors.delay_sub else "")
        + (f"; velocity lag {sensors.lag:.3g} s" if sensors.lag else "")
        + ("; rows of the trials interleaved" if interleave else "")
    )
    return {
        "csv_text": csv_text,
        "dt": dt,
        "truth": truth,
        "noise_var": [float(v) for v in noise],
        "expect": expect,
        "notes": notes,
        "crb_relative_std": crb_d,
        "n_trials": len(trials),
        "n_steps": int(sum(lengths)),
        "force_unit_N": 1.0 / unit,
    }
