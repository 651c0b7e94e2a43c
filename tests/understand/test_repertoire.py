"""The table-top repertoire (Table 3.1, Fig. 3.3), its context priors and the scene reader."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose

from mirrorsim.io import InputError
from mirrorsim.understand.io import scene_from_dict
from mirrorsim.understand.repertoire import (
    FieldParams,
    build_repertoire,
    concat_repertoires,
    context_prior,
    field_velocity,
    goal_directed_repertoire,
    simulate,
    target_marginal,
    with_prior,
)

EXACT_RTOL = 1e-12
#: A noise-free approach must end this close to its target [m].
REACH_ATOL = 0.03

SCENE = {
    "start": [0.0, 0.0],
    "targets": [
        {"id": "cup-A", "position": [-0.2, 0.4], "handle": "left"},
        {"id": "cup-B", "position": [0.25, 0.35], "handle": "none"},
    ],
}


def noise_free(rep):
    return rep._replace(sigma_i=0 * rep.sigma_i, sigma_f=0 * rep.sigma_f, start_std=0.0)


def test_labels_and_default_prior():
    rep = build_repertoire(SCENE, affordance=1.0, prior_floor=0.0)
    assert rep.labels == (
        "cup-A/approach-from-left",
        "cup-A/approach-straight",
        "cup-A/approach-from-right",
        "cup-B/approach-from-left",
        "cup-B/approach-straight",
        "cup-B/approach-from-right",
        "stop",
        "down",
    )
    assert rep.target[:3] == ("cup-A",) * 3 and rep.target[6:] == (None, None)
    # uniform over the five actions and the two targets
    assert_allclose(rep.prior, [0.1] * 6 + [0.2, 0.2], rtol=EXACT_RTOL)


def test_affordance_favours_the_handle_side():
    rep = build_repertoire(SCENE, affordance=4.0, prior_floor=0.0)
    a = [
        rep.prior[rep.index(f"cup-A/{x}")]
        for x in ("approach-from-left", "approach-straight", "approach-from-right")
    ]
    assert_allclose(np.array(a) / sum(a), [4 / 6, 1 / 6, 1 / 6], rtol=EXACT_RTOL)
    # the target's total mass is unchanged by the affordance
    assert_allclose(sum(a), 0.3, rtol=EXACT_RTOL)
    b = [
        rep.prior[rep.index(f"cup-B/{x}")]
        for x in ("approach-from-left", "approach-straight", "approach-from-right")
    ]
    assert_allclose(b, [0.1] * 3, rtol=EXACT_RTOL)


def test_goal_preference_and_action_prior():
    scene = dict(SCENE, prior={"targets": {"cup-A": 0.8}, "actions": {"approach-from-right": 0.9}})
    rep = build_repertoire(scene, affordance=1.0, prior_floor=0.0)
    ids, marg = target_marginal(rep.prior[None], rep)
    assert ids == ("cup-A", "cup-B")
    approach = 0.9 + 2 * 0.025
    assert_allclose(marg[0], [0.8 * approach, 0.2 * approach], rtol=EXACT_RTOL)
    assert_allclose(rep.prior[rep.index("cup-A/approach-from-right")], 0.8 * 0.9, rtol=EXACT_RTOL)
    assert_allclose(rep.prior[rep.index("stop")], 0.025, rtol=EXACT_RTOL)


def test_prior_floor_keeps_every_model_possible():
    scene = dict(SCENE, prior={"actions": {"approach-straight": 1.0}})
    rep = build_repertoire(scene, prior_floor=1e-3)
    assert rep.prior.min() == pytest.approx(1e-3 / rep.n_models)
    assert_allclose(rep.prior.sum(), 1.0)


def test_context_mixture_is_a_distribution():
    scene = scene_from_dict(SCENE)
    rep = build_repertoire(scene)
    p1 = context_prior(scene._replace(prior_targets={"cup-A": 1.0}), rep.target, rep.action)
    p2 = context_prior(scene._replace(prior_targets={"cup-B": 1.0}), rep.target, rep.action)
    mix = 0.3 * p1 + 0.7 * p2  # p(i) = sum_c p(c) p(i | c)
    assert_allclose(with_prior(rep, mix).prior, mix, rtol=1e-12)


def lateral(rep, x, m):
    """Signed distance left of the start-goal line (positive = left of the motion)."""
    a = (rep.goal[m] - rep.start)[:2]
    a = a / np.linalg.norm(a)
    n = np.array([-a[1], a[0]])
    return (x[:, :2] - rep.start[:2]) @ n


@pytest.mark.parametrize("target", ["cup-A", "cup-B"])
def test_approaches_go_round_the_named_side_and_reach_the_target(target):
    rep = noise_free(build_repertoire(SCENE))
    rng = np.random.default_rng(0)
    for act, sign in (
        ("approach-from-left", 1),
        ("approach-straight", 0),
        ("approach-from-right", -1),
    ):
        m = rep.index(f"{target}/{act}")
        _, x, _ = simulate(rep, m, 60, rng=rng, x0=rep.start)
        lat = lateral(rep, x, m)
        if sign == 0:
            assert np.abs(lat).max() < 1e-9
        else:
            assert (sign * lat).max() > 0.05 and (sign * lat).min() > -1e-9
        assert np.linalg.norm(x[-1] - rep.goal[m]) < REACH_ATOL


def test_stop_stays_and_down_returns():
    rep = noise_free(build_repertoire(SCENE))
    rng = np.random.default_rng(0)
    x0 = np.array([0.1, 0.3])
    _, x, _ = simulate(rep, rep.index("stop"), 20, rng=rng, x0=x0)
    assert_allclose(x, np.tile(x0, (21, 1)))
    _, x, _ = simulate(rep, rep.index("down"), 80, rng=rng, x0=x0)
    assert np.linalg.norm(x[-1] - rep.start) < 1e-3


def test_field_saturates_speed():
    rep = build_repertoire(SCENE, FieldParams(max_speed=0.5))
    x = np.random.default_rng(1).normal(size=(200, 2))
    m = np.random.default_rng(2).integers(0, rep.n_models, 200)
    speed = np.linalg.norm(field_velocity(rep, x, m), axis=1)
    assert speed.max() <= 0.5 + 1e-12


def test_three_dimensional_scene_keeps_the_height():
    scene = {"start": [0, 0, 0.1], "targets": [{"id": "a", "position": [0.2, 0.4, 0.3]}]}
    rep = noise_free(build_repertoire(scene))
    assert rep.dim == 3
    _, x, _ = simulate(
        rep, rep.index("a/approach-from-left"), 80, rng=np.random.default_rng(0), x0=rep.start
    )
    assert np.linalg.norm(x[-1] - rep.goal[0]) < REACH_ATOL
    # the obstacle is shifted in the table plane only: at the target's height
    assert_allclose(rep.obstacle[:3, 2], 0.3, rtol=EXACT_RTOL)


def test_goal_directed_repertoire_and_concat():
    a = goal_directed_repertoire(["g1", "g2"], [[0, 1], [1, 0]], [2.0, 3.0], 0.1, start=[0, 0])
    b = goal_directed_repertoire(["stop"], [[0, 0]], [0.0], 0.05, start=[0, 0])
    c = concat_repertoires(a, b, prior_weights=(0.8, 0.2))
    assert c.labels == ("g1", "g2", "stop")
    assert_allclose(c.prior, [0.4, 0.4, 0.2])
    assert_allclose(field_velocity(c, [[0.0, 0.0]] * 3, [0, 1, 2]), [[0, 2], [3, 0], [0, 0]])
    with pytest.raises(ValueError, match="unique"):
        concat_repertoires(a, a)


@pytest.mark.parametrize(
    ("doc", "field"),
    [
        ({"targets": []}, "start"),
        ({"start": [0, 0], "targets": [{"id": "a", "position": [0, 1, 2]}]}, "targets[0].position"),
        (
            {"start": [0, 0], "targets": [{"id": "a", "position": [0, 1], "handle": "up"}]},
            "targets[0].handle",
        ),
        (
            {
                "start": [0, 0],
                "targets": [{"id": "a", "position": [0, 1]}],
                "prior": {"targets": {"b": 0.5}},
            },
            "prior.targets.b",
        ),
        (
            {"start": [0, 0], "targets": [{"id": "a", "position": [0, 1]}], "actions": ["fly"]},
            "actions",
        ),
        (
            {
                "start": [0, 0],
                "targets": [{"id": "a", "position": [0, 1]}],
                "prior": {"actions": {"stop": 0.7, "down": 0.6}},
            },
            "prior.actions",
        ),
        (
            {
                "start": [0, 0],
                "targets": [{"id": "a", "position": [0, 1]}, {"id": "a", "position": [1, 1]}],
            },
            "targets[1].id",
        ),
        ({"start": [0, "x"], "targets": []}, "start"),
    ],
)
def test_bad_scenes_name_the_field(doc, field):
    with pytest.raises(InputError) as err:
        scene_from_dict(doc, path="SCENE.json")
    assert err.value.field == field and "SCENE.json" in str(err.value)


from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402


@settings(max_examples=40, deadline=None)
@given(
    pa=st.floats(0.0, 1.0),
    pr=st.floats(0.0, 1.0),
    affordance=st.floats(1.0, 10.0),
    floor=st.floats(0.0, 0.5),
    handles=st.tuples(
        st.sampled_from(["left", "right", "none"]), st.sampled_from(["left", "right", "none"])
    ),
)
def test_context_prior_is_always_a_distribution(pa, pr, affordance, floor, handles):
    scene = scene_from_dict(
        {
            "start": [0, 0],
            "targets": [
                {"id": "a", "position": [-0.2, 0.4], "handle": handles[0]},
                {"id": "b", "position": [0.2, 0.4], "handle": handles[1]},
            ],
            "prior": {"targets": {"a": pa}, "actions": {"approach-from-right": pr}},
        }
    )
    rep = build_repertoire(scene, affordance=affordance, prior_floor=floor)
    assert np.all(rep.prior >= floor / rep.n_models - 1e-15)
    assert_allclose(rep.prior.sum(), 1.0, rtol=1e-12)
    ids, marg = target_marginal(rep.prior[None], rep)
    # the affordance moves mass between the approaches of one target, never between targets
    no_aff = build_repertoire(scene, affordance=1.0, prior_floor=floor)
    assert_allclose(marg, target_marginal(no_aff.prior[None], no_aff)[1], rtol=1e-9)


class Still:
    def inverse(self, x):
        return np.zeros_like(x)

    def forward(self, x, u, dt):
        return x + dt * u


def test_pairs_survive_concatenation_and_are_checked():
    from mirrorsim.models.pairs import CoupledPair
    from mirrorsim.understand.repertoire import add_pair

    a = add_pair(build_repertoire(SCENE), "mine", Still(), sigma_i=0.1)
    assert isinstance(Still(), CoupledPair)
    assert a.pairs[0][0] == a.index("mine") and a.prior[-1] == pytest.approx(1 / 9)
    b = goal_directed_repertoire(["g"], [[0, 1]], [2.0], 0.1, start=[0, 0])
    c = concat_repertoires(b, a)
    assert c.pairs[0][0] == c.index("mine")
    _, x, _ = simulate(
        noise_free(c), c.index("mine"), 5, rng=np.random.default_rng(0), x0=[0.1, 0.1]
    )
    assert_allclose(x, 0.1)
    with pytest.raises(ValueError, match="CoupledPair"):
        with_prior(a._replace(pairs=((0, object()),)), a.prior)
