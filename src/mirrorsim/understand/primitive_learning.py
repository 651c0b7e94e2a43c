"""Learning phase-indexed movement primitives from recorded people (issue 9).

The model is the hub's (:mod:`mirrorsim.models.primitives`: a label's mixture of mean paths
with its deviation process, a coupled pair); here it is fitted from a label's
demonstrations, and the label posterior's temperature is chosen:

* :func:`fit_component_model`: a model of a given kind and number of components ``K``
  (k-means over the demonstrations resampled to ``P`` phase points, start offsets faded out
  along the mean path first); the noises from the residuals of the demonstrations about
  their component (the AR(1) fit of the deviation), the speeds from their durations
  (log-normal per component);
* :func:`fit_label`: the kind (``"primitive"`` with ``K = 1, 2, 4, 8`` or ``"in-place"``: one
  place, the mean of the positions, and the deviation's drift around it: drawing, cutting,
  gluing, writing) chosen by held-out likelihood under the phase-indexed filter
  (:mod:`mirrorsim.understand.primitives`);
* :func:`cross_validated_temperature`: the temperature ``tau`` of the tempered label
  posterior ``p(i | z_1:t) ∝ p(i) p(z_1:t | i)^(1 / tau)`` by cross-validation on the
  training demonstrations (1 is plain Bayes): the models' own misfit to a new recording is
  evidence the plain posterior counts in full.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray

from mirrorsim.models.primitives import (
    N_PHASE,
    PRIMITIVE_KINDS,
    PrimitiveModel,
    path_at,
    progress_at,
    progress_of,
)
from mirrorsim.understand.calibration import fit_temperature, fit_temperature_schedule
from mirrorsim.understand.primitives import (
    PrimitiveConfig,
    label_log_evidence,
    primitive_repertoire,
    run_primitive_filter,
)

__all__ = [
    "COMPONENTS",
    "fit_component_model",
    "fit_label",
    "register_paths",
    "phase_profile",
    "fade_profile",
    "cross_validated_temperature",
]

Array = NDArray[np.float64]
IntArray = NDArray[np.int64]

#: The model kinds (the hub's).
KINDS = PRIMITIVE_KINDS
#: Candidate numbers of components of a "primitive" label (held-out likelihood picks one).
COMPONENTS = (1, 2, 4, 8)


def cross_validated_temperature(
    recordings: Mapping[str, Sequence[tuple[Array, Array]]],
    models: Sequence[PrimitiveModel],
    *,
    sigma_o: float,
    prior: ArrayLike | None,
    rng: np.random.Generator,
    n_folds: int = 3,
    max_scored: int = 6,
    n_particles: int = 500,
    schedule: bool = False,
    options: Mapping[str, bool] | None = None,
) -> tuple[float, dict[float, float]] | tuple[float, float, dict[tuple[float, float], float]]:
    """The label posterior's temperature, by cross-validation over the demonstrations.

    The recordings of every label are dealt into ``n_folds`` folds (seeded shuffle); for
    each fold every label's model is refitted on the other folds (of the kind and number
    of components already chosen, :func:`fit_component_model`) and the bank of filters
    (``n_particles``, untempered) run on at most ``max_scored`` held-out recordings per
    label. :func:`mirrorsim.understand.calibration.fit_temperature` then picks the
    temperature whose tempered posterior has the best mean Brier score at 10 %, 20 %, ...,
    100 % of each recording. Only training demonstrations are used.

    Parameters
    ----------
    recordings : mapping label -> sequence of (t (T,), z (T, d))
    models : sequence of PrimitiveModel
        The models fitted on all recordings (their kinds and ``K`` are kept).
    sigma_o : float
    prior : array_like, shape (M,), or None (uniform)
    rng : numpy.random.Generator

    options : mapping, optional
        ``register``, ``per_phase``, ``fade`` of :func:`fit_component_model` for the refits
        (as the models were fitted).
    schedule : bool
        Also choose an early temperature (up to 10 frames, moving to the late one at 100:
        :func:`mirrorsim.understand.calibration.fit_temperature_schedule`).

    Returns
    -------
    temperature : float
        1.0 when a label has fewer than ``n_folds`` recordings (nothing to hold out).
    early : float
        Only with ``schedule``: the early temperature (the late one when not fitted).
    scores : dict
        ``tau -> mean Brier score of the tempered posterior`` (with ``schedule``:
        ``(late, early) -> score``; empty when not fitted).
    """
    models = list(models)
    labels = [m.label for m in models]
    recs = {lab: list(recordings[lab]) for lab in labels}
    if n_folds < 2 or any(len(r) < n_folds for r in recs.values()):
        return (1.0, 1.0, {}) if schedule else (1.0, {})
    fold_of = {lab: rng.permutation(len(r)) % n_folds for lab, r in recs.items()}
    cfg = PrimitiveConfig(n_particles=max(int(n_particles), len(models)))
    evs, truth = [], []
    for j in range(n_folds):
        fold_models = [
            fit_component_model(
                m.label,
                [r for r, f in zip(recs[m.label], fold_of[m.label], strict=True) if f != j],
                m.kind,
                len(m.weights),
                rng,
                **dict(options or {}),
            )
            for m in models
        ]
        rep = primitive_repertoire(fold_models, prior, sigma_o=sigma_o)
        for i, lab in enumerate(labels):
            held = [r for r, f in zip(recs[lab], fold_of[lab], strict=True) if f == j]
            for t, z in held[:max_scored]:
                evs.append(label_log_evidence(rep, z, t, cfg, rng=rng))
                truth.append(i)
    with np.errstate(divide="ignore"):
        log_prior = np.log(primitive_repertoire(models, prior, sigma_o=sigma_o).prior)
    if schedule:
        return fit_temperature_schedule(evs, np.asarray(truth), log_prior)
    return fit_temperature(evs, np.asarray(truth), log_prior)


def _resample_path(t: Array, z: Array, P: int) -> Array:
    """A recording on ``P`` phase points of its normalised time (NaN frames skipped)."""
    ok = np.all(np.isfinite(z), axis=1)
    tt, zz = t[ok], z[ok]
    s = (tt - t[0]) / max(t[-1] - t[0], 1e-9)
    grid = np.linspace(0.0, 1.0, P)
    return np.stack([np.interp(grid, s, zz[:, j]) for j in range(z.shape[1])], axis=1)


@njit(cache=True)
def _dtw_match(x, m, band):  # pragma: no cover - compiled
    """DTW of ``x`` (n, d) against ``m`` (P, d), squared Euclidean cost, steps (1,0), (0,1),
    (1,1), within a band ``|i/(n-1) - k/(P-1)| <= band``: the matched template index of every
    row of ``x`` (the mean over the path's cells), shape (n,)."""
    n, P = x.shape[0], m.shape[0]
    D = np.full((n, P), np.inf)
    for i in range(n):
        for k in range(P):
            if abs(i / (n - 1) - k / (P - 1)) > band:
                continue
            c = 0.0
            for j in range(x.shape[1]):
                dd = x[i, j] - m[k, j]
                c += dd * dd
            if i == 0 and k == 0:
                D[i, k] = c
                continue
            best = np.inf
            if i > 0:
                best = min(best, D[i - 1, k])
            if k > 0:
                best = min(best, D[i, k - 1])
            if i > 0 and k > 0:
                best = min(best, D[i - 1, k - 1])
            D[i, k] = c + best
    tot = np.zeros(n)
    cnt = np.zeros(n)
    i, k = n - 1, P - 1
    while True:
        tot[i] += k
        cnt[i] += 1.0
        if i == 0 and k == 0:
            break
        if i == 0:
            k -= 1
        elif k == 0:
            i -= 1
        else:
            a, b, c = D[i - 1, k - 1], D[i - 1, k], D[i, k - 1]
            if a <= b and a <= c:
                i, k = i - 1, k - 1
            elif b <= c:
                i -= 1
            else:
                k -= 1
    return tot / cnt


def register_paths(
    paths: Array, template: Array, *, iters: int = 2, band: float = 0.25
) -> tuple[Array, Array]:
    """Align recordings in time to their mean path (dynamic time warping, thesis 3.3.2).

    People do the parts of one action at different relative times (a pick-and-place's reach
    ends at 35-60 % of the recording); averaged in normalised time the mean path smears each
    part over the others, and the deviation process has to explain the smear. Each
    recording is matched to the template by DTW (within a band), the template replaced by
    the mean of the matched points, ``iters`` times: the mean path of the registered
    recordings, and each recording's phase at each of its phase points.

    Parameters
    ----------
    paths : ndarray, shape (n, P, d)
        The recordings on ``P`` points of their normalised time.
    template : ndarray, shape (P, d)
        Starting template (e.g. the mean of ``paths``).
    iters : int
    band : float
        Largest ``|normalised time - phase|`` of a match.

    Returns
    -------
    mean : ndarray, shape (P, d)
        The registered mean path.
    phase : ndarray, shape (n, P)
        Phase in [0, 1] of each recording's points (non-decreasing, 0 first, 1 last).
    """
    n, P, _ = paths.shape
    mean = np.asarray(template, dtype=float).copy()
    phase = np.broadcast_to(np.linspace(0.0, 1.0, P), (n, P)).copy()
    for _ in range(max(int(iters), 0)):
        for j in range(n):
            phase[j] = _dtw_match(paths[j], mean, band) / (P - 1)
        phase[:, 0], phase[:, -1] = 0.0, 1.0
        mean = _warped(paths, phase).mean(axis=0)
    return mean, phase


def _warped(paths: Array, phase: Array) -> Array:
    """Each path (``P`` points of normalised time) read at the phase grid: (n, P, d)."""
    grid = np.linspace(0.0, 1.0, paths.shape[1])
    return np.stack(
        [
            np.stack([np.interp(grid, ph, x[:, k]) for k in range(x.shape[1])], axis=1)
            for ph, x in zip(_strict(phase), paths, strict=True)
        ]
    )


def _strict(phase: Array) -> Array:
    """Phases made strictly increasing (for interpolation), endpoints 0 and 1."""
    P = phase.shape[1]
    eps = 1e-6 * np.arange(P)
    out = np.maximum.accumulate(phase, axis=1) + eps
    out = (out - out[:, :1]) / (out[:, -1:] - out[:, :1])
    return out


def fade_profile(offsets: Array, fallback: Array) -> Array:
    """``b(s)``: how far each phase point has moved from the start offset to the goal offset.

    A person who starts 10 cm to the left of the typical start and ends 1 cm to the right
    of the typical end is, part way, somewhere between: ``e(s) = (1 - b(s)) d + b(s) f``
    with ``d = e(0)``, ``f = e(1)``. ``b`` is fitted by least squares at every phase point
    over the recordings (a pick-and-place whose grasp is at the item forgets its start
    there, long before it has covered half of its path's length), clipped to [0, 1] and
    made non-decreasing, ``b(0) = 0`` and ``b(1) = 1``.

    Parameters
    ----------
    offsets : ndarray, shape (n, P, d)
        The recordings about their mean path, on the phase grid.
    fallback : ndarray, shape (P,)
        Returned when the recordings' start and goal offsets hardly differ (under 1 mm
        RMS) or there are fewer than 3 recordings.

    Returns
    -------
    ndarray, shape (P,)
    """
    n = offsets.shape[0]
    d0, f0 = offsets[:, :1, :], offsets[:, -1:, :]
    span = f0 - d0
    den = float(np.sum(span * span))
    if n < 3 or den < n * 1e-6:
        return np.asarray(fallback, dtype=float)
    b = np.sum((offsets - d0) * span, axis=(0, 2)) / den
    b = np.maximum.accumulate(np.clip(b, 0.0, 1.0))
    b[0], b[-1] = 0.0, 1.0
    out: Array = b
    return out


def phase_profile(
    phase: Array, sq: Array, pooled: float, n_phase: int, *, n_bins: int = 10, prior: int = 20
) -> Array:
    """The deviation's innovation variance along the phase, as a factor of its pooled value.

    Parameters
    ----------
    phase : ndarray, shape (n,)
        Phase of each innovation (the frame it leads to).
    sq : ndarray, shape (n,)
        Its square (mean over the coordinates).
    pooled : float
        The pooled mean square (> 0).
    n_phase : int
        Points of the returned profile.
    n_bins : int
        Equal phase bins.
    prior : int
        Innovations' worth of the pooled value added to every bin (shrinkage: a bin with
        few frames keeps about the pooled value).

    Returns
    -------
    ndarray, shape (n_phase,)
        ``sqrt(bin variance / pooled)``, linear between the bins' centres.
    """
    b = np.minimum((np.clip(phase, 0.0, 1.0) * n_bins).astype(np.int64), n_bins - 1)
    cnt = np.bincount(b, minlength=n_bins)
    tot = np.bincount(b, weights=sq, minlength=n_bins)
    v = (tot + prior * pooled) / (cnt + prior)
    centres = (np.arange(n_bins) + 0.5) / n_bins
    out: Array = np.interp(np.linspace(0.0, 1.0, n_phase), centres, np.sqrt(v / pooled))
    return out


def _kmeans(X: Array, K: int, rng: np.random.Generator, iters: int = 30) -> IntArray:
    """k-means (k-means++ start) on the rows of X; returns the assignment."""
    n = X.shape[0]
    centres = [X[rng.integers(n)]]
    for _ in range(1, K):
        d2 = np.min([np.sum((X - c) ** 2, axis=1) for c in centres], axis=0)
        centres.append(X[rng.choice(n, p=d2 / d2.sum())] if d2.sum() > 0 else X[rng.integers(n)])
    C = np.stack(centres)
    assign = np.zeros(n, dtype=np.int64)
    for _ in range(iters):
        new = np.argmin(((X[:, None, :] - C[None]) ** 2).sum(axis=2), axis=1)
        if _ > 0 and np.array_equal(new, assign):
            break
        assign = new
        for k in range(K):
            if np.any(assign == k):
                C[k] = X[assign == k].mean(axis=0)
    return assign


def fit_component_model(
    label: str,
    recordings: Sequence[tuple[Array, Array]],
    kind: str,
    n_components: int,
    rng: np.random.Generator,
    *,
    n_phase: int = N_PHASE,
    target: str | None = None,
    action: str | None = None,
    register: bool = False,
    per_phase: bool = False,
    fade: bool = False,
) -> PrimitiveModel:
    """Fit one label's model of the given kind and number of components.

    Parameters
    ----------
    label : str
    recordings : sequence of (t (T,), z (T, d))
        The label's demonstrations (NaN rows: not seen).
    kind : {"primitive", "in-place"}
    n_components : int
        ``K`` (capped by the number of recordings); 1 for "in-place".
    rng : numpy.random.Generator
        For the k-means start.
    register : bool
        Align the recordings in time to their mean before clustering and averaging
        (:func:`register_paths`; a "primitive" only), and take each frame's residual at
        its registered phase; off (the default): normalised time.
    per_phase : bool
        Learn the deviation's diffusion along the phase (``q_scale``, :func:`phase_profile`;
        a "primitive" only): where the recordings of a label agree (the reach of a
        pick-and-place) its model is as sharp as that of a label that is only that part.
        Off by default (see :class:`~mirrorsim.understand.learned.LearnConfig`).
    fade : bool
        Learn ``b_c(s)``, how the start offset gives way to the goal offset along the
        phase (:func:`fade_profile`; a "primitive" only); off (the default): the fraction
        of the mean path's length covered. Session 6 on tremor_3d: it halved the
        pick-and-places' early deficit but made complete reaches look like the start of a
        pick-and-place (accuracy at 75-100 % 0.97 to 0.91-0.93), so it is not the default.

    Returns
    -------
    PrimitiveModel
        Deviation noise from the residuals of the recordings about their component's path
        (an AR(1) fit, ``e_{k+1} = a e_k + w`` with ``a = exp(-g dt)``).
    """
    if kind not in KINDS:
        raise ValueError(f"kind must be one of {KINDS}, found {kind!r}")
    recs = [(np.asarray(t, float), np.asarray(z, float)) for t, z in recordings]
    recs = [r for r in recs if len(r[0]) >= 2 and np.sum(np.all(np.isfinite(r[1]), axis=1)) >= 2]
    if not recs:
        raise ValueError(f"label {label!r}: no recording with two or more seen frames")
    d = recs[0][1].shape[1]
    paths = np.stack([_resample_path(t, z, n_phase) for t, z in recs])  # (n, P, d)
    n = len(recs)
    rphase: Array | None = None
    if kind == "in-place":
        K = 1
        allpos = np.concatenate([z[np.all(np.isfinite(z), axis=1)] for _, z in recs])
        means = np.broadcast_to(allpos.mean(axis=0), (1, n_phase, d)).copy()
        assign = np.zeros(n, dtype=np.int64)
    else:
        # start offsets removed (faded along the mean path) before clustering and averaging
        mean0 = paths.mean(axis=0)
        fade0 = 1.0 - progress_of(mean0)
        aligned = paths - fade0[None, :, None] * (paths[:, :1, :] - mean0[0])
        K = max(1, min(int(n_components), n))
        if register:  # registered to the label's mean first, so k-means sees shapes
            _, rphase = register_paths(aligned, aligned.mean(axis=0))
            feats = _warped(aligned, rphase)
        else:
            feats = aligned
        assign = _kmeans(feats.reshape(n, -1), K, rng) if K > 1 else np.zeros(n, np.int64)
        used = np.unique(assign)
        assign = np.searchsorted(used, assign)
        K = len(used)
        means = np.stack([feats[assign == k].mean(axis=0) for k in range(K)])
        if register:  # and each component to its own mean
            for k in range(K):
                sel = assign == k
                means[k], rphase[sel] = register_paths(aligned[sel], means[k], iters=1)
    weights = np.bincount(assign, minlength=K) / n
    lrate = np.array([-math.log(max(t[-1] - t[0], 1e-3)) for t, _ in recs])
    pooled_std = float(np.std(lrate)) if n > 1 else 0.3
    lm, ls = np.empty(K), np.empty(K)
    for k in range(K):
        r = lrate[assign == k]
        lm[k] = r.mean()
        ls[k] = max(float(np.std(r)) if len(r) > 2 else pooled_std, 0.1)
    # residuals about the component's path: the start offset d (the first seen frame's;
    # for a motion in place the recording's mean offset), the goal offset f (the last seen
    # frame's, faded in along the path) and the deviation r_t, AR(1)
    learned_prog = None
    if kind == "in-place":
        prog = np.zeros((K, n_phase))
    else:
        prog = np.stack([progress_of(mu) for mu in means])
        if fade:
            seen = _warped(paths, rphase) if rphase is not None else paths
            learned_prog = prog = np.stack(
                [fade_profile(seen[assign == k] - means[k], prog[k]) for k in range(K)]
            )
    e_prev, e_next, s_next, dts, firsts, lasts = [], [], [], [], [], []
    grid = np.linspace(0.0, 1.0, n_phase)
    for j, ((t, z), c) in enumerate(zip(recs, assign, strict=True)):
        s = (t - t[0]) / max(t[-1] - t[0], 1e-9)
        if rphase is not None:  # each frame at its registered phase
            s = np.interp(s, grid, _strict(rphase[j : j + 1])[0])
        cc = np.full(len(t), c)
        e = z - path_at(means, cc, s)
        ok = np.all(np.isfinite(e), axis=1)
        d0 = e[ok].mean(axis=0) if kind == "in-place" else e[ok][0]
        f0 = np.zeros(d) if kind == "in-place" else e[ok][-1]
        firsts.append(d0)
        lasts.append(f0)
        b = progress_at(prog, cc, s)[:, None]
        e = e - (1.0 - b) * d0 - b * f0
        both = ok[1:] & ok[:-1]
        e_prev.append(e[:-1][both])
        e_next.append(e[1:][both])
        s_next.append(s[1:][both])
        dts.append(np.diff(t)[both])
    ep, en = np.concatenate(e_prev), np.concatenate(e_next)
    dt = float(np.median(np.concatenate(dts))) if len(ep) else 0.05
    if len(ep) >= 3:
        a = float(np.sum(ep * en) / max(np.sum(ep * ep), 1e-18))
        a = float(np.clip(a, 0.05, math.exp(-0.05 * dt)))
        innov = float(np.mean((en - a * ep) ** 2))
    else:
        a, innov = math.exp(-1.0 * dt), float(np.mean(np.concatenate([f for f in firsts])) ** 2)
    g = -math.log(a) / dt
    q = math.sqrt(max(innov, 1e-10) * 2.0 * g / (1.0 - a * a))
    q_scale = None
    if per_phase and kind != "in-place" and len(ep) >= 3:
        w2 = np.mean((en - a * ep) ** 2, axis=1)
        q_scale = phase_profile(np.concatenate(s_next), w2, max(innov, 1e-10), n_phase)
    e0 = float(np.sqrt(np.mean(np.square(firsts)))) if firsts else q / math.sqrt(2 * g)
    gstd = 0.0 if kind == "in-place" else float(np.sqrt(np.mean(np.square(lasts))))
    tgt, act = (label.partition("/")[0], label.partition("/")[2]) if "/" in label else (None, label)
    return PrimitiveModel(
        label,
        target if target is not None else tgt,
        action if action is not None else act,
        kind,
        means,
        weights,
        lm,
        ls,
        g,
        q,
        max(e0, 1e-3),
        gstd,
        n_trials=n,
        n_frames=int(sum(len(t) for t, _ in recs)),
        q_scale=q_scale,
        progress=learned_prog,
    )


def fit_label(
    label: str,
    recordings: Sequence[tuple[Array, Array]],
    *,
    sigma_o: float,
    rng: np.random.Generator,
    kinds: Sequence[str] = KINDS,
    components: Sequence[int] = COMPONENTS,
    n_particles: int = 64,
    max_scored: int = 8,
    options: Mapping[str, bool] | None = None,
) -> PrimitiveModel:
    """The label's model, its kind and number of components chosen by held-out likelihood.

    Every candidate (``"primitive"`` with each ``K`` of ``components`` that leaves at least
    two recordings per component, and ``"in-place"``) is fitted on half of the label's
    recordings and scored by the filter's log evidence of the other half (and the other way
    round; at most ``max_scored`` recordings of each half are scored, with ``n_particles``);
    the best mean log-likelihood per frame wins and is refitted on all recordings.
    With fewer than 4 recordings the one-component primitive is taken unscored.
    ``options`` (``register``, ``per_phase``, ``fade``) go to :func:`fit_component_model`.
    """
    opts = dict(options or {})
    recs = list(recordings)
    n = len(recs)
    cands: list[tuple[str, int]] = []
    for kind in kinds:
        if kind == "in-place":
            cands.append(("in-place", 1))
        elif kind == "primitive":
            cands.extend(("primitive", K) for K in components if K == 1 or 2 * K <= n // 2)
        else:
            raise ValueError(f"kind must be one of {KINDS}, found {kind!r}")
    if n < 4 or len(cands) == 1:
        kind, K = cands[0] if cands else ("primitive", 1)
        return fit_component_model(label, recs, kind, K, rng, **opts)
    order = rng.permutation(n)
    halves = (order[::2], order[1::2])
    cfg = PrimitiveConfig(n_particles=n_particles)
    scores: dict[str, float] = {}
    for kind, K in cands:
        total, frames = 0.0, 0
        for a, b in (halves, halves[::-1]):
            model = fit_component_model(label, [recs[i] for i in a], kind, K, rng, **opts)
            rep = primitive_repertoire([model], sigma_o=sigma_o)
            for i in b[:max_scored]:
                t, z = recs[i]
                _, _, _, ll = run_primitive_filter(rep, z, t, cfg, rng=rng)
                total += float(ll.sum())
                frames += int(np.sum(np.all(np.isfinite(z), axis=1)))
        scores[f"{kind}/{K}"] = total / max(frames, 1)
    best = max(scores, key=scores.get)
    kind, _, k = best.partition("/")
    model = fit_component_model(label, recs, kind, int(k), rng, **opts)
    return model._replace(heldout_loglik=scores[best], candidates=scores)
