"""Run the coverage-guided fuzz targets of this folder for a bounded time (CI: ``.ci/run``).

    python fuzz/run.py [--seconds 24]

The time is shared evenly by the targets (``fuzz_csv.py``, ``fuzz_jsonl.py``); each starts
from the seed inputs of ``fuzz/seeds/<kind>`` and works in a temporary copy of them. Exit
code 0 when no target found a crash, 1 when one did (its input is kept under
``out/fuzz/`` and the target's traceback printed). Where atheris is not installed (it has
wheels for Linux x86_64 only) the run is skipped with that reason and exits 0.
"""

from __future__ import annotations

import argparse
import importlib.util
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
TARGETS = (("fuzz_csv.py", "csv"), ("fuzz_jsonl.py", "jsonl"))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=int, default=24, help="total fuzzing time")
    parser.add_argument("--out", type=Path, default=HERE.parent / "out" / "fuzz")
    args = parser.parse_args(argv)
    if importlib.util.find_spec("atheris") is None:
        print(
            "fuzz: skipped: atheris is not installed "
            "(pip install atheris: wheels for Linux x86_64, CPython 3.11-3.13)"
        )
        return 0
    per = max(1, args.seconds // len(TARGETS))
    failed = []
    for script, kind in TARGETS:
        artifacts = args.out / kind
        artifacts.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryDirectory(prefix=f"fuzz-{kind}-") as work:
            for seed in (HERE / "seeds" / kind).iterdir():
                shutil.copy(seed, work)
            cmd = [
                sys.executable,
                str(HERE / script),
                f"-max_total_time={per}",
                "-timeout=20",
                "-rss_limit_mb=3072",
                "-max_len=65536",
                f"-artifact_prefix={artifacts}/",
                work,
            ]
            proc = subprocess.run(cmd, capture_output=True, text=True, timeout=per + 120)
        done = re.findall(r"Done (\d+) runs in (\d+) second", proc.stderr)
        cov = re.findall(r"cov: (\d+)", proc.stderr)
        runs = f"{done[-1][0]} inputs in {done[-1][1]} s" if done else "no summary"
        print(
            f"fuzz {kind}: {runs}, coverage {cov[-1] if cov else '?'} edges, exit {proc.returncode}"
        )
        if proc.returncode != 0:
            failed.append(kind)
            print(proc.stderr[-6000:], file=sys.stderr)
            print(f"fuzz {kind}: FOUND A CRASH; the input is under {artifacts}", file=sys.stderr)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
