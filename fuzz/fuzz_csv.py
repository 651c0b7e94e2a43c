"""Coverage-guided fuzzing (atheris) of the CSV readers: OBS.csv, DEMOS.csv, TRIALS.csv.

Each input is written to a file and read by every CSV reader of the command line; a reader
may only raise :class:`mirrorsim.io.InputError` (which the CLI turns into exit code 2 with
the file, line and field). Any other exception is a finding: atheris prints its traceback
and saves the input. Run by ``fuzz/run.py`` (bounded time), or by hand::

    .venv/bin/python fuzz/fuzz_csv.py -max_total_time=60 fuzz/seeds/csv
"""

from __future__ import annotations

import os
import sys
import tempfile

import atheris

with atheris.instrument_imports(include=["mirrorsim"]):
    from mirrorsim.io import InputError, read_csv_table
    from mirrorsim.learn.cli import read_trials
    from mirrorsim.understand.io import read_observations
    from mirrorsim.understand.learned import read_demos

_FD, PATH = tempfile.mkstemp(prefix="mirrorsim-fuzz-", suffix=".csv")
os.close(_FD)


def test_one_input(data: bytes) -> None:
    with open(PATH, "wb") as fh:
        fh.write(data)
    for read in (
        read_observations,
        read_demos,
        lambda p: read_trials(p, 0.01),
        lambda p: read_csv_table(p, ["t"], optional=["x", "y"], text=["label"]),
    ):
        try:
            read(PATH)
        except InputError as exc:
            assert exc.path == PATH, f"the error names {exc.path!r}, not the file"


def main() -> None:
    atheris.Setup(sys.argv, test_one_input)
    try:
        atheris.Fuzz()
    finally:
        os.unlink(PATH)


if __name__ == "__main__":
    main()
