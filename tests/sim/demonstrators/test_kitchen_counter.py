"""The held-out ``kitchen_counter`` demonstrator style (issue 9): format, seeds, speeds, gaps."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose

from mirrorsim.sim import demonstrators
from mirrorsim.sim.demonstrators import kitchen_counter as kc

N_PER = 3  # recordings a label in the file tests (33 recordings, well under a second each)


def _read(path: Path) -> tuple[list[str], dict[int, dict]]:
    with path.open(newline="") as fh:
        rows = list(csv.reader(fh))
    trials: dict[int, dict] = {}
    order = []
    for line, row in enumerate(rows[1:], start=2):
        assert len(row) == 6, f"line {line}: {row}"
        trial = int(row[0])
        if trial not in trials:
            order.append(trial)
            trials[trial] = {"label": row[1], "t": [], "p": []}
        else:
            assert order[-1] == trial, f"line {line}: rows of trial {trial} not contiguous"
            assert trials[trial]["label"] == row[1], f"line {line}: label changes within a trial"
        trials[trial]["t"].append(float(row[2]))
        cells = row[3:]
        if any(c == "" for c in cells):
            assert all(c == "" for c in cells), f"line {line}: partly empty frame {cells}"
            trials[trial]["p"].append([np.nan] * 3)
        else:
            trials[trial]["p"].append([float(c) for c in cells])
    for rec in trials.values():
        rec["t"] = np.asarray(rec["t"])
        rec["p"] = np.asarray(rec["p"])
    return rows[0], trials


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("kitchen")
    a = kc.write_recordings(d / "a.csv", n_per_label=N_PER, seed=0)
    b = kc.write_recordings(d / "b.csv", n_per_label=N_PER, seed=0)
    c = kc.write_recordings(d / "sub" / "c.csv", n_per_label=N_PER, seed=1)
    return a, b, c


def test_interface_and_registry():
    assert demonstrators.HELD_OUT == kc.NAME == "kitchen_counter"
    assert demonstrators.HELD_OUT not in demonstrators.STYLES
    assert demonstrators.load(demonstrators.HELD_OUT) is kc
    assert kc.DIM == 3
    assert 8 <= len(kc.LABELS) <= 12 and len(set(kc.LABELS)) == len(kc.LABELS)
    assert isinstance(kc.DESCRIPTION, str) and kc.DESCRIPTION
    with pytest.raises(ValueError, match="kitchen_counter"):
        demonstrators.load("no-such-style")


def test_format_every_label_and_times(files):
    a, _, _ = files
    header, trials = _read(a)
    assert header == ["trial", "label", "t", "x", "y", "z"]
    assert sorted(trials) == list(range(1, N_PER * len(kc.LABELS) + 1))
    labels = [r["label"] for r in trials.values()]
    for lab in kc.LABELS:
        assert labels.count(lab) == N_PER, lab
    for k, rec in trials.items():
        t = rec["t"]
        assert t[0] == 0.0, k
        assert np.all(np.diff(t) > 0.0), f"trial {k}: time not increasing"
        dt = np.diff(t)
        # 15 Hz nominal: steps between one frame (about 0.065 s) and a few lost frames
        assert 0.05 < np.median(dt) < 0.08, (k, np.median(dt))
        assert np.all(np.isfinite(rec["p"][[0, 1, -2, -1]])), f"trial {k}: ends not seen"
        assert np.all(np.abs(rec["p"][np.isfinite(rec["p"])]) < 1.5), k


def test_missing_cells_and_uneven_steps(files):
    _, trials = _read(files[0])
    hidden = np.concatenate([np.isnan(r["p"][:, 0]) for r in trials.values()])
    assert 0.01 < hidden.mean() < 0.15, hidden.mean()
    steps = np.concatenate([np.diff(r["t"]) for r in trials.values()])
    assert steps.max() > 1.6 * np.median(steps)  # lost frames leave longer steps
    assert np.std(steps) > 0.001  # jittered frame times


def test_same_seed_same_file_other_seed_other_recordings(files):
    a, b, c = files
    assert a.read_bytes() == b.read_bytes()
    assert a.read_bytes() != c.read_bytes()
    _, ta = _read(a)
    _, tc = _read(c)
    assert {r["label"] for r in ta.values()} == {r["label"] for r in tc.values()} == set(kc.LABELS)


def test_the_world_is_fixed_across_seeds():
    """Reaches of two different people end near the same fixed place (the kettle)."""
    ends = []
    for seed in (0, 1):
        rng = np.random.default_rng(seed)
        person = kc.draw_person(rng)
        e = [kc.simulate_trial("reach-kettle", person, rng).hand[-1] for _ in range(8)]
        ends.append(np.median(e, axis=0))
    assert_allclose(ends[0], kc.PLACES["kettle"], atol=0.03)
    assert_allclose(ends[1], kc.PLACES["kettle"], atol=0.03)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_speeds_plausible(seed):
    rng = np.random.default_rng(seed)
    person = kc.draw_person(rng)
    for lab in kc.LABELS:
        peaks = []
        for _ in range(4):
            tr = kc.simulate_trial(lab, person, rng)
            assert np.all(np.diff(tr.t_true) > 0)
            v = np.linalg.norm(np.gradient(tr.hand, tr.t_true, axis=0), axis=1)
            peaks.append(v.max())
        # hands at a counter: tenths of a metre a second, never sprinting (< 3 m/s)
        assert 0.1 < np.median(peaks) < 2.5, (lab, peaks)
        assert max(peaks) < 3.0, (lab, peaks)


def test_kinematics_round_trip():
    rng = np.random.default_rng(3)
    person = kc.draw_person(rng)
    places = np.array(list(kc.PLACES.values()))
    assert_allclose(
        kc.forward_kinematics(kc.inverse_kinematics(places, person), person), places, atol=1e-9
    )


@pytest.mark.parametrize(
    ("first", "pair"),
    [
        ("oil", (("oil-to-pan", "pan"), ("oil-to-bowl", "bowl"))),
        ("plate", (("plate-to-rack", "rack"), ("plate-to-sink", "sink"))),
    ],
)
def test_pairs_share_their_first_half(first, pair):
    """Both carries of a pair pass the same item (unless cut mid-way), then part."""
    rng = np.random.default_rng(4)
    person = kc.draw_person(rng)
    ends = {}
    for lab, end in pair:
        ends[lab] = []
        for _ in range(5):
            tr = kc.simulate_trial(lab, person, rng)
            if tr.info["midway"] == 0.0:
                d_first = np.linalg.norm(tr.hand - np.asarray(kc.PLACES[first]), axis=1).min()
                assert d_first < 0.06, (lab, d_first)
            d_end = np.linalg.norm(tr.hand[-1, :2] - np.asarray(kc.PLACES[end][:2]))
            assert d_end < 0.08, (lab, d_end)
            ends[lab].append(tr.hand[-1])
    (a, ea), (b, eb) = ends.items()
    assert np.linalg.norm(np.mean(ea, axis=0) - np.mean(eb, axis=0)) > 0.15, (a, b)


def test_bad_arguments():
    with pytest.raises(ValueError, match="unknown label"):
        kc.simulate_trial("juggle", kc.draw_person(np.random.default_rng(0)), None)
    with pytest.raises(ValueError, match="n_per_label"):
        kc.write_recordings("unused.csv", n_per_label=0)
