"""Cross-validation folds on the studies' executor: the same results here and on a cluster."""

from __future__ import annotations

import json
import sys

import numpy as np
import pytest

from mirrorsim.language.cross_validation import cross_validate, fold_indices
from mirrorsim.studies.executor import map_tasks, task_key


def _scaled_sum(shared, k):
    """A task reading shared data (module level so that the workers import it)."""
    return float(k * np.sum(shared))


def test_task_key_is_stable_and_distinct():
    assert task_key("a", 1, [2, 3]) == task_key("a", 1, [2, 3])
    assert task_key("a", 1, [2, 3]) != task_key("a", 1, [2, 4])
    assert task_key("a", 1) != task_key("b", 1)


@pytest.fixture(scope="module")
def corpus(tmp_path_factory):
    """A small corpus of the project's teacher (features, no images: quick to learn)."""
    from mirrorsim.language.corpus import read_corpus
    from mirrorsim.language.teacher import TeacherParams, write_lesson

    root = tmp_path_factory.mktemp("cv")
    paths = write_lesson(root, np.random.default_rng(4), TeacherParams(n_samples=72), images=False)
    return paths["corpus"], read_corpus(paths["corpus"])


def test_fold_indices_partition_and_speakers():
    class S:
        def __init__(self, speaker):
            self.speaker = speaker

    rng = np.random.default_rng(0)
    samples = [S(f"p{i % 6}") for i in range(30)]
    folds, split = fold_indices(samples, 3, rng)
    assert split == "speaker"
    tests = sorted(i for _, test in folds for i in test)
    assert tests == list(range(30))  # every sample held out exactly once
    for train, test in folds:
        assert not {samples[i].speaker for i in train} & {samples[i].speaker for i in test}
    folds, split = fold_indices([S(None)] * 10, 4, rng)
    assert split == "random" and sorted(len(t) for _, t in folds) == [2, 2, 3, 3]
    with pytest.raises(ValueError, match="folds"):
        fold_indices([S(None)] * 3, 4, rng)


def test_cluster_folds_equal_serial(corpus, monkeypatch):
    """The folds of `ground learn --folds` on a 2-worker LocalCluster give what they give here."""
    from mirrorsim.language.lexicon import LearnParams

    monkeypatch.setenv("MIRRORSIM_PROGRESS", "0")
    _, data = corpus
    rng = lambda: np.random.default_rng(2)  # noqa: E731
    here = cross_validate(data.samples, 3, LearnParams(), rng())
    there = cross_validate(data.samples, 3, LearnParams(), rng(), workers=2)

    def strip(cv):
        return [{k: v for k, v in f.items() if k != "seconds"} for f in cv.folds]

    assert strip(here) == strip(there)
    assert here.target_source == there.target_source
    assert sum(f["scored"] for f in here.folds) == len(data.samples)
    s = here.summary()
    assert 0.0 <= s["ci95"][0] <= s["mean_accuracy"] <= s["ci95"][1] <= 1.5
    # the shared data reaches the workers once and the order of results is the items' order
    got = map_tasks(_scaled_sum, [(k,) for k in range(5)], "t", shared=(np.ones(4),), workers=2)
    assert got == [4.0 * k for k in range(5)]


def _cli(monkeypatch, argv):
    from mirrorsim.cli import main

    monkeypatch.setattr(sys, "argv", ["mirrorsim", *argv])
    try:
        main()
    except SystemExit as exc:
        return exc.code
    return 0


def test_ground_learn_folds_cli(corpus, tmp_path, monkeypatch, capsys):
    path, data = corpus
    out = tmp_path / "lex.json"
    assert _cli(monkeypatch, ["ground", "learn", str(path), "--out", str(out), "--folds", "3"]) == 0
    doc = json.loads((tmp_path / "lex.cv.json").read_text())
    assert doc["n_folds"] == 3 and doc["scored"] == len(data.samples)
    assert "cross-validation (3 folds" in capsys.readouterr().out
    for argv, field in (
        (["--folds", "1"], "--folds"),
        (["--workers", "2"], "--folds"),
        (["--folds", "3", "--workers", "0"], "--workers"),
        (["--folds", str(len(data.samples) + 1)], "--folds"),
    ):
        bad = tmp_path / "bad.json"
        code = _cli(monkeypatch, ["ground", "learn", str(path), "--out", str(bad), *argv])
        assert code == 2, argv
        assert field in capsys.readouterr().err
        assert not bad.exists()  # refused before anything is written


def test_experiment_cluster_options_checked(tmp_path, monkeypatch, capsys):
    argv = ["experiment", "recognition", "--quick", "--out", str(tmp_path), "--workers", "2"]
    assert _cli(monkeypatch, argv) == 2
    assert "gre3d3" in capsys.readouterr().err  # names the experiments that take it
    argv = ["experiment", "gre3d3", "--quick", "--out", str(tmp_path), "--workers", "0"]
    assert _cli(monkeypatch, argv) == 2
    assert not any(tmp_path.iterdir())
