"""Shared fixtures: where the real data sets live, and a seeded generator."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]


def shared_data_dir() -> Path:
    """``../shared/data`` beside the project, or ``$MIRRORSIM_SHARED_DATA``."""
    env = os.environ.get("MIRRORSIM_SHARED_DATA")
    return Path(env) if env else ROOT.parent / "shared" / "data"


@pytest.fixture
def shared_data() -> Path:
    """The real data folder; the test is skipped, with the reason, where it is absent."""
    path = shared_data_dir()
    if not path.is_dir():
        pytest.skip(f"real data folder {path} is absent (set MIRRORSIM_SHARED_DATA to use another)")
    return path


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20261213)
