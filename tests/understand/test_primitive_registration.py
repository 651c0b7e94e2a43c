"""Session 6 of issue 9: recordings registered in time, the learned fade of the start offset
and the deviation's diffusion along the phase (``primitive_learning``), and their file fields."""

from __future__ import annotations

import json

import numpy as np
import pytest
from numpy.testing import assert_allclose

from mirrorsim.io import InputError
from mirrorsim.understand import learned as L
from mirrorsim.understand import primitive_learning as PL

P = 50


def _two_part(rng, split):
    """A reach to A, a hold, a carry to B, the hold starting at ``split`` of the recording."""
    u = np.linspace(0.0, 1.0, P)
    A, B = np.array([0.3, 0.0]), np.array([0.3, 0.4])
    z = np.empty((P, 2))
    a = np.clip(u / split, 0, 1)
    b = np.clip((u - split - 0.1) / (0.9 - split), 0, 1)
    mj = lambda s: 10 * s**3 - 15 * s**4 + 6 * s**5  # noqa: E731
    z[:] = mj(a)[:, None] * A
    z += mj(b)[:, None] * (B - A)
    return z + 0.001 * rng.standard_normal((P, 2))


def test_registration_sharpens_the_mean_of_recordings_timed_differently():
    rng = np.random.default_rng(3)
    paths = np.stack([_two_part(rng, s) for s in rng.uniform(0.3, 0.6, 12)])
    plain = paths.mean(axis=0)
    mean, phase = PL.register_paths(paths, plain)
    assert phase.shape == (12, P)
    assert np.all(np.diff(phase, axis=1) >= 0)
    assert_allclose(phase[:, [0, -1]], np.tile([0.0, 1.0], (12, 1)), atol=1e-12)
    # each recording read at its phases lies close to the registered mean, far closer than
    # to the mean in normalised time (which smears the hold over the reach and the carry)
    warped = PL._warped(paths, phase)
    rms_reg = float(np.sqrt(np.mean((warped - mean) ** 2)))
    rms_plain = float(np.sqrt(np.mean((paths - plain) ** 2)))
    assert rms_reg < 0.35 * rms_plain, (rms_reg, rms_plain)


def test_fade_profile_recovers_how_the_start_offset_gives_way():
    rng = np.random.default_rng(4)
    s = np.linspace(0.0, 1.0, P)
    b = np.clip((s - 0.1) / 0.3, 0, 1)  # gone by 40 % of the phase (a grasp at the item)
    d = 0.1 * rng.standard_normal((20, 1, 3))
    f = 0.01 * rng.standard_normal((20, 1, 3))
    e = (1 - b)[None, :, None] * d + b[None, :, None] * f
    e += 0.002 * rng.standard_normal(e.shape)
    got = PL.fade_profile(e, np.zeros(P))
    assert np.all(np.diff(got) >= 0) and got[0] == 0.0 and got[-1] == 1.0
    assert_allclose(got, b, atol=0.05)
    # start and goal offsets that hardly differ: the fallback
    same = np.broadcast_to(d, (20, P, 3)) * 0.001
    assert_allclose(PL.fade_profile(same, s), s, atol=0)


def test_phase_profile_follows_the_innovations_and_shrinks_empty_bins():
    rng = np.random.default_rng(5)
    phase = rng.uniform(0.0, 0.8, 20000)
    var = np.where(phase < 0.4, 1.0, 4.0)
    sq = var * rng.chisquare(1, phase.size)
    pooled = float(np.mean(sq))
    prof = PL.phase_profile(phase, sq, pooled, P)
    grid = np.linspace(0, 1, P)
    assert_allclose(prof[(grid > 0.05) & (grid < 0.3)], np.sqrt(1.0 / pooled), rtol=0.1)
    assert_allclose(prof[(grid > 0.5) & (grid < 0.75)], np.sqrt(4.0 / pooled), rtol=0.1)
    assert_allclose(prof[grid > 0.95], 1.0, atol=1e-12)  # no frames there: the pooled value


def _reaches(rng, n=8):
    out = {}
    for lab, goal in (("cup/reach", (0.3, 0.4)), ("pen/reach", (-0.3, 0.4))):
        rs = []
        for _ in range(n):
            T = int(rng.integers(25, 35))
            s = np.linspace(0, 1, T)
            b = 10 * s**3 - 15 * s**4 + 6 * s**5
            st = 0.03 * rng.standard_normal(2)
            g = np.asarray(goal) + 0.01 * rng.standard_normal(2)
            z = st + b[:, None] * (g - st) + 0.002 * rng.standard_normal((T, 2))
            rs.append((0.05 * np.arange(T), z))
        out[lab] = rs
    return out


@pytest.fixture(scope="module")
def learned():
    trial, label, t, z = [], [], [], []
    for k, (lab, (tt, zz)) in enumerate(
        (lab, r) for lab, rs in _reaches(np.random.default_rng(6)).items() for r in rs
    ):
        trial.append(np.full(len(tt), k))
        label += [lab] * len(tt)
        t.append(tt)
        z.append(zz)
    tt = np.concatenate(t)
    demos = L.Demonstrations(
        np.concatenate(trial), np.asarray(label), tt, np.concatenate(z), np.zeros(len(tt), int)
    )
    return L.learn_repertoire(demos, L.LearnConfig(calibrate=False, per_phase=True))


def test_the_new_fields_round_trip_and_bad_ones_are_named(tmp_path, learned):
    import dataclasses

    assert learned.models[0].kind == "primitive" and learned.models[0].q_scale is not None
    assert learned.models[0].progress is None  # the learned fade is off by default
    recs = _reaches(np.random.default_rng(6))["cup/reach"]
    faded = PL.fit_component_model(
        "cup/reach", recs, "primitive", 1, np.random.default_rng(0), fade=True, per_phase=True
    )
    assert faded.progress.shape == (1, P)
    learned = dataclasses.replace(
        learned, models=(faded, *learned.models[1:]), temperature=2.0, temperature_early=8.0
    )
    back = L.read_learned(L.save_repertoire(tmp_path / "R.json", learned))
    for a, b in zip(back.models, learned.models, strict=True):
        assert_allclose(a.q_scale, b.q_scale, atol=1e-4)
        if b.progress is not None:
            assert_allclose(a.progress, b.progress, atol=1e-4)
    assert (back.temperature, back.temperature_early) == (2.0, 8.0)
    rep = L.to_repertoire(back)
    assert rep.temperature_early == 8.0
    d = json.loads(json.dumps(learned.to_dict()))
    d["models"][0]["deviation"]["q_scale"] = [0.0, 1.0]
    with pytest.raises(InputError) as err:
        L.learned_from_dict(d, "R.json")
    assert err.value.field == "models[0].deviation.q_scale"
    d = json.loads(json.dumps(learned.to_dict()))
    d["models"][0]["components"][0]["progress"] = [0.0, 1.0]
    with pytest.raises(InputError) as err:
        L.learned_from_dict(d, "R.json")
    assert err.value.field == "models[0].components[0].progress"
    # a file without them (before session 6) loads, with the path-length fade
    d = json.loads(json.dumps(learned.to_dict()))
    for m in d["models"]:
        m["deviation"].pop("q_scale", None)
        for c in m["components"]:
            c.pop("progress", None)
    old = L.learned_from_dict(d, "R.json")
    assert old.models[0].q_scale is None and old.models[0].progress is None
    rep = L.to_repertoire(old)
    assert rep.q_scale is None  # constant diffusion, the step as before


def test_a_temperature_schedule_is_recovered_and_the_filter_follows_it():
    from mirrorsim.understand import calibration as CAL

    # exact Bayes evidence (Gaussian frames, 3 labels: calibrated), made 6 times too
    # sure up to 10 frames, falling to 1 at 100 frames: the schedule finds the early excess
    rng = np.random.default_rng(7)
    mu = 0.15 * np.eye(3)
    n = np.arange(1, 121)
    evs, truth = [], []
    for _ in range(300):
        y = int(rng.integers(3))
        x = mu[y] + rng.standard_normal((120, 3))
        ll = -0.5 * np.sum((x[:, None, :] - mu[None]) ** 2, axis=2)
        evs.append(np.cumsum(ll, axis=0) * CAL.scheduled_temperature(n, 1.0, 6.0)[:, None])
        truth.append(y)
    late, early, scores = CAL.fit_temperature_schedule(evs, np.asarray(truth))
    best_constant = min(v for (a, b), v in scores.items() if a == b)
    assert scores[(late, early)] < best_constant
    assert early > 3.0 and 0.6 < late < 1.6, (late, early)
    assert_allclose(
        CAL.scheduled_temperature([1, 10, 31.6227766, 100, 500], 2.0, 8.0),
        [8.0, 8.0, 4.0, 2.0, 2.0],
        rtol=1e-6,
    )


def test_the_filter_tempers_by_the_schedule(learned):
    """The posterior after ``k`` frames is the evidence tempered by ``tau(k)``."""
    from mirrorsim.understand import calibration as CAL
    from mirrorsim.understand import primitives as PR

    rep = L.to_repertoire(learned)._replace(temperature=1.5, temperature_early=6.0)
    t, z = _reaches(np.random.default_rng(9), n=1)["pen/reach"][0]
    z = np.concatenate([z, np.repeat(z[-1:], 100, axis=0)])  # held there: 100+ frames
    t = 0.05 * np.arange(len(z))
    cfg = PR.PrimitiveConfig(n_particles=100)
    ev = PR.label_log_evidence(rep, z, t, cfg, rng=np.random.default_rng(3))
    post, *_ = PR.run_primitive_filter(rep, z, t, cfg, rng=np.random.default_rng(3))
    tau = CAL.scheduled_temperature(np.arange(1, len(z) + 1), 1.5, 6.0)
    a = ev / tau[:, None] + np.log(rep.prior)[None]
    want = np.exp(a - a.max(axis=1, keepdims=True))
    assert_allclose(post, want / want.sum(axis=1, keepdims=True), atol=1e-9)
    assert tau[0] == pytest.approx(6.0) and tau[-1] == pytest.approx(1.5)
