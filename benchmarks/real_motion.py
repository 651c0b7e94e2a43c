"""Recognising recorded people's motion (issue 9): mirrorsim against three baselines.

    python benchmarks/real_motion.py [--quick] [--out DIR] [--data ../shared/data]

Side by side in one run, on every test set:

* **kinect-card** (``../shared/data/kinect-card/actor_a.csv``: one person's right hand, 12
  actions, 604 recordings), cross-validated over splits: the source's own split (learn on
  trials 1-544, recognise 545-604) and 5 folds over recordings (seeded shuffle);
* **every simulated demonstrator style** of :mod:`mirrorsim.sim.demonstrators` (learn on
  seed 0's recordings, recognise seed 1's): test sets only, nothing here is tuned to them.
* **the held-out style** (``--sets heldout``, not run by default):
  ``demonstrators.HELD_OUT`` (``kitchen_counter``), the same pipeline as the styles above;
* **scene-built** (``--sets scene``): on every style that writes a scene of its world
  (``pedestrians``), the repertoire built from SCENE.json alone against the heading
  baseline (the goal best aligned with the last 2 s of motion), on seed 2's recordings.

Methods (each gives a distribution over the labels at every frame of a held-out recording,
from the frames seen so far):

* ``mirrorsim`` : ``learn_repertoire`` then the particle filter (``recognize``, 500
  particles), what ``mirrorsim repertoire learn`` + ``mirrorsim recognize --repertoire`` do
  (the label posterior's temperature chosen by cross-validation on the training recordings
  only; printed as ``tau``);
* ``mirrorsim-anywhere`` : the same repertoire with ``FilterConfig(start="anywhere")``
  (initial phase uniform: the option for recordings that start mid-action);
* ``mirrorsim-v1`` : the same with the version-1 learner (one linear attractor or
  potential field per label), the figures of the issue;
* ``dtw-1nn`` : 1-nearest-neighbour dynamic time warping over the training recordings,
  Euclidean frame cost, open end (the prefix seen so far against the best-matching
  prefix of each demonstration; at 100 % the template's end is free too, as in any
  online use), written plainly with numba (``dtaidistance`` 2.5.1 installs, but the
  per-prefix open-end costs of every frame are one pass of this recursion); one-hot;
* ``end-point`` : the label whose demonstrations' mean end point is nearest the current
  hand position; one-hot;
* ``promp-phase`` : a movement-primitive phase-estimation baseline in the spirit of ProMPs
  (Paraschos et al. 2013), written plainly: per label the mean and per-phase variance of the
  demonstrations resampled to 50 phase points; a prefix is scored under every label and
  every phase reached (uniform speed from phase 0), the best phase kept, and the labels'
  scores normalised (softmax of the log-likelihood); written plainly because no ProMP
  package installs here (``pip download promp``: no matching distribution).

Measures: accuracy of the argmax at 25/50/75/100 % of each held-out recording (the frame
``ceil(f T) - 1``); decision time (``decide``: 0.7 held 5 frames) as the fraction of the
recording, with the fraction decided and decided right; expected calibration error of the
distribution at those fractions (``mirrorsim.understand.calibration``, 10 bins) and a
reliability-diagram PNG; frames per second of each method on one core (numba threads 1).

Goals (issue 9): on recordings the repertoire was not fitted to, accuracy >= the best
baseline's at every fraction and >= 0.95 at 100 %; ECE <= 0.05; >= 25 frames per second
with 12 or more labels. Each is printed as met or not met with the number measured.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, NamedTuple

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

import numpy as np  # noqa: E402
from numba import njit  # noqa: E402

from mirrorsim.io import atomic_write_json  # noqa: E402
from mirrorsim.understand.calibration import plot_reliability, reliability  # noqa: E402
from mirrorsim.understand.decision import decide  # noqa: E402
from mirrorsim.understand.learned import Demonstrations, read_demos  # noqa: E402

FRACTIONS = (0.25, 0.5, 0.75, 1.0)
N_PARTICLES = 500


class Recording(NamedTuple):
    trial: int
    label: str
    t: np.ndarray
    z: np.ndarray


def recordings_of(demos: Demonstrations) -> list[Recording]:
    """One Recording per trial (each trial of these data sets holds one action)."""
    out = []
    for label, trial, rows in demos.segments():
        out.append(Recording(trial, label, demos.t[rows], demos.z[rows]))
    return out


def demos_of(recs: list[Recording]) -> Demonstrations:
    n = [len(r.t) for r in recs]
    return Demonstrations(
        np.repeat([r.trial for r in recs], n).astype(np.int64),
        np.repeat([r.label for r in recs], n),
        np.concatenate([r.t for r in recs]),
        np.concatenate([r.z for r in recs]),
        np.zeros(sum(n), np.int64),
    )


def _fill(z: np.ndarray) -> np.ndarray:
    """Missing frames (NaN rows) held at the last seen position (for the baselines)."""
    z = z.copy()
    ok = np.all(np.isfinite(z), axis=1)
    if not ok.any():
        return np.zeros_like(z)
    first = int(np.argmax(ok))
    z[:first] = z[first]
    for k in range(first + 1, len(z)):
        if not ok[k]:
            z[k] = z[k - 1]
    return z


# ------------------------------------------------------------------------ baselines


@njit(cache=True)
def _open_end_dtw(q, r):  # pragma: no cover - compiled
    """DTW cost of every prefix of q against its best-matching prefix of r: (len(q),)."""
    n, m = q.shape[0], r.shape[0]
    prev = np.full(m, np.inf)
    cur = np.empty(m)
    out = np.empty(n)
    for i in range(n):
        for j in range(m):
            c = 0.0
            for k in range(q.shape[1]):
                dd = q[i, k] - r[j, k]
                c += dd * dd
            c = math.sqrt(c)
            if i == 0 and j == 0:
                best = 0.0
            elif i == 0:
                best = cur[j - 1]
            elif j == 0:
                best = prev[j]
            else:
                best = min(prev[j], prev[j - 1], cur[j - 1])
            cur[j] = c + best
        out[i] = cur.min()
        prev, cur = cur, prev
    return out


class DTW:
    name = "dtw-1nn"

    def __init__(self, train: list[Recording], labels: list[str]) -> None:
        self.templates = [(labels.index(r.label), _fill(r.z)) for r in train]
        self.L = len(labels)

    def run(self, rec: Recording) -> np.ndarray:
        q = _fill(rec.z)
        best = np.full((len(q), self.L), np.inf)
        for lab, tpl in self.templates:
            best[:, lab] = np.minimum(best[:, lab], _open_end_dtw(q, tpl))
        return _one_hot(best.argmin(axis=1), self.L)


class EndPoint:
    name = "end-point"

    def __init__(self, train: list[Recording], labels: list[str]) -> None:
        ends = {lab: [] for lab in labels}
        for r in train:
            ends[r.label].append(_fill(r.z)[-1])
        self.means = np.stack([np.mean(ends[lab], axis=0) for lab in labels])
        self.L = len(labels)

    def run(self, rec: Recording) -> np.ndarray:
        z = _fill(rec.z)
        d = np.linalg.norm(z[:, None, :] - self.means[None], axis=2)
        return _one_hot(d.argmin(axis=1), self.L)


class ProMPPhase:
    """Per-label mean and variance over 50 phase points; best phase per prefix."""

    name = "promp-phase"
    P = 50

    def __init__(self, train: list[Recording], labels: list[str]) -> None:
        grid = np.linspace(0.0, 1.0, self.P)
        mu, var = [], []
        for lab in labels:
            rs = []
            for r in train:
                if r.label != lab or len(r.t) < 2:
                    continue
                z = _fill(r.z)
                s = (r.t - r.t[0]) / (r.t[-1] - r.t[0])
                rs.append(np.stack([np.interp(grid, s, z[:, k]) for k in range(z.shape[1])], 1))
            a = np.stack(rs)
            mu.append(a.mean(axis=0))
            var.append(a.var(axis=0) + 1e-4)  # 1 cm floor
        self.mu, self.var = np.stack(mu), np.stack(var)  # (L, P, d)
        self.ends = np.linspace(0.05, 1.0, 20)

    def run(self, rec: Recording) -> np.ndarray:
        z = _fill(rec.z)
        T = len(z)
        L, P, d = self.mu.shape
        out = np.empty((T, L))
        for n in range(1, T + 1):
            # every candidate end phase at once: phases (E, n), uniform speed from 0
            ph = self.ends[:, None] * np.linspace(0.0, 1.0, n)[None, :] * (P - 1)
            i = np.clip(np.round(ph).astype(int), 0, P - 1)
            r = z[:n][None, None] - self.mu[:, i]  # (L, E, n, d)
            v = self.var[:, i]
            ll = -0.5 * np.sum(r * r / v + np.log(2 * np.pi * v), axis=(2, 3))  # (L, E)
            best = ll.max(axis=1)
            p = np.exp(best - best.max())
            out[n - 1] = p / p.sum()
        return out


def _one_hot(idx: np.ndarray, L: int) -> np.ndarray:
    out = np.zeros((len(idx), L))
    out[np.arange(len(idx)), idx] = 1.0
    return out


_FITTED: dict[tuple[int, int], tuple[Any, float]] = {}


class Mirrorsim:
    """learn_repertoire + recognize (the CLI's path), with the chosen learner.

    ``start="anywhere"`` is the same fitted repertoire run with the initial phase uniform
    (the option for recordings that start mid-action; not the default).
    """

    def __init__(
        self, train: list[Recording], labels: list[str], *, version: int, start: str = "beginning"
    ) -> None:
        from mirrorsim.understand import learned

        self.start = start
        key = (id(train), version)
        if key not in _FITTED:
            kinds = ("attractor",) if version == 1 else learned.PHASE_KINDS
            lr = learned.learn_repertoire(demos_of(train), learned.LearnConfig(kinds=kinds))
            _FITTED.clear()
            _FITTED[key] = (learned.to_repertoire(lr), lr.temperature)
        self.rep, self.temperature = _FITTED[key]
        self.cols = [list(self.rep.labels).index(lab) for lab in labels]

    def run(self, rec: Recording) -> np.ndarray:
        from mirrorsim.understand.filter import FilterConfig, recognize

        res = recognize(
            self.rep,
            rec.z,
            rec.t,
            FilterConfig(n_particles=N_PARTICLES, start=self.start),
            rng=np.random.default_rng(rec.trial),
        )
        p = res.posterior[:, self.cols]
        return p / p.sum(axis=1, keepdims=True)


class SceneBuilt:
    """A repertoire built from the scene alone (no demonstrations): ``build_repertoire``
    on the style's SCENE.json, what ``mirrorsim recognize --scene`` does; the goal
    posterior (``target_marginal``) is the distribution over the labels (the exits)."""

    def __init__(self, scene: dict[str, Any], labels: list[str]) -> None:
        from mirrorsim.understand.io import scene_from_dict

        self.scene = scene_from_dict(scene)
        self.labels = labels

    def run(self, rec: Recording) -> np.ndarray:
        from mirrorsim.understand.filter import FilterConfig, recognize
        from mirrorsim.understand.io import with_seen_start
        from mirrorsim.understand.repertoire import build_repertoire, target_marginal

        rep = build_repertoire(with_seen_start(self.scene, rec.z))
        res = recognize(
            rep,
            rec.z,
            rec.t,
            FilterConfig(n_particles=N_PARTICLES),
            rng=np.random.default_rng(rec.trial),
        )
        ids, goal = target_marginal(res.posterior, rep)
        p = goal[:, [ids.index(lab) for lab in self.labels]]
        return p / p.sum(axis=1, keepdims=True)


class Heading:
    """The goal best aligned with the current heading (the issue's baseline for walking):
    the displacement over the last ``span`` seconds against the direction to each goal;
    one-hot (the first frame, with no heading yet, says the first goal)."""

    def __init__(self, goals: dict[str, np.ndarray], labels: list[str], span: float = 2.0) -> None:
        self.goals = np.stack([goals[lab] for lab in labels])
        self.span = span

    def run(self, rec: Recording) -> np.ndarray:
        z = _fill(rec.z)
        idx = np.zeros(len(z), np.int64)
        for k in range(1, len(z)):
            j = min(int(np.searchsorted(rec.t, rec.t[k] - self.span)), k - 1)
            v = z[k] - z[j]
            to = self.goals - z[k]
            cos = to @ v / (np.linalg.norm(to, axis=1) * np.linalg.norm(v) + 1e-12)
            idx[k] = int(np.argmax(cos))
        return _one_hot(idx, len(self.goals))


# ------------------------------------------------------------------------ measuring


def evaluate(method, test: list[Recording], labels: list[str]) -> dict[str, Any]:
    """Per-fraction accuracy, decision time, reliability; time per frame."""
    at = {f: [] for f in FRACTIONS}
    truth = []
    dec_frac, dec_right = [], []
    frames, seconds = 0, 0.0
    for rec in test:
        t0 = time.process_time()
        p = method.run(rec)
        seconds += time.process_time() - t0
        frames += len(rec.t)
        y = labels.index(rec.label)
        truth.append(y)
        T = len(rec.t)
        for f in FRACTIONS:
            at[f].append(p[max(int(math.ceil(f * T)) - 1, 0)])
        d = decide(p, rec.t, labels)
        if d is None:
            dec_frac.append(math.nan)
            dec_right.append(False)
        else:
            dec_frac.append((d.frame + 1) / T)
            dec_right.append(d.index == y)
    truth_a = np.asarray(truth)
    out: dict[str, Any] = {"n": len(test), "fps": frames / max(seconds, 1e-9), "at": {}}
    for f in FRACTIONS:
        r = reliability(np.stack(at[f]), truth_a)
        out["at"][f] = r
    dfr = np.asarray(dec_frac)
    out["decided"] = float(np.mean(np.isfinite(dfr)))
    out["decided_right"] = float(np.mean(dec_right))
    out["decision_fraction"] = float(np.nanmedian(dfr)) if np.isfinite(dfr).any() else math.nan
    return out


def _pool(results: list[dict[str, Any]]) -> dict[str, Any]:
    """Several folds as one: predictions pooled (accuracy and ECE over all of them)."""
    n = sum(r["n"] for r in results)
    out: dict[str, Any] = {"n": n, "at": {}}
    for f in FRACTIONS:
        # pool the bins: counts add, means weight by count
        rs = [r["at"][f] for r in results]
        count = sum(r.count for r in rs)
        with np.errstate(invalid="ignore"):
            conf = sum(np.nan_to_num(r.confidence) * r.count for r in rs) / count
            acc = sum(np.nan_to_num(r.accuracy) * r.count for r in rs) / count
        ok = count > 0
        ece = float(np.sum(count[ok] / n * np.abs(acc[ok] - conf[ok])))
        tot = sum(r.accuracy_total * r.count.sum() for r in rs) / n
        out["at"][f] = type(rs[0])(rs[0].edges, conf, acc, count, ece, float(tot))
    for key in ("decided", "decided_right", "decision_fraction", "fps", "temperature"):
        vals = [r.get(key, math.nan) for r in results]
        out[key] = float(np.nanmean(vals)) if np.isfinite(vals).any() else math.nan
    return out


METHODS = ("mirrorsim", "mirrorsim-anywhere", "mirrorsim-v1", "dtw-1nn", "end-point", "promp-phase")


def make(name: str, train, labels):
    if name == "mirrorsim":
        return Mirrorsim(train, labels, version=2)
    if name == "mirrorsim-anywhere":
        return Mirrorsim(train, labels, version=2, start="anywhere")
    if name == "mirrorsim-v1":
        return Mirrorsim(train, labels, version=1)
    return {"dtw-1nn": DTW, "end-point": EndPoint, "promp-phase": ProMPPhase}[name](train, labels)


def run_split(name: str, train, test, methods) -> dict[str, dict[str, Any]]:
    labels = sorted({r.label for r in train})
    test = [r for r in test if r.label in labels]
    out = {}
    for m in methods:
        t0 = time.perf_counter()
        method = make(m, train, labels)
        out[m] = evaluate(method, test, labels)
        out[m]["temperature"] = float(getattr(method, "temperature", math.nan))
        print(
            f"  {name:<14} {m:<13} "
            + " ".join(f"{out[m]['at'][f].accuracy_total:5.2f}" for f in FRACTIONS)
            + f"  ({time.perf_counter() - t0:.1f} s)"
            + (f"  tau {out[m]['temperature']:.2f}" if m.startswith("mirrorsim") else "")
            + (f" (early {method.rep.temperature_early:.2f})" if _early(method) else ""),
            flush=True,
        )
    return out


def _early(method) -> bool:
    """Whether ``method`` is mirrorsim with a temperature schedule (an early value)."""
    return getattr(getattr(method, "rep", None), "temperature_early", None) is not None


def kinect_splits(
    recs: list[Recording], k: int, seed: int, quick: bool, only: set[str] | None = None
):
    """The source split and ``k`` folds (``quick``: the first fold); ``only``: just these
    (``source``, ``1`` .. ``k``)."""
    if only is None or "source" in only:
        train = [r for r in recs if r.trial <= 544]
        test = [r for r in recs if r.trial > 544]
        yield "source", train, test
    order = np.random.default_rng(seed).permutation(len(recs))
    folds = np.array_split(order, k)
    for j, idx in enumerate(folds[: (1 if quick else k)]):
        if only is not None and str(j + 1) not in only:
            continue
        held = set(idx.tolist())
        yield (
            f"fold{j + 1}/{k}",
            [r for i, r in enumerate(recs) if i not in held],
            [recs[i] for i in idx],
        )


def style_sets(styles, n_per: int, methods) -> dict[str, dict[str, dict[str, Any]]]:
    """Every named demonstrator style: learn on seed 0's recordings, recognise seed 1's."""
    from mirrorsim.sim.demonstrators import load

    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        for style in styles:
            mod = load(style)
            a = mod.write_recordings(Path(tmp) / f"{style}-0.csv", n_per_label=n_per, seed=0)
            b = mod.write_recordings(Path(tmp) / f"{style}-1.csv", n_per_label=n_per, seed=1)
            train = recordings_of(read_demos(a))
            test = recordings_of(read_demos(b))
            print(f"{style}: {len(train)} training, {len(test)} test recordings")
            out[f"style {style}"] = run_split(style, train, test, methods)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="one fold, 4 recordings per style label")
    ap.add_argument("--out", type=Path, default=Path("benchmarks/out/real_motion"))
    ap.add_argument("--data", type=Path, default=Path("../shared/data"))
    ap.add_argument("--methods", default=",".join(METHODS))
    ap.add_argument("--folds", type=int, default=5)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument(
        "--sets",
        default="kinect-card,styles,scene",
        help="comma-separated: kinect-card, styles, heldout (demonstrators.HELD_OUT), scene",
    )
    ap.add_argument(
        "--splits",
        default=None,
        help="kinect-card splits to run, e.g. 'source,4,5' (default: all; folds by number)",
    )
    ap.add_argument(
        "--styles",
        default=None,
        help="with --sets styles: these styles only, e.g. 'tremor_3d' (default: STYLES)",
    )
    args = ap.parse_args(argv)
    import numba

    numba.set_num_threads(1)
    methods = args.methods.split(",")
    sets = args.sets.split(",")
    table: dict[str, dict[str, dict[str, Any]]] = {}
    kinect = args.data / "kinect-card" / "actor_a.csv"
    if "kinect-card" in sets:
        if kinect.exists():
            recs = recordings_of(read_demos(kinect))
            print(f"kinect-card: {len(recs)} recordings")
            folds = []
            only = None if args.splits is None else set(args.splits.split(","))
            for name, train, test in kinect_splits(recs, args.folds, args.seed, args.quick, only):
                res = run_split(name, train, test, methods)
                table[f"kinect-card {name}"] = res
                if name != "source":
                    folds.append(res)
            if folds:
                table["kinect-card folds pooled"] = {
                    m: _pool([f[m] for f in folds]) for m in methods
                }
        else:
            print(f"kinect-card: skipped ({kinect} not found)")
    from mirrorsim.sim.demonstrators import HELD_OUT, STYLES

    n_per = 4 if args.quick else 20
    if "styles" in sets:
        chosen = STYLES if args.styles is None else tuple(args.styles.split(","))
        if any(st not in STYLES for st in chosen):
            ap.error(f"--styles: choose from {', '.join(STYLES)}")
        table.update(style_sets(chosen, n_per, methods))
    if "heldout" in sets:
        table.update(style_sets((HELD_OUT,), n_per, methods))
    if "scene" in sets:
        table.update(scene_sets(args.quick))
    report(table, methods, args.out)
    return 0


#: The test seed of the scene-built sets (seeds 0 and 1 are the styles' training and test
#: recordings above; seed 1 was looked at while the walking preset was written).
SCENE_SEED = 2
SCENE_METHODS = ("mirrorsim-scene", "heading")


def scene_sets(quick: bool) -> dict[str, dict[str, dict[str, Any]]]:
    """Scene-built repertoires (no demonstrations) against the heading baseline, on every
    style that writes a scene of its world (``write_scene``): pedestrians crossing a square.

    The style's SCENE.json is read as written, with ``"start": "first-seen"`` (people enter
    anywhere) and the ``walking`` field preset (speeds and noise in metres of a person on
    foot) added: what a user of ``mirrorsim recognize --scene`` would write for such data.
    """
    import json

    from mirrorsim.sim.demonstrators import STYLES, load

    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        for style in STYLES:
            mod = load(style)
            if not hasattr(mod, "write_scene"):
                continue
            scene = json.loads(mod.write_scene(Path(tmp) / f"{style}-scene.json").read_text())
            scene.pop("mirrorsim_version", None)
            scene = {**scene, "start": "first-seen", "field": {"preset": "walking"}}
            n_per = 4 if quick else 20
            path = mod.write_recordings(Path(tmp) / f"{style}-scene.csv", n_per, SCENE_SEED)
            test = recordings_of(read_demos(path))
            labels = sorted(t["id"] for t in scene["targets"])
            goals = {t["id"]: np.asarray(t["position"], float) for t in scene["targets"]}
            print(f"{style} (scene-built): {len(test)} test recordings, seed {SCENE_SEED}")
            res = {}
            for m in SCENE_METHODS:
                method = (
                    SceneBuilt(scene, labels) if m == "mirrorsim-scene" else Heading(goals, labels)
                )
                res[m] = evaluate(method, test, labels)
                res[m]["temperature"] = math.nan
                print(
                    f"  {style:<14} {m:<15} "
                    + " ".join(f"{res[m]['at'][f].accuracy_total:5.2f}" for f in FRACTIONS),
                    flush=True,
                )
            out[f"scene {style}"] = res
    return out


def report(table, methods, out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    doc: dict[str, Any] = {"fractions": list(FRACTIONS), "sets": {}}
    lines = []
    head = "accuracy at " + "/".join(f"{int(f * 100)}" for f in FRACTIONS) + " %"
    for setname, res in table.items():
        lines.append(f"\n{setname}  ({next(iter(res.values()))['n']} recordings)")
        lines.append(
            f"  {'method':<13} {head:<27} {'ECE at 25/50/75/100 %':<27} "
            "decided (right)  decision at   frames/s   tau"
        )
        doc["sets"][setname] = {}
        for m in res:
            r = res[m]
            acc = " ".join(f"{r['at'][f].accuracy_total:5.2f}" for f in FRACTIONS)
            ece = " ".join(f"{r['at'][f].ece:5.3f}" for f in FRACTIONS)
            lines.append(
                f"  {m:<13} {acc:<27} {ece:<27} {r['decided']:5.2f} ({r['decided_right']:4.2f})"
                f"     {r['decision_fraction']:5.2f}      {r['fps']:9.0f}"
                + (f"   {r['temperature']:.2f}" if math.isfinite(r["temperature"]) else "")
            )
            doc["sets"][setname][m] = {
                "n": r["n"],
                "accuracy": {str(f): r["at"][f].accuracy_total for f in FRACTIONS},
                "ece": {str(f): r["at"][f].ece for f in FRACTIONS},
                "reliability": {str(f): r["at"][f].to_json() for f in FRACTIONS},
                "decided": r["decided"],
                "decided_right": r["decided_right"],
                "decision_fraction_median": r["decision_fraction"],
                "frames_per_second_one_core": r["fps"],
                "temperature": None if not math.isfinite(r["temperature"]) else r["temperature"],
            }
        if "mirrorsim" in res:
            plot_reliability(
                {f"{int(f * 100)} %": res["mirrorsim"]["at"][f] for f in FRACTIONS},
                out / f"reliability-{setname.replace(' ', '_').replace('/', '-')}.png",
                title=f"mirrorsim label posterior, {setname}",
            )
    lines.append("\nGoals (issue 9), on held-out recordings:")
    for setname, res in table.items():
        if "mirrorsim-scene" in res:
            ours, base = res["mirrorsim-scene"], res["heading"]
            worse = [
                f"{int(f * 100)} %: {ours['at'][f].accuracy_total:.3f} < "
                f"{base['at'][f].accuracy_total:.3f}"
                for f in FRACTIONS
                if ours["at"][f].accuracy_total < base["at"][f].accuracy_total
            ]
            lines.append(
                f"  {setname}: scene-built >= the heading baseline at every fraction: "
                f"{'met' if not worse else 'NOT met (' + '; '.join(worse) + ')'}"
            )
    if "mirrorsim" in methods:
        base = [m for m in methods if not m.startswith("mirrorsim")]
        for setname, res in table.items():
            if "mirrorsim" not in res:
                continue
            ours = res["mirrorsim"]
            worse = []
            for f in FRACTIONS:
                best = max((res[b]["at"][f].accuracy_total for b in base), default=0.0)
                if ours["at"][f].accuracy_total < best:
                    worse.append(
                        f"{int(f * 100)} %: {ours['at'][f].accuracy_total:.3f} < {best:.3f}"
                    )
            a100 = ours["at"][1.0].accuracy_total
            ece = max(ours["at"][f].ece for f in FRACTIONS)
            lines.append(
                f"  {setname}: >= best baseline at every fraction: "
                f"{'met' if not worse else 'NOT met (' + '; '.join(worse) + ')'}; "
                f">= 0.95 at 100 %: {'met' if a100 >= 0.95 else 'NOT met'} ({a100:.2f}); "
                f"ECE <= 0.05: {'met' if ece <= 0.05 else 'NOT met'} (worst {ece:.3f}); "
                f">= 25 frames/s: {'met' if ours['fps'] >= 25 else 'NOT met'} ({ours['fps']:.0f})"
            )
    text = "\n".join(lines)
    print(text)
    (out / "report.txt").write_text(text + "\n")
    atomic_write_json(out / "real_motion.json", doc)
    print(f"\nwrote {out / 'report.txt'}, {out / 'real_motion.json'}")


if __name__ == "__main__":
    sys.exit(main())
