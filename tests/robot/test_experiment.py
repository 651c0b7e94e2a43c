"""The experiment ``robot``, quick."""

from __future__ import annotations

import pytest


@pytest.mark.slow
def test_robot_quick(tmp_path):
    from mirrorsim.experiments import load

    res = load("robot").main(seed=0, out=tmp_path, quick=True)
    names = [c.quantity for c in res.comparisons]
    assert any("intended object" in n for n in names)
    fk = next(c for c in res.comparisons if "forward-kinematics" in c.quantity)
    assert fk.met
    assert (tmp_path / "episodes" / "robot.md").exists()
