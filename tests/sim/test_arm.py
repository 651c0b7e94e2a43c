"""The MuJoCo arm against the closed form of Eq. 2.77; limits, dynamics, rendering."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose

from mirrorsim.models.kinematics import (
    THESIS_ARM,
    PlanarChain,
    forward_kinematics,
    jacobian,
    sample_configurations,
)
from mirrorsim.sim.arm import ArmSim, ArmSpec, RenderUnavailable, build_mjcf

ATOL = 1e-9  # chain units (cm): the engine and Eq. 2.77 must agree to round-off


@pytest.fixture(scope="module")
def sim() -> ArmSim:
    return ArmSim()


def test_site_matches_eq_2_77_on_random_configurations(sim, rng):
    Q = sample_configurations(THESIS_ARM, 200, rng)
    assert_allclose(sim.forward_kinematics(Q), forward_kinematics(THESIS_ARM, Q), atol=ATOL, rtol=0)


def test_site_jacobian_matches_closed_form(sim, rng):
    for q in sample_configurations(THESIS_ARM, 20, rng):
        sim.set_configuration(q)
        assert_allclose(sim.site_jacobian(), jacobian(THESIS_ARM, q), atol=1e-8)


def test_other_chains_also_match(rng):
    chain = PlanarChain((1.0, 0.5, 0.7, 0.3), (-np.pi,) * 4, (np.pi,) * 4, unit="m")
    sim = ArmSim(ArmSpec(chain=chain, metres_per_unit=1.0))
    Q = sample_configurations(chain, 50, rng)
    assert_allclose(sim.forward_kinematics(Q), forward_kinematics(chain, Q), atol=ATOL)


def test_thesis_joint_limits_are_in_the_model(sim):
    assert_allclose(sim.model.jnt_range, [[-np.pi / 2, np.pi / 2], [0, np.pi], [0, np.pi]])
    assert sim.model.jnt_limited.all()


def test_dynamic_servo_reaches_target_and_respects_limits(rng):
    sim = ArmSim()
    sim.reset([0.0, 0.5, 0.5])
    target = np.array([0.7, 1.2, 0.4])
    qs, xs = sim.track(np.tile(target, (100, 1)), dt=0.02)  # 2 s
    assert_allclose(qs[-1], target, atol=2e-3)
    assert_allclose(xs[-1], forward_kinematics(THESIS_ARM, qs[-1]), atol=ATOL)
    # a target beyond the limits is clipped; the joint stays inside (up to the soft limit)
    sim.reset([0.0, 0.5, 0.5])
    qs, _ = sim.track(np.tile([3.0, -1.0, 4.0], (100, 1)), dt=0.02)
    assert (
        np.all(qs[:, 0] <= np.pi / 2 + 0.01)
        and np.all(qs[:, 1] >= -0.01)
        and np.all(qs[:, 2] <= np.pi + 0.01)
    )


def test_deterministic(rng):
    a, b = ArmSim(), ArmSim()
    targets = sample_configurations(THESIS_ARM, 10, rng)
    assert_allclose(a.track(targets)[1], b.track(targets)[1], rtol=0, atol=0)


def test_mjcf_and_input_validation(sim):
    xml = build_mjcf(ArmSpec())
    assert 'site name="ee"' in xml and xml.count("<joint") == 3
    with pytest.raises(ValueError, match=r"shape \(3,\)"):
        sim.set_configuration([0.0, 1.0])
    with pytest.raises(ValueError, match="positive"):
        ArmSpec(kp=-1.0)


def test_render_png(tmp_path, sim):
    try:
        image = sim.render(
            tmp_path / "arm.png", q=[0.3, 1.0, 0.8], target=[20.0, 30.0], width=160, height=120
        )
    except RenderUnavailable as exc:
        pytest.skip(str(exc))
    assert image.shape == (120, 160, 3) and image.std() > 1.0
    assert (tmp_path / "arm.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_render_frames_shows_the_arm_moving(sim):
    try:
        frames = sim.render_frames(
            [[0.0, 0.5, 0.5], [1.2, 0.5, 0.5]], [[10.0, 0.0], [0.0, 10.0]], width=96, height=96
        )
    except RenderUnavailable as exc:
        pytest.skip(str(exc))
    assert frames.shape == (2, 96, 96, 3) and frames.dtype == np.uint8
    assert np.abs(frames[0].astype(int) - frames[1].astype(int)).sum() > 0
