"""Validated readers name the file, line and field; writers are atomic."""

from __future__ import annotations

import json

import numpy as np
import pytest

import mirrorsim
from mirrorsim.io import InputError, atomic_write, atomic_write_json, read_csv_table, read_json


def test_read_csv_table_reads_numbers_and_text(tmp_path):
    p = tmp_path / "a.csv"
    p.write_text("trial,label,t,x\n1,reach,0.0,1.5\n1,reach,0.04,2\n\n2,stop,0,3\n")
    table = read_csv_table(p, ["trial", "t", "x"], optional=["label", "z"], text=["label"])
    assert len(table) == 3
    np.testing.assert_array_equal(table["x"], [1.5, 2.0, 3.0])
    assert list(table["label"]) == ["reach", "reach", "stop"]
    np.testing.assert_array_equal(table.lines, [2, 3, 5])
    assert "z" not in table.columns


@pytest.mark.parametrize(
    ("text", "line", "field", "fragment"),
    [
        ("t,y\n0,1\n", 1, None, "missing column(s) x"),
        ("t,x\n0,1\n0.1,nan\n", 3, "x", "finite number"),
        ("t,x\n0,1\n0.1,abc\n", 3, "x", "expected a number"),
        ("t,x\n0,1\n0.1\n", 3, None, "expected 2 fields"),
        ("t,x\n", 2, None, "no data rows"),
        ("", 1, None, "empty"),
    ],
)
def test_read_csv_table_errors_name_line_and_field(tmp_path, text, line, field, fragment):
    p = tmp_path / "bad.csv"
    p.write_text(text)
    with pytest.raises(InputError) as info:
        read_csv_table(p, ["t", "x"])
    err = info.value
    assert err.line == line and err.field == field and err.path == str(p)
    assert fragment in str(err) and str(p) in str(err)


def test_read_json_reports_line(tmp_path):
    p = tmp_path / "s.json"
    p.write_text('{\n  "a": 1,\n  "b": \n}\n')
    with pytest.raises(InputError) as info:
        read_json(p)
    assert info.value.line == 4
    with pytest.raises(InputError, match="file not found"):
        read_json(tmp_path / "missing.json")


def test_atomic_write_leaves_old_file_on_failure(tmp_path):
    p = tmp_path / "model.json"
    atomic_write_json(p, {"w": np.arange(3), "x": np.float64("nan"), "ok": np.bool_(True)})
    assert json.loads(p.read_text()) == {
        "mirrorsim_version": mirrorsim.__version__,
        "w": [0, 1, 2],
        "x": None,
        "ok": True,
    }
    with pytest.raises(RuntimeError):
        with atomic_write(p) as fh:
            fh.write("half")
            raise RuntimeError("crash mid-write")
    assert json.loads(p.read_text())["w"] == [0, 1, 2]
    assert [f.name for f in tmp_path.iterdir()] == ["model.json"]


def test_atomic_write_json_stamps_the_version_first_and_only_on_objects(tmp_path):
    p = tmp_path / "doc.json"
    atomic_write_json(p, {"a": 1, "mirrorsim_version": "0.0.1-old"})
    text = p.read_text()
    assert list(json.loads(text)) == ["mirrorsim_version", "a"]
    assert json.loads(text)["mirrorsim_version"] == mirrorsim.__version__ != "0.0.1-old"
    atomic_write_json(p, [1, 2])  # a list has no top level to carry it
    assert json.loads(p.read_text()) == [1, 2]
