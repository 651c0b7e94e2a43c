"""Load another version of a mirrorsim module from a file, for the benchmarks' ``--against``."""

from __future__ import annotations

import importlib.util
import sys
from types import ModuleType


def load_module(path: str, name: str) -> ModuleType:
    """The module in ``path`` under ``name`` (registered in ``sys.modules``: dataclasses and
    named tuples look their module up); exits naming the path if it cannot be loaded."""
    spec = importlib.util.spec_from_file_location(name, path)
    if spec is None or spec.loader is None:
        raise SystemExit(f"cannot load {path}")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod
