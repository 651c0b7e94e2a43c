"""Verbs grounded in the robot's internal models (issue 12 item 4)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from mirrorsim.robot.verbs import (
    KINDS,
    VERBS,
    act_path,
    ground_verbs,
    mass_channel,
    verb_channel,
    verb_right,
)

START = np.array([0.0, 0.15])
GOAL = np.array([0.2, 0.45])


def test_the_partners_verbs_move_the_hand_as_they_say():
    rng = np.random.default_rng(0)
    d = np.linalg.norm(GOAL - START)
    ends = {v: act_path(v, START, GOAL, rng) for v in VERBS}
    assert np.linalg.norm(ends["reach"][-1] - GOAL) < 0.04
    assert np.linalg.norm(ends["push"][-1] - START) > d + 0.08  # past the object
    assert np.linalg.norm(ends["point"][-1] - START) == pytest.approx(0.4 * d, abs=0.03)
    for v in ("take", "come"):
        assert np.linalg.norm(ends[v][-1] - START) < 1e-9
    take = ends["take"]
    assert np.min(np.linalg.norm(take - GOAL, axis=1)) < 0.04  # it went there first
    stop = ends["stop"]
    assert np.ptp(stop, axis=0).max() < 0.01  # held still
    assert np.linalg.norm(stop[0] - START) > 0.05  # away from the rest: not "come back"
    assert all(np.isfinite(p).all() and p.shape[1] == 2 for p in ends.values())
    with pytest.raises(ValueError, match="unknown verb"):
        act_path("juggle", START, GOAL, rng)


def test_mass_channel_sums_the_models_of_a_kind_in_each_part_in_order():
    rep = SimpleNamespace(action=("reach", "push", "reach", "stop", "down", "point"))
    post = np.zeros((4, 6))
    post[:2] = [0.5, 0, 0.5, 0, 0, 0]  # early: the two reaches
    post[2:] = [0.1, 0.1, 0.0, 0.0, 0.6, 0.2]  # late: mostly down
    ch = mass_channel(rep, post)
    assert ch.shape == (2 * len(KINDS),)
    assert np.allclose(ch, [1.0, 0, 0, 0, 0, 0.1, 0.1, 0.2, 0.0, 0.6])
    # the same frames in the other order are another channel: the order is carried
    assert not np.allclose(mass_channel(rep, post[::-1]), ch)
    assert np.allclose(mass_channel(rep, post, parts=1), (post @ _per_kind(rep).T).mean(axis=0))
    with pytest.raises(ValueError, match="mass_channel needs"):
        mass_channel(rep, post[:1])


def test_verb_channel_leaves_out_the_frames_before_the_filters_decision():
    """Before the first decision (0.7 for 5 frames) the mass says where the hand started."""
    rep = SimpleNamespace(action=("reach", "push", "point", "stop", "down"))
    post = np.zeros((30, 5))
    post[:8] = [0.5, 0.0, 0.0, 0.5, 0.0]  # held at the object: reach and stop alike
    post[8:12] = [0.1, 0.1, 0.1, 0.1, 0.6]  # moving off, not yet decided (below 0.7)
    post[12:] = [0.05, 0.0, 0.0, 0.05, 0.9]  # the return, decided at frame 12 + 4
    ch = verb_channel(rep, post)
    assert np.allclose(ch, mass_channel(rep, post[16:]))  # from the decision's frame on
    assert np.allclose(ch[[KINDS.index("reach"), 5 + KINDS.index("down")]], [0.05, 0.9])
    # over all the frames (the old channel) the start's hold lifts the early reach
    assert mass_channel(rep, post)[KINDS.index("reach")] > 0.25
    # a stricter rule decides later (or never: all frames)
    assert np.allclose(verb_channel(rep, post, threshold=0.95), mass_channel(rep, post))
    assert np.allclose(verb_channel(rep, post, hold=10), mass_channel(rep, post[12 + 9 :]))
    assert np.allclose(verb_channel(rep, post, hold=20), mass_channel(rep, post))  # 18 frames
    with pytest.raises(ValueError, match="verb_channel needs"):
        verb_channel(rep, post[:, :4])


def _per_kind(rep):
    return np.array([[a == k for a in rep.action] for k in KINDS], dtype=float)


def test_take_is_grounded_only_in_its_order():
    """A reach early and a return late is "take"; the return before the reach is not."""
    rng = np.random.default_rng(3)
    e = np.eye(len(KINDS))
    r, d, p, s_ = (e[KINDS.index(k)] for k in ("reach", "down", "push", "stop"))
    shows = {"take the cup": (r, d), "push the cup": (p, p), "stop": (s_, s_), "come back": (d, d)}
    utt, ch = [], []
    for _ in range(5):
        for words, (early, late) in shows.items():
            utt.append(words)
            ch.append(np.r_[early, late] * 0.9 + 0.1 * rng.dirichlet(np.ones(2 * len(KINDS))))
    m = ground_verbs(utt, ch)
    assert m["take"]["sequence"] == [["reach"], ["down"]] and m["take"]["kinds"] == [
        "down",
        "reach",
    ]
    assert verb_right("take", m["take"]) and verb_right("push", m["push"])
    assert verb_right("come", m["come back"]) and not verb_right("take", m["push"])
    backwards = dict(m["take"], sequence=[["down"], ["reach"]])
    assert not verb_right("take", backwards)
    assert not verb_right("take", {"kinds": ["down"], "sequence": [[], ["down"]]})  # the old error


def test_ground_verbs_finds_single_models_and_families():
    rng = np.random.default_rng(1)
    onehot = np.eye(len(KINDS))
    utt, ch = [], []
    for _ in range(4):
        for words, kinds in (
            ("push the cup", ["push"]),
            ("point at the box", ["point"]),
            ("take the cup", ["reach", "down"]),
            ("stop", ["stop"]),
        ):
            v = sum(onehot[KINDS.index(k)] for k in kinds) / len(kinds)
            if rng.random() < 0.4:
                words = words + " red"  # said at random: a colour, no verb
            utt.append(words)
            ch.append(0.9 * v + 0.1 * rng.dirichlet(np.ones(len(KINDS))))
    m = ground_verbs(utt, ch)
    assert m["push"]["kinds"] == ["push"]
    assert m["point at"]["kinds"] == ["point"]  # said only together: one unit
    assert ground_verbs(utt, ch, units=False)["at"]["kinds"] == ["point"]
    # take's reach and return in the one part: both lifted, one kind a part kept
    assert m["take"]["lifted"] == [["down", "reach"]]
    assert len(m["take"]["kinds"]) == 1
    assert ground_verbs(utt, ch, one_per_part=False)["take"]["kinds"] == ["down", "reach"]
    assert m["stop"]["kinds"] == ["stop"]
    # "cup" is said with push and take: it lifts push, reach and down by 0.2-0.4 only
    assert set(m["cup"]["kinds"]) <= {"push", "reach", "down"}
    assert "the" in m and "stop" not in m["the"]["kinds"]
    assert m["red"]["kinds"] == []
    assert m["push"]["z_bound"] > 2.5  # Bonferroni over the (word, kind) tests


@pytest.mark.slow
def test_learn_verbs_reports_six_verbs():
    from mirrorsim.robot.body import learn_body
    from mirrorsim.robot.verbs import learn_verbs
    from mirrorsim.sim.table_world import TableWorld

    body = learn_body(TableWorld(()), np.random.default_rng(0), n_babble=500, max_iter=20)
    r = learn_verbs(body, np.random.default_rng([0, 4]), per_verb=3)
    assert r["demonstrations"] == 18 and r["of"] == 6
    assert set(r["verbs"]) == set(VERBS)
    assert r["grounded_right"] == sum(v["right"] for v in r["verbs"].values())
    # push and point are the verbs whose paths end unlike every other's
    assert r["verbs"]["push"]["right"] and r["verbs"]["point"]["right"]


def test_own_words_are_the_words_only_one_verb_uses():
    from mirrorsim.robot.verbs import _tokens, own_words

    vw = {v: (v,) for v in VERBS} | {"reach": ("go to", "reach"), "come": ("go back", "Come home!")}
    own = own_words(vw)
    assert own["reach"] == ["reach", "to"] and own["come"] == ["back", "come", "home"]
    assert "go" not in own["reach"] + own["come"]  # said for two verbs: neither's
    assert _tokens("Okay, grab the Red cup.") == ["okay", "grab", "the", "red", "cup"]
    with pytest.raises(ValueError, match="no phrases for"):
        own_words({"reach": ("reach",)})


@pytest.mark.slow
def test_learn_verbs_from_an_independent_partner_scores_its_own_words():
    from mirrorsim.robot.body import learn_body
    from mirrorsim.robot.partners import load
    from mirrorsim.robot.verbs import learn_verbs, own_words
    from mirrorsim.sim.table_world import TableWorld

    ines = load("ines")
    body = learn_body(TableWorld(()), np.random.default_rng(0), n_babble=300, max_iter=10)
    r = learn_verbs(
        body,
        np.random.default_rng(7),
        per_verb=2,
        n_particles=100,
        seeing="simulator",
        partner=ines,
    )
    assert r["partner"] == "ines" and r["demonstrations"] == 12
    own = own_words(ines.VERB_WORDS)
    for verb, v in r["verbs"].items():
        others = {w for u in own if u != verb for w in own[u]}
        for w in v["words"]:  # scored through its own words (or units of them) only
            assert set(w.split()) & set(own[verb]) and not set(w.split()) & others
        got = [verb_right(verb, m) for m in v["words"].values()]
        wrong = [
            not ok and bool(m["kinds"]) for ok, m in zip(got, v["words"].values(), strict=True)
        ]
        assert v["right"] == (any(got) and not any(wrong))


def test_verb_channel_decides_after_the_hand_leaves_its_start():
    """At the rest every move shares, down (whose goal it is) and stop explain a still hand."""
    rep = SimpleNamespace(action=("reach", "push", "point", "stop", "down"), sigma_o=0.01)
    post = np.zeros((40, 5))
    post[:12] = [0.0, 0.0, 0.0, 0.2, 0.8]  # still at the rest: down decided at frame 4
    post[12:] = [0.9, 0.05, 0.0, 0.05, 0.0]  # the reach, decided at frame 12 + 4
    z = np.zeros((40, 2))
    z[12:] = np.linspace(0.0, 0.3, 28)[:, None] * [0.0, 1.0]
    z[12:, 0] += 0.001
    z[0] = np.nan  # a lost first frame: the start is where the hand is first seen
    assert np.allclose(verb_channel(rep, post), mass_channel(rep, post[4:]))  # without z
    left = int(np.flatnonzero(np.linalg.norm(z - z[1], axis=1) > 0.03)[0])
    ch = verb_channel(rep, post, z=z)
    assert np.allclose(ch, mass_channel(rep, post[left + 4 :]))  # the reach's decision
    assert ch[KINDS.index("down")] == 0.0
    # a hand that never leaves (the project's "stop") is taken from its first decision
    assert np.allclose(verb_channel(rep, post, z=np.zeros((40, 2))), verb_channel(rep, post))
    with pytest.raises(ValueError, match="z must be of shape"):
        verb_channel(rep, post, z=z[:5])


def test_a_family_decides_as_one_model():
    """Three points of one object at 0.3 each: the family is above 0.7, no member is."""
    rep = SimpleNamespace(
        action=("reach", "point", "point", "point", "stop", "down"),
        labels=("cup/reach", "cup/point@0.20", "cup/point@0.40", "cup/point@0.60", "stop", "down"),
    )
    post = np.zeros((20, 6))
    post[:6] = [0.4, 0.1, 0.1, 0.1, 0.2, 0.1]
    post[6:] = [0.05, 0.3, 0.3, 0.3, 0.05, 0.0]
    assert np.allclose(verb_channel(rep, post), mass_channel(rep, post[10:]))
    alone = SimpleNamespace(action=rep.action)  # one model a family: never decides
    assert np.allclose(verb_channel(alone, post), mass_channel(rep, post))


def test_words_said_only_together_are_one_unit():
    from mirrorsim.robot.verbs import score_verbs, word_units

    utt = ["i pick up the cup", "pick up the box", "take the cup", "hold still", "hold still now"]
    assert word_units(utt) == [
        ["i", "pick up", "the", "cup"],
        ["pick up", "the", "box"],
        ["take", "the", "cup"],
        ["hold still"],
        ["hold still", "now"],
    ]
    # "up" said alone once: the evidence no longer joins it to "pick"
    assert word_units([*utt, "up"])[0] == ["i", "pick", "up", "the", "cup"]
    assert word_units(["the red", "the blue"]) == [["the", "red"], ["the", "blue"]]
    m = {"pick up": {"kinds": ["down"], "sequence": [[], ["down"]]}}
    vw = {v: (v,) for v in VERBS} | {"take": ("take", "pick up")}
    assert score_verbs(m, vw)["take"]["words"] == {"pick up": m["pick up"]}  # take's unit
    assert not score_verbs(m, vw)["take"]["right"]  # {down} alone: come's meaning
    point = {"point at": {"kinds": ["point"], "sequence": [["point"], []]}}
    got = score_verbs(point)["point"]  # the project's "point at" is read by its first word
    assert got["word"] == "point at" and got["right"]


def test_one_kind_a_part_the_most_lifted():
    """A push that starts as a reach lifts both early: the meaning keeps the push."""
    rng = np.random.default_rng(5)
    e = np.eye(len(KINDS))
    r, d, p, pt, s_ = (e[KINDS.index(k)] for k in ("reach", "down", "push", "point", "stop"))
    shows = {
        "shove the cup": (0.35 * r + 0.65 * p, p),
        "point at the cup": (pt, pt),
        "stop": (s_, s_),
        "come back": (d, d),
    }
    utt, ch = [], []
    for _ in range(6):
        for words, (early, late) in shows.items():
            utt.append(words)
            ch.append(np.r_[early, late] * 0.9 + 0.1 * rng.dirichlet(np.ones(2 * len(KINDS))))
    m = ground_verbs(utt, ch)
    assert m["shove"]["lifted"][0] == ["push", "reach"]  # both pass the tests early
    assert m["shove"]["sequence"] == [["push"], ["push"]] and verb_right("push", m["shove"])
    both = ground_verbs(utt, ch, one_per_part=False)["shove"]
    assert both["kinds"] == ["push", "reach"] and not verb_right("push", both)
