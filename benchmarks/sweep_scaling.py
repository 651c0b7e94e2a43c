"""A sweep of the recognition experiment on Dask distributed: scaling and per-task overhead.

    python benchmarks/sweep_scaling.py [--quick] [--seeds N] [--experiment recognition]

The same sweep (``--seeds`` seeds of the quick experiment, default 100; 6 with ``--quick``)
is run four ways, each into a fresh folder so that nothing is resumed:

* serial: in this process, one task after the other (the reference, no executor);
* ProcessPoolExecutor with 2 processes (the standard library's peer, as ``mirrorsim demo``);
* Dask LocalCluster with 1 worker and with 2 workers (``mirrorsim sweep``).

Printed: wall time, tasks per minute, the speed-up of 2 workers over 1 (goal: near-linear,
>= 1.8 on 2 free cores) and the executor's overhead per task,
``(wall x workers - sum of task times) / tasks`` as a fraction of the mean task time (goal
< 5 %; this counts the cluster's start, imports and the workers' idle tail, so it is an upper
bound). Results of every run are checked equal to the serial run's. On a machine whose cores
are busy with other work the speed-up cannot reach 2: the load is printed beside it.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from mirrorsim.studies.aggregate import figures_of
from mirrorsim.studies.executor import connect
from mirrorsim.studies.sweep import plan, run_task, sweep


def _pool(tasks, root: Path, workers: int):
    with ProcessPoolExecutor(max_workers=workers) as pool:
        return list(pool.map(run_task, tasks, [str(root)] * len(tasks)))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--seeds", type=int, default=None)
    ap.add_argument("--experiment", default="recognition")
    args = ap.parse_args()
    n = args.seeds or (6 if args.quick else 100)
    os.environ["MIRRORSIM_PROGRESS"] = "0"
    tasks = plan(args.experiment, range(n), {"quick": [True]})
    # compile the numba kernels once, so that no run pays the cold compile alone
    with tempfile.TemporaryDirectory() as warm:
        run_task(tasks[0], warm)
    rows, reference = [], None
    with tempfile.TemporaryDirectory() as tmp:
        runs = [("serial", None), ("ProcessPool x2", 2), ("Dask x1", 1), ("Dask x2", 2)]
        for name, workers in runs:
            root = Path(tmp) / name.replace(" ", "_")
            load = os.getloadavg()[0]
            start = time.perf_counter()
            if name == "serial":
                docs = list(sweep(tasks, root).results)
            elif name.startswith("ProcessPool"):
                docs = _pool(tasks, root, workers)
            else:
                with connect(workers=workers) as client:
                    docs = list(sweep(tasks, root, client).results)
            wall = time.perf_counter() - start
            figs = [figures_of(d["result"]) for d in docs]
            if reference is None:
                reference = figs
            same = figs == reference
            task_s = sum(d["seconds"] for d in docs)
            w = workers or 1
            overhead = (wall * w - task_s) / len(docs) / (task_s / len(docs))
            rows.append((name, w, wall, task_s, overhead, same, load))
            print(
                f"{name:15s} {wall:8.1f} s wall  {60 * len(docs) / wall:6.1f} tasks/min  "
                f"task time {task_s:7.1f} s  overhead {100 * overhead:5.1f} % of a task  "
                f"equal to serial: {same}  (load before {load:.1f})",
                flush=True,
            )
    by = {r[0]: r for r in rows}
    speedup = by["Dask x1"][2] / by["Dask x2"][2]
    pool_ratio = by["ProcessPool x2"][2] / by["Dask x2"][2]
    ov = by["Dask x2"][4]
    print(f"\n{n} seeds of {args.experiment} (quick), {os.cpu_count()} cores")
    print(
        f"speed-up Dask 2 workers / 1 worker: {speedup:.2f}x (goal >= 1.8: "
        f"{'met' if speedup >= 1.8 else 'NOT met'})"
    )
    print(f"ProcessPool x2 wall / Dask x2 wall: {pool_ratio:.2f}")
    print(
        f"executor overhead per task (Dask x2): {100 * ov:.1f} % (goal < 5 %: "
        f"{'met' if ov < 0.05 else 'NOT met'})"
    )
    print(f"results equal to the serial run: {all(r[5] for r in rows)}")
    return 0 if all(r[5] for r in rows) else 1


if __name__ == "__main__":
    raise SystemExit(main())
