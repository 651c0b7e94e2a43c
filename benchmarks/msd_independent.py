"""`mirrorsim learn object` on recordings it did not write: an independent score (issue 10).

For each family and seed of a generator in ``benchmarks/generators`` (``CASES`` and
``make_case(family, seed)``), writes the case's TRIALS.csv, runs the installed command
``mirrorsim learn object --data F --dt DT --out P.json`` in a subprocess and scores the
answer against the generator's truth:

* exit 0: the relative error and the z-score ``(estimate - truth) / std`` of each of M, B, K
  (``M_std``, ``B_std``, ``K_std`` of PARAMS.json); **wrong** when any parameter is off by
  more than ``max(3 std, 20 %)``;
* exit 2 or 3: **refused right** where the case expects a refusal, **refused needlessly**
  where it expects an answer, refused where either is acceptable;
* any other exit code, or no end within ``--timeout``: a crash or a timeout.

Prints a table per family and a summary, and writes ``results.json`` to ``--out``::

    python benchmarks/msd_independent.py --generator msd_lab --seeds 3 --out DIR
"""

from __future__ import annotations

import argparse
import datetime
import importlib.util
import json
import math
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
GENERATORS = Path(__file__).resolve().parent / "generators"
PARAMS = ("M", "B", "K")
WRONG_REL = 0.20
"""An answer is wrong when off by more than this fraction of the truth..."""
WRONG_STD = 3.0
"""...and by more than this many reported standard deviations."""
COVER_STD = 2.0
"""Half-width, in reported std, of the interval whose coverage is reported."""
REFUSALS = (2, 3)


def load_generator(name: str):
    """The module ``benchmarks/generators/<name>.py``.

    Parameters
    ----------
    name : str
        Module name, for example ``"msd_lab"``.

    Returns
    -------
    module
        With ``CASES: tuple[str, ...]`` and ``make_case(family, seed) -> dict``.

    Raises
    ------
    SystemExit
        When no such module exists or it lacks ``CASES`` or ``make_case``.
    """
    known = sorted(p.stem for p in GENERATORS.glob("*.py") if p.stem != "__init__")
    path = GENERATORS / f"{name}.py"
    if not name.isidentifier() or not path.is_file():
        raise SystemExit(f"--generator {name!r}: no {path}; known: {', '.join(known)}")
    spec = importlib.util.spec_from_file_location(f"benchmarks.generators.{name}", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    for attr in ("CASES", "make_case"):
        if not hasattr(module, attr):
            raise SystemExit(f"{path}: the generator has no {attr}")
    return module


def mirrorsim_command() -> list[str]:
    """How to call the installed console script: ``python -m mirrorsim`` or the script."""
    if importlib.util.find_spec("mirrorsim.__main__") is not None:
        return [sys.executable, "-m", "mirrorsim"]
    script = Path(sys.executable).with_name("mirrorsim")
    if script.is_file():
        return [str(script)]
    found = shutil.which("mirrorsim")
    if found:
        return [found]
    raise SystemExit("no mirrorsim command: neither `python -m mirrorsim` nor a script found")


def _finite(x) -> float | None:
    return float(x) if isinstance(x, int | float) and math.isfinite(x) else None


def score(case: dict, exit_code: int | None, params: dict | None) -> dict:
    """The verdict on one case.

    Parameters
    ----------
    case : dict
        A generator's case (``truth``, ``expect``).
    exit_code : int or None
        The command's exit code; None for a timeout.
    params : dict or None
        PARAMS.json, when written.

    Returns
    -------
    dict
        ``outcome`` (``right``, ``wrong``, ``refused right``, ``refused needlessly``,
        ``refused (either)``, ``timeout``, ``crash``), ``answered``, and for an answer
        ``estimate``, ``std``, ``rel_err`` and ``z`` (each ``{"M", "B", "K"}``).
    """
    truth, expect = case["truth"], case["expect"]
    out: dict = {"answered": exit_code == 0}
    if exit_code is None:
        out["outcome"] = "timeout"
    elif exit_code in REFUSALS:
        out["outcome"] = {"refuse": "refused right", "answer": "refused needlessly"}.get(
            expect, "refused (either)"
        )
    elif exit_code != 0 or params is None:
        out["outcome"] = "crash"
    if exit_code != 0 or params is None:
        return out
    est = {p: _finite(params.get(p)) for p in PARAMS}
    std = {p: _finite(params.get(f"{p}_std")) for p in PARAMS}
    rel, z, wrong = {}, {}, False
    for p in PARAMS:
        if est[p] is None:
            rel[p], z[p], wrong = None, None, True
            continue
        err = est[p] - truth[p]
        rel[p] = err / truth[p]
        z[p] = err / std[p] if std[p] else None
        wrong |= abs(err) > max(WRONG_STD * (std[p] or 0.0), WRONG_REL * abs(truth[p]))
    out.update(outcome="wrong" if wrong else "right", estimate=est, std=std, rel_err=rel, z=z)
    return out


def run_case(command: list[str], case: dict, work: Path, name: str, timeout: float) -> dict:
    """Write the case's CSV, run ``learn object`` on it and score the answer."""
    data, params_path = work / f"{name}.csv", work / f"{name}.json"
    data.write_text(case["csv_text"])
    args = [*command, "learn", "object", "--data", str(data), "--dt", repr(case["dt"])]
    args += ["--out", str(params_path)]
    start = time.perf_counter()
    try:
        proc = subprocess.run(args, capture_output=True, text=True, timeout=timeout)
        code, text = proc.returncode, (proc.stdout + proc.stderr).strip()
    except subprocess.TimeoutExpired:
        code, text = None, f"no answer within {timeout:g} s"
    seconds = time.perf_counter() - start
    params = None
    if params_path.is_file():
        try:
            params = json.loads(params_path.read_text())
        except json.JSONDecodeError as exc:
            text += f"\n{params_path}: not JSON ({exc})"
    result = score(case, code, params)
    last = text.splitlines()[-3:] if text else []
    result.update(exit=code, seconds=round(seconds, 2), message=" | ".join(last))
    return result


def summarise(results: list[dict]) -> dict:
    """Counts, interval coverage and the spread of z over the answered cases."""
    answered = [r for r in results if r["answered"] and "z" in r]
    outcome = [r["outcome"] for r in results]
    zs = {p: [r["z"][p] for r in answered if r["z"][p] is not None] for p in PARAMS}
    every_z = [v for p in PARAMS for v in zs[p]]

    def sd(v):
        if len(v) < 2:
            return None
        m = sum(v) / len(v)
        return math.sqrt(sum((x - m) ** 2 for x in v) / (len(v) - 1))

    return {
        "cases": len(results),
        "answered": len(answered),
        "wrong with exit 0": outcome.count("wrong"),
        "answered where a refusal was expected": sum(
            r["answered"] and r["expect"] == "refuse" for r in results
        ),
        "refused right": outcome.count("refused right"),
        "refused needlessly": outcome.count("refused needlessly"),
        "refused (either)": outcome.count("refused (either)"),
        "crash": outcome.count("crash"),
        "timeout": outcome.count("timeout"),
        f"coverage of +-{COVER_STD:g} std": (
            sum(abs(v) <= COVER_STD for v in every_z) / len(every_z) if every_z else None
        ),
        "std of z": {p: sd(zs[p]) for p in PARAMS},
    }


def _pct(x) -> str:
    return "-" if x is None else f"{100 * x:+.1f}"


def _num(x, fmt: str = "+.2f") -> str:
    return "-" if x is None else format(x, fmt)


def family_table(family: str, rows: list[dict]) -> str:
    """One family's cases, one line each."""
    head = (
        f"{'seed':>4} {'expect':>7} {'exit':>4} {'outcome':<19} {'CRB max':>8} "
        f"{'M err%':>7} {'B err%':>7} {'K err%':>7} {'z M':>6} {'z B':>6} {'z K':>6} {'s':>6}"
    )
    lines = [f"== {family} ==", head]
    for r in rows:
        rel, z = r.get("rel_err", {}), r.get("z", {})
        crb = list(r["crb"].values())
        crb_s = "-" if not crb else "inf" if None in crb else f"{max(crb):.3g}"
        lines.append(
            f"{r['seed']:>4} {r['expect']:>7} {_num(r['exit'], 'd'):>4} {r['outcome']:<19} "
            f"{crb_s:>8} {_pct(rel.get('M')):>7} {_pct(rel.get('B')):>7} {_pct(rel.get('K')):>7} "
            f"{_num(z.get('M')):>6} {_num(z.get('B')):>6} {_num(z.get('K')):>6} {r['seconds']:>6.1f}"
        )
    return "\n".join(lines)


def summary_table(by_family: dict[str, list[dict]], summary: dict) -> str:
    """Counts per family and over all cases."""
    cols = ("right", "wrong", "refused right", "refused needlessly", "refused (either)")
    head = f"{'family':<22} {'n':>3} {'right':>5} {'WRONG':>5} {'ref.ok':>6} {'ref.needless':>12} {'ref.either':>10} {'crash/timeout':>13}"
    lines = [head]
    for family, rows in by_family.items():
        out = [r["outcome"] for r in rows]
        bad = out.count("crash") + out.count("timeout")
        c = [out.count(k) for k in cols]
        lines.append(
            f"{family:<22} {len(rows):>3} {c[0]:>5} {c[1]:>5} {c[2]:>6} {c[3]:>12} {c[4]:>10} {bad:>13}"
        )
    lines.append("")
    lines += _summary_lines(summary, "")
    return "\n".join(lines)


def _summary_lines(summary: dict, indent: str) -> list[str]:
    lines = []
    for key, value in summary.items():
        if key == "std of z":
            value = ", ".join(f"{p} {_num(v, '.2f')}" for p, v in value.items())
        elif isinstance(value, dict):
            lines += [f"{indent}{key}:", *_summary_lines(value, indent + "  ")]
            continue
        elif isinstance(value, float):
            value = f"{value:.3f}"
        lines.append(f"{indent}{key}: {value}")
    return lines


def _clean(x):
    """JSON-safe: non-finite floats become None."""
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if isinstance(x, dict):
        return {k: _clean(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_clean(v) for v in x]
    return x


def _learner_state() -> dict:
    """The commit and whether the learner's sources differ from it (names only)."""

    def git(*a):
        try:
            return subprocess.run(
                ["git", *a], cwd=ROOT, capture_output=True, text=True, timeout=30
            ).stdout.strip()
        except (OSError, subprocess.SubprocessError):
            return ""

    return {
        "commit": git("rev-parse", "HEAD"),
        "uncommitted_in_src": git("status", "--porcelain", "--", "src/mirrorsim").splitlines(),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--generator", default="msd_lab", help="module in benchmarks/generators")
    parser.add_argument("--seeds", type=int, default=3, help="seeds per family (default 3)")
    parser.add_argument("--first-seed", type=int, default=0)
    parser.add_argument("--families", default="", help="comma-separated; default all")
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "out" / "msd_independent")
    parser.add_argument("--timeout", type=float, default=600.0, help="seconds per case")
    args = parser.parse_args(argv)
    gen = load_generator(args.generator)
    families = [f for f in args.families.split(",") if f] or list(gen.CASES)
    unknown = [f for f in families if f not in gen.CASES]
    if unknown:
        raise SystemExit(f"--families: unknown {', '.join(unknown)}; known: {', '.join(gen.CASES)}")
    if args.seeds < 1:
        raise SystemExit("--seeds must be at least 1")
    command = mirrorsim_command()
    seeds = range(args.first_seed, args.first_seed + args.seeds)
    results, by_family = [], {}
    with tempfile.TemporaryDirectory(prefix="msd_independent_") as tmp:
        for family in families:
            for seed in seeds:
                case = gen.make_case(family, seed)
                r = run_case(command, case, Path(tmp), f"{family}-{seed}", args.timeout)
                r.update(
                    family=family,
                    seed=seed,
                    expect=case["expect"],
                    truth={p: case["truth"][p] for p in PARAMS},
                    noise_var=case["noise_var"],
                    dt=case["dt"],
                    crb={p: _finite(v) for p, v in case.get("crb_relative_std", {}).items()},
                    notes=case["notes"],
                )
                results.append(r)
                by_family.setdefault(family, []).append(r)
            print(family_table(family, by_family[family]), "\n", flush=True)
    summary = summarise(results)
    # the same on the cases recorded as documented and determined (expect "answer") alone
    summary["on the cases expected to be answered"] = {
        k: v
        for k, v in summarise([r for r in results if r["expect"] == "answer"]).items()
        if k
        in (
            "cases",
            "answered",
            "wrong with exit 0",
            f"coverage of +-{COVER_STD:g} std",
            "std of z",
        )
    }
    print(summary_table(by_family, summary))
    args.out.mkdir(parents=True, exist_ok=True)
    report = {
        "generator": args.generator,
        "families": families,
        "seeds": list(seeds),
        "command": [*command, "learn", "object", "--data", "F", "--dt", "DT", "--out", "P.json"],
        "date": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "learner": _learner_state(),
        "rule": {"wrong_rel": WRONG_REL, "wrong_std": WRONG_STD, "cover_std": COVER_STD},
        "summary": summary,
        "cases": results,
    }
    (args.out / "results.json").write_text(json.dumps(_clean(report), indent=1) + "\n")
    print(f"\nwrote {args.out / 'results.json'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
