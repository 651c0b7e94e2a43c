"""CPU time of one batched state sweep of the trajectory learner (issue 11).

    python benchmarks/state_sweeps.py [--quick] [--reps N] [--against OLD_TRAJECTORY_PY]

:func:`mirrorsim.learn.trajectory.state_sweeps` on the object of Eq. 2.75 (M, B, K = 1, 2, 8
at 100 Hz): 5 trials of 500 steps, position and velocity observed with noise variance 0.1,
every seventh output of one trial missing. Prints the median CPU time of ``--reps`` calls.
With ``--against`` another version of ``learn/trajectory.py`` (e.g. ``git show
REV:src/mirrorsim/learn/trajectory.py > old.py``) is timed on the same data, the two
interleaved, and the largest difference of their beliefs and messages is printed.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from _against import load_module

from mirrorsim.gaussian import Moment
from mirrorsim.learn import trajectory
from mirrorsim.models.linear import mbk_to_params, msd_model

DT, T, K = 0.01, 500, 5


def _data(rng: np.random.Generator):
    model = msd_model(DT)
    w = mbk_to_params(1.0, 2.0, 8.0, DT)
    trials = []
    for k in range(K):
        u = rng.normal(size=(T, 1))
        x = np.zeros((T + 1, 2))
        for t in range(T):
            x[t + 1] = model.step(x[t], u[t], w)
        y = x + np.sqrt(0.1) * rng.normal(size=x.shape)
        if k == 1:
            y[::7] = np.nan
        trials.append(trajectory.make_trial(u, y, Moment(np.zeros(2), 1e-4 * np.eye(2))))
    noise = trajectory.Noise(1e-8 * np.eye(2), 0.1 * np.eye(2))
    lins = [trajectory.linearise(model, w, tr, noise) for tr in trials]
    return trials, noise, lins


def _load(path: str):
    return load_module(path, "trajectory_against")


def _cpu(mod, args) -> float:
    t0 = time.process_time()
    mod.state_sweeps(*args)
    return time.process_time() - t0


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--reps", type=int, default=None, help="calls timed (default 20, quick 5)")
    p.add_argument("--quick", action="store_true", help="5 calls")
    p.add_argument("--against", help="another learn/trajectory.py to time on the same data")
    p.add_argument("--seed", type=int, default=0)
    a = p.parse_args(argv)
    reps = a.reps or (5 if a.quick else 20)
    args = _data(np.random.default_rng(a.seed))
    mods = {"this tree": trajectory}
    if a.against:
        mods = {"against": _load(a.against), **mods}
        old, new = (m.state_sweeps(*args) for m in mods.values())
        err = max(
            float(np.max(np.abs(np.asarray(u) - np.asarray(v))))
            for (bo, mo), (bn, mn) in zip(old, new, strict=True)
            for u, v in zip((*bo, *mo), (*bn, *mn), strict=True)
        )
        print(f"largest |difference| of beliefs and messages: {err:.2e}")
    times: dict[str, list[float]] = {k: [] for k in mods}
    for _ in range(reps):
        for name, mod in mods.items():
            times[name].append(_cpu(mod, args))
    for name, ts in times.items():
        print(f"state_sweeps, {K} trials x {T} steps, {name}: {1e3 * np.median(ts):.1f} ms CPU")


if __name__ == "__main__":
    main()
