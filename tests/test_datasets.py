"""`mirrorsim data`: the registry, fetching with pooch from a local mirror, verification."""

from __future__ import annotations

import hashlib
import sys

import pytest

from mirrorsim.datasets import REGISTRY, DataUnavailable, data_home, fetch, is_complete
from mirrorsim.datasets import shared_data as find


@pytest.fixture
def cache(tmp_path, monkeypatch):
    """A fresh cache folder, and no project copy to fall back on."""
    home = tmp_path / "cache"
    monkeypatch.setenv("MIRRORSIM_DATA", str(home))
    monkeypatch.delenv("MIRRORSIM_DATA_MIRROR", raising=False)
    return home


def _run(monkeypatch, argv):
    from mirrorsim.cli import main

    monkeypatch.setattr(sys, "argv", ["mirrorsim", *argv])
    try:
        main()
    except SystemExit as exc:
        return exc.code
    return 0


def test_registry_is_complete():
    for name, ds in REGISTRY.items():
        assert ds.name == name and ds.licence and ds.cite and ds.source
        assert ds.files and all(len(f.sha256) == 64 for f in ds.files)
        assert ds.marker in {f.name for f in ds.files}
        assert ds.fetchable or ds.note


def test_registry_hashes_are_the_project_copies(shared_data):
    for name in REGISTRY:
        if (shared_data / name).is_dir():
            assert is_complete(name, shared_data / name), name


@pytest.mark.parametrize("name", ["musk1", "gre3d3"])
def test_fetch_from_a_file_mirror_verifies(cache, shared_data, name):
    folder = fetch(name, mirror=(shared_data).as_uri())
    assert folder == data_home() / name
    for f in REGISTRY[name].files:
        got = hashlib.sha256((folder / f.name).read_bytes()).hexdigest()
        assert got == f.sha256
    assert is_complete(name, folder)
    again = fetch(name, mirror="file:///nowhere")  # verified files are not fetched again
    assert again == folder


def test_fetch_normalises_line_ends_then_verifies(cache, shared_data, tmp_path):
    mirror = tmp_path / "mirror" / "gre3d3"
    mirror.mkdir(parents=True)
    for f in REGISTRY["gre3d3"].files:  # a source with old Mac line ends, as the original
        data = (shared_data / "gre3d3" / f.name).read_bytes()
        (mirror / f.name).write_bytes(data.replace(b"\n", b"\r"))
    folder = fetch("gre3d3", mirror=(tmp_path / "mirror").as_uri())
    assert is_complete("gre3d3", folder)


def test_a_wrong_hash_is_refused_and_removed(cache, shared_data, tmp_path):
    mirror = tmp_path / "mirror" / "musk1"
    mirror.mkdir(parents=True)
    for f in REGISTRY["musk1"].files:
        (mirror / f.name).write_bytes((shared_data / "musk1" / f.name).read_bytes())
    (mirror / "musk1.names").write_bytes(b"tampered\n")
    with pytest.raises(DataUnavailable, match="musk1.names .* has SHA-256 .* expected"):
        fetch("musk1", mirror=(tmp_path / "mirror").as_uri())
    assert not (cache / "musk1" / "musk1.names").exists()
    assert not list((cache / "musk1").glob("*.part"))


def test_missing_file_and_unfetchable(cache, tmp_path):
    with pytest.raises(DataUnavailable, match="failed"):
        fetch("musk1", mirror=(tmp_path / "empty").as_uri())
    with pytest.raises(DataUnavailable, match="cannot be fetched"):
        fetch("kinect-card")
    with pytest.raises(DataUnavailable, match="unknown data set"):
        fetch("mnist")


def test_fetched_data_is_found_by_the_experiments(cache, shared_data, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr("mirrorsim.datasets.__file__", str(tmp_path / "x.py"))
    with pytest.raises(DataUnavailable, match="mirrorsim data fetch gre3d3"):
        find("gre3d3", "descriptions.xml")
    fetch("gre3d3", mirror=shared_data.as_uri())
    assert find("gre3d3", "descriptions.xml") == cache / "gre3d3"


def test_cli(cache, shared_data, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr("mirrorsim.datasets.__file__", str(tmp_path / "x.py"))
    assert _run(monkeypatch, ["data", "path", "musk1"]) == 2
    assert "mirrorsim data fetch musk1" in " ".join(capsys.readouterr().err.split())
    assert _run(monkeypatch, ["data", "fetch", "musk1", "--mirror", shared_data.as_uri()]) == 0
    assert _run(monkeypatch, ["data", "path", "musk1"]) == 0
    assert capsys.readouterr().out.strip().endswith(str(cache / "musk1"))
    assert _run(monkeypatch, ["data", "list"]) == 0
    out = capsys.readouterr().out
    assert "musk1: " + str(cache / "musk1") in out and "licence" in out
    assert _run(monkeypatch, ["data", "fetch", "nope"]) == 2
    assert _run(monkeypatch, ["data", "fetch", "kinect-card"]) == 2
