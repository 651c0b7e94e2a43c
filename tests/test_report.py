"""The demo report lists every experiment with its comparisons and figures."""

from __future__ import annotations

from mirrorsim import experiments
from mirrorsim.experiments.base import Comparison, ExperimentResult, write_result
from mirrorsim.report import write_report


def test_report_and_result_json(tmp_path):
    png = tmp_path / "exp" / "fig.png"
    png.parent.mkdir()
    png.write_bytes(b"\x89PNG")
    r = ExperimentResult(
        name="exp",
        title="An experiment",
        thesis="Fig. 0.0",
        summary="What it shows.",
        figures={"curve": [1.0, 2.0]},
        comparisons=[Comparison("error", 0.5, thesis=0.01, goal="<= 1", met=True)],
        plots=[png],
        seconds=1.0,
    )
    path = write_result(r, tmp_path / "exp")
    assert path.exists() and '"curve"' in path.read_text()
    md, html = write_report([r], {"broken": "ValueError: x"}, tmp_path, 2.0)
    text = md.read_text()
    assert "An experiment" in text and "| error | 0.5 | 0.01 | <= 1 | yes |" in text
    assert "exp/fig.png" in text and "broken" in text
    assert '<img src="exp/fig.png"' in html.read_text()


def test_every_experiment_module_follows_the_contract():
    for name in experiments.available():
        mod = experiments.load(name)
        assert mod.NAME == name, f"{mod.__name__}.NAME is {mod.NAME!r}, its file says {name!r}"
        for attr in ("TITLE", "THESIS", "CHAPTER", "main"):
            assert hasattr(mod, attr), f"experiment {name} lacks {attr}"


def test_report_lists_skipped_experiments(tmp_path):
    md, html = write_report(
        [], {}, tmp_path, 1.0, skipped={"gre3d3": "the gre3d3 data set was not found"}
    )
    assert "skipped" in md.read_text() and "gre3d3 data set was not found" in html.read_text()


def test_shared_data_is_found_from_the_project_and_missing_is_clear(tmp_path, monkeypatch):
    import pytest

    from mirrorsim.datasets import DataUnavailable, shared_data

    monkeypatch.setenv("MIRRORSIM_SHARED_DATA", str(tmp_path))
    (tmp_path / "musk1").mkdir()
    assert shared_data("musk1") == tmp_path / "musk1"
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr("mirrorsim.datasets.__file__", str(tmp_path / "x.py"))
    with pytest.raises(DataUnavailable, match="MIRRORSIM_SHARED_DATA"):
        shared_data("no-such-set")
