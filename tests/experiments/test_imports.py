"""Experiments never import experiments, and benchmarks import none (issue 11).

What two experiments share is library code; an experiment may import only the result
containers of ``experiments/base.py``.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
EXPERIMENTS = ROOT / "src" / "mirrorsim" / "experiments"
ALLOWED = {"mirrorsim.experiments.base"}


def _imported(path: Path) -> list[tuple[int, str]]:
    """(line, module) of every import in the file, relative ones resolved in experiments/."""
    out = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:  # relative: only experiments/ modules use them here
                base = "mirrorsim.experiments"
                mod = f"{base}.{node.module}" if node.module else base
            else:
                mod = node.module or ""
            if mod == "mirrorsim.experiments":  # from mirrorsim.experiments import x
                out += [(node.lineno, f"{mod}.{a.name}") for a in node.names]
            else:
                out.append((node.lineno, mod))
    return out


def _offences(path: Path, allowed: set[str]) -> list[str]:
    return [
        f"{path.relative_to(ROOT)}:{line}: imports {mod}"
        for line, mod in _imported(path)
        if (mod == "mirrorsim.experiments" or mod.startswith("mirrorsim.experiments."))
        and mod not in allowed
    ]


@pytest.mark.parametrize(
    "path",
    sorted(p for p in EXPERIMENTS.glob("*.py") if p.name != "__init__.py"),
    ids=lambda p: p.name,
)
def test_an_experiment_imports_no_other_experiment(path):
    assert _offences(path, ALLOWED) == []


def test_no_benchmark_imports_an_experiment():
    bad = [o for p in sorted((ROOT / "benchmarks").glob("*.py")) for o in _offences(p, set())]
    assert bad == []


def test_the_check_finds_an_offence(tmp_path):
    (tmp_path / "x.py").write_text(
        "from mirrorsim.experiments.understanding import train_lexicon\n"
        "from mirrorsim.experiments import describing\n"
        "from .plotting import new_figure\n"
    )
    found = [m for _, m in _imported(tmp_path / "x.py")]
    assert found == [
        "mirrorsim.experiments.understanding",
        "mirrorsim.experiments.describing",
        "mirrorsim.experiments.plotting",
    ]
