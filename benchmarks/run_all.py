"""Run every benchmark in this folder, one after another, and print their tables.

    python benchmarks/run_all.py [--quick]

Each benchmark is a script ``benchmarks/<name>.py`` that prints the peer and mirrorsim
side by side, as ratios, and the issue's goals as met or not met with the measured numbers.
"""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent


def main(argv: list[str]) -> int:
    scripts = sorted(
        p for p in HERE.glob("*.py") if p.name != Path(__file__).name and not p.name.startswith("_")
    )
    failed = []
    for script in scripts:
        print(f"\n=== {script.stem} " + "=" * max(0, 60 - len(script.stem)), flush=True)
        start = time.perf_counter()
        proc = subprocess.run([sys.executable, str(script), *argv], check=False)
        print(
            f"--- {script.stem}: exit {proc.returncode}, {time.perf_counter() - start:.1f} s",
            flush=True,
        )
        if proc.returncode != 0:
            failed.append(script.stem)
    if failed:
        print(f"\nfailed: {', '.join(failed)}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
