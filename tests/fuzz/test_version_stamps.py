"""Every JSON file a command writes carries ``mirrorsim_version`` first (issue 10, part 5).

The outputs of a few commands are walked whole (every ``*.json`` under the folder each writes),
including the teacher styles' ``truth.json``: the styles import nothing from mirrorsim, so
their caller (:class:`mirrorsim.language.evaluation.Style`, used by ``mirrorsim experiment
teacher-transfer``) stamps the file through the shared writer. JSON Lines files (corpora,
test items) are records, one a line, and carry no stamp.
"""

from __future__ import annotations

import json
import pickle
from pathlib import Path

import pytest

from mirrorsim import __version__


def _json_files(root: Path) -> list[Path]:
    files = sorted(root.rglob("*.json"))
    assert files, f"no JSON file under {root}"
    return files


def _assert_stamped(root: Path) -> int:
    files = _json_files(root)
    for path in files:
        doc = json.loads(path.read_text())
        assert isinstance(doc, dict), path
        assert next(iter(doc)) == "mirrorsim_version", path
        assert doc["mirrorsim_version"] == __version__, path
    return len(files)


def test_every_json_of_a_sweep_and_a_batch_is_stamped(cli, valid, tmp_path, monkeypatch):
    monkeypatch.syspath_prepend(str(Path(__file__).parent))  # a user's own experiment module
    sweep = tmp_path / "sweep"
    res = cli(["sweep", "fuzz_tiny_experiment", "--seeds", "0:2", "--set", "size=1,3"]
              + ["--serial", "--out", str(sweep)])  # fmt: skip
    assert res.code == 0 and res.crash is None, res
    # sweep.json, tasks/KEY.json and each task's experiment result tasks/KEY/fuzz-tiny.json
    assert _assert_stamped(sweep) == 1 + 2 * 4
    obs = tmp_path / "obs"
    obs.mkdir()
    (obs / "good.csv").write_bytes(valid["obs"].read_bytes())
    (obs / "bad.csv").write_bytes(b"t,x\n0,not a number\n")
    batch = tmp_path / "batch"
    res = cli(["recognize", "--batch", str(obs), "--scene", str(valid["scene"])]
              + ["--out", str(batch), "--serial", "--particles", "30"])  # fmt: skip
    assert res.code == 2 and res.crash is None, res  # the bad recording set aside
    names = {p.name for p in _json_files(batch)}
    assert {"good.json", "errors.json"} <= names
    _assert_stamped(batch)


def test_every_json_of_learning_commands_is_stamped(cli, valid, tmp_path):
    out = tmp_path / "learn"
    out.mkdir()
    runs = [
        ["learn", "object", "--data", str(valid["trials"]), "--dt", "0.01"]
        + ["--out", str(out / "object.json")],
        ["recognize", "--scene", str(valid["scene"]), "--observations", str(valid["obs"])]
        + ["--particles", "30", "--out", str(out / "result.json")],
        ["repertoire", "learn", "--demos", str(valid["demos"]), "--no-refine"]
        + ["--out", str(out / "repertoire.json")],
        ["ground", "corpus", "--out", str(out / "corpus"), "--size", "6"],
    ]
    for argv in runs:
        res = cli(argv)
        assert res.code == 0 and res.crash is None, (argv, res)
    assert _assert_stamped(out) >= 4


@pytest.mark.parametrize("style", ["formal_edge", "casual_hand"])
def test_the_teacher_styles_truth_is_stamped_by_their_caller(style, tmp_path):
    from mirrorsim.language import teachers
    from mirrorsim.language.evaluation import Style

    module = teachers.load(style)
    st = Style.from_module(module, development=True)
    # the experiment sends styles to worker processes: the stamping wrapper must pickle
    st = pickle.loads(pickle.dumps(st))
    paths = st.write_corpus(tmp_path / "train", n=4, seed=0)
    assert Path(paths["truth"]).name == "truth.json"
    _assert_stamped(tmp_path)
    truth = json.loads(Path(paths["truth"]).read_text())
    assert truth["style"] == module.NAME and "meanings" in truth  # the style's own keys kept
