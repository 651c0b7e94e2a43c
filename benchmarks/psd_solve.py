"""CPU time of :func:`mirrorsim.gaussian.psd_solve` by size (issue 11: BLAS threads).

    python benchmarks/psd_solve.py [--quick] [--against OLD_GAUSSIAN_PY]

``psd_solve(A, b)`` of a random SPD ``A`` (d x d) and ``b`` (d x 3) for d = 8 ... 512: the
median CPU time of a few batches of calls. With ``--against`` another version of
``gaussian.py`` (e.g. ``git show REV:src/mirrorsim/gaussian.py > old.py``) is timed on the
same matrices, the two interleaved, and their solutions are checked equal. CPU time, not wall
time, is what OpenBLAS's spinning threads waste on a machine whose cores are busy.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from _against import load_module

from mirrorsim import gaussian

SIZES = ((8, 2000), (64, 300), (128, 30), (256, 10), (512, 3))


def _load(path: str):
    return load_module(path, "gaussian_against")


def _cpu_ms(f, calls: int) -> float:
    t0 = time.process_time()
    for _ in range(calls):
        f()
    return 1e3 * (time.process_time() - t0) / calls


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--quick", action="store_true", help="one batch per size, d up to 256")
    p.add_argument("--reps", type=int, default=3, help="batches timed per size (default 3)")
    p.add_argument("--against", help="another gaussian.py to time on the same matrices")
    p.add_argument("--seed", type=int, default=0)
    a = p.parse_args(argv)
    reps = 1 if a.quick else a.reps
    sizes = SIZES[:-1] if a.quick else SIZES
    mods = {"this tree": gaussian}
    if a.against:
        mods = {"against": _load(a.against), **mods}
    rng = np.random.default_rng(a.seed)
    for d, calls in sizes:
        A = rng.normal(size=(d, d))
        A = A @ A.T + d * np.eye(d)
        b = rng.normal(size=(d, 3))
        sols = [m.psd_solve(A, b) for m in mods.values()]
        err = max(float(np.max(np.abs(s - sols[-1]))) for s in sols)
        times: dict[str, list[float]] = {k: [] for k in mods}
        for _ in range(reps):
            for name, mod in mods.items():
                times[name].append(_cpu_ms(lambda m=mod, A=A, b=b: m.psd_solve(A, b), calls))
        row = ", ".join(f"{k} {np.median(v):.3f} ms" for k, v in times.items())
        print(
            f"psd_solve d={d:4d} (median of {reps} x {calls} calls, CPU): {row}; |diff| {err:.1e}"
        )


if __name__ == "__main__":
    main()
