"""The commands added after the first fuzzing round, fed mutated arguments and files (issue 10,
part 4): ``mirrorsim sweep``, ``mirrorsim data list|fetch|path``, ``mirrorsim serve``'s
arguments, ``recognize --batch`` and ``robot run``.

Whatever the arguments, a command must succeed or fail with exit 2 naming the argument (or
the file), never with a traceback, and leave nothing half-written. Work that would take long
or open a port is replaced at its door by a stub that records that the command got there
(``uvicorn.run``: no server is started, on 127.0.0.1 or anywhere; the robot's babbling):
reaching it with arguments the real work would trip over is a finding too.
"""

from __future__ import annotations

import json
import shutil
import tempfile
from ipaddress import ip_address
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mirrorsim import __version__

FUZZ = settings(
    max_examples=10,
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)

#: Integers where argument checks go wrong: negative, zero, huge, beyond 64 bits.
INTS = st.sampled_from([-(2**70), -1, 0, 1, 2, 3, 65535, 65536, 2**31, 2**64 + 1]) | st.integers(
    -5, 5
)
TEXT = st.sampled_from(["", " ", "nan", "inf", "-1", "1e999", "0x10", "é", "a=b", ":", ",", "\t"])
TEXT = TEXT | st.text(max_size=12).filter(lambda s: "\x00" not in s)


class Reached(Exception):  # noqa: N818 - a signal, not an error
    """Raised by a stub where the real work would start: the arguments were accepted."""


def _tree(root: Path) -> list[str]:
    return sorted(str(p.relative_to(root)) for p in root.rglob("*")) if root.exists() else []


def _ok_or_exit_2(res, *names: str) -> None:
    """Exit 0, or exit 2 with a message naming one of ``names`` (an argument or a file)."""
    assert res.crash is None or "Reached" in res.crash, res.crash
    if res.crash is None and res.code != 0:
        assert res.code == 2, res
        text = res.out + res.err
        assert any(n in text for n in names), (names, text)
        assert "Traceback" not in text


def _out_place(kind: str, root: Path) -> Path:
    """Where an output goes: a fresh folder, an existing file, or a path under a file."""
    afile = root / "afile"
    afile.write_text("x")
    return {"fresh": root / "new" / "out", "file": afile, "under-file": afile / "sub"}[kind]


OUT_KINDS = st.sampled_from(["fresh", "fresh", "file", "under-file"])

# ----------------------------------------------------------------------------- sweep


SWEEP_ARGS = {
    "experiment": st.sampled_from(["nope", "fuzz_tiny_experiment.main", "os", "a-b"]) | TEXT,
    "seeds": st.sampled_from(["3:1", "2:2", "0:2:0", "-1:2", "0:1:2:3", "1:2:3"])
    | st.builds(lambda a, b: f"{a}:{b}", INTS, INTS).filter(lambda s: len(s) < 12)
    | TEXT,
    "sets": st.lists(
        st.sampled_from(["size=1,2", "scale=0.5", "label=x,y", "size=x", "nope=1", "size=", "="])
        | st.builds(
            lambda k, v: f"{k}={v}", st.sampled_from(["size", "scale", "label", "quick"]), TEXT
        ),
        min_size=1,
        max_size=2,
    ),
    "out": OUT_KINDS,
    "dask": st.sampled_from(["--workers=0", "--workers=-3", "--scheduler=no such address"]),
}


def _mutated(data, args: dict) -> tuple[str, dict]:
    """One argument (or, one time in four, two) drawn from its strategy; the others valid."""
    names = sorted(args)
    which = {data.draw(st.sampled_from(names))}
    if data.draw(st.integers(0, 3)) == 0:
        which.add(data.draw(st.sampled_from(names)))
    return ", ".join(sorted(which)), {k: data.draw(args[k]) for k in which}


@pytest.fixture
def tiny_experiment(monkeypatch):
    """``fuzz_tiny_experiment`` importable, as a user's own experiment module would be."""
    monkeypatch.syspath_prepend(str(Path(__file__).parent))
    return "fuzz_tiny_experiment"


@FUZZ
@given(data=st.data())
def test_sweep_arguments(cli, tiny_experiment, data):
    which, m = _mutated(data, SWEEP_ARGS)
    with tempfile.TemporaryDirectory() as tmp:
        out = _out_place(m.get("out", "fresh"), Path(tmp))
        before = _tree(Path(tmp))
        argv = ["sweep", m.get("experiment", tiny_experiment)]
        argv += ["--seeds", m.get("seeds", "0:2"), "--out", str(out)]
        argv += [a for s in m.get("sets", ["size=1,2"]) for a in ("--set", s)]
        argv += [m["dask"]] if "dask" in m else ["--serial"]
        res = cli(argv)
        _ok_or_exit_2(res, "EXPERIMENT", "--seeds", "--set", "--out", "--workers", "--scheduler")
        if res.code == 0:
            doc = json.loads((out / "sweep.json").read_text())
            assert doc["mirrorsim_version"] == __version__
        else:
            assert _tree(Path(tmp)) == before, f"a refused sweep ({which}) wrote something"


# ----------------------------------------------------------------------------- data


@pytest.fixture
def mirror(shared_data, tmp_path_factory):
    """A file:// mirror of musk1's small files and gre3d3 (the real copies)."""
    root = tmp_path_factory.mktemp("mirror")
    for name in ("musk1", "gre3d3"):
        shutil.copytree(shared_data / name, root / name)
    return root


@FUZZ
@given(
    command=st.sampled_from(["list", "fetch", "fetch", "path"]),
    name=st.sampled_from(["musk1", "gre3d3", "kinect-card", "MUSK1", "../musk1", "musk1/"]) | TEXT,
    mirror_kind=st.sampled_from(["good", "good", "damaged", "missing", "none", "text"]),
    mirror_text=TEXT,
    cache_kind=st.sampled_from(["fresh", "fresh", "file", "under-file"]),
    cut=st.integers(0, 2000),
)
def test_data_commands(
    cli, mirror, monkeypatch, command, name, mirror_kind, mirror_text, cache_kind, cut
):
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        cache = _out_place(cache_kind, root)
        monkeypatch.setenv("MIRRORSIM_DATA", str(cache))
        monkeypatch.delenv("MIRRORSIM_DATA_MIRROR", raising=False)
        monkeypatch.setenv("MIRRORSIM_SHARED_DATA", str(root / "no-project-copy"))
        if mirror_kind == "damaged":
            damaged = root / "mirror"
            shutil.copytree(mirror, damaged)
            for f in damaged.rglob("*"):
                if f.is_file():
                    data = f.read_bytes()
                    f.write_bytes(data[: cut % max(len(data), 1)] + b"\x00" + data[cut:])
            base = damaged.as_uri()
        else:
            base = {
                "good": mirror.as_uri(),
                "missing": (root / "nowhere").as_uri(),
                "none": None,
                "text": mirror_text,
            }[mirror_kind]
        if mirror_kind == "none":  # no network here: the default sources are not tried
            monkeypatch.setenv("MIRRORSIM_DATA_MIRROR", (root / "nowhere").as_uri())
        argv = ["data", command] + ([] if command == "list" else [name])
        if command == "fetch" and base is not None:
            argv += ["--mirror", base]
        res = cli(argv)
        _ok_or_exit_2(res, "NAME", "--mirror", "MIRRORSIM_DATA")
        if cache.is_dir():  # nothing half-fetched: only complete, verified files
            from mirrorsim.datasets import REGISTRY, is_complete

            for folder in cache.iterdir():
                files = list(folder.iterdir()) if folder.is_dir() else []
                assert not [f for f in files if f.suffix == ".part"], files
                if res.code == 0 and command == "fetch":
                    assert is_complete(folder.name, folder)
                if files and folder.name in REGISTRY:
                    hashes = {f.name: f.sha256 for f in REGISTRY[folder.name].files}
                    from mirrorsim.datasets import _sha256

                    for f in files:
                        assert _sha256(f) == hashes[f.name], f


# ----------------------------------------------------------------------------- serve


SERVE_ARGS = {
    "host": st.sampled_from(["localhost", "::1", "0.0.0.0", "256.0.0.1", "host name"]) | TEXT,
    "port": INTS,
    "workers": INTS,
    "particles": INTS,
    "seed": INTS,
    "files": st.sampled_from(["lexicon+image", "lexicon only", "scene+obs", "swapped", "bad"]),
}


@FUZZ
@given(data=st.data())
def test_serve_arguments_never_start_a_server_elsewhere(cli, valid, monkeypatch, data):
    import uvicorn

    which, m = _mutated(data, SERVE_ARGS)
    calls = []
    monkeypatch.setattr(uvicorn, "run", lambda *a, **k: calls.append(k))
    v = valid
    extra = {
        "none": [],
        "lexicon+image": ["--lexicon", str(v["lexicon"]), "--image", str(v["image"])],
        "lexicon only": ["--lexicon", str(v["lexicon"])],
        "scene+obs": ["--scene", str(v["scene"]), "--observations", str(v["obs"])],
        "swapped": ["--lexicon", str(v["image"]), "--image", str(v["lexicon"])],
        "bad": ["--scene", str(v["obs"]), "--observations", str(v["scene"])],
    }[m.get("files", "none")]
    host = m.get("host", "127.0.0.1")
    argv = ["serve", "--host", host, "--port", str(m.get("port", 8000))]
    argv += ["--workers", str(m.get("workers", 1)), "--particles", str(m.get("particles", 30))]
    argv += ["--seed", str(m.get("seed", 0)), *extra]
    res = cli(argv)
    _ok_or_exit_2(res, "--host", "--port", "--workers", "--particles", "--seed", "--lexicon",
                  "--image", "--scene", "--observations", "scene", "obs", "lexicon")  # fmt: skip
    if res.code == 0:  # the stub was called once, with the address given and nothing else
        assert len(calls) == 1, (which, calls)
        bound = calls[0]["host"]
        assert bound == host if host == "localhost" else ip_address(bound) == ip_address(host)
        assert 0 < calls[0]["port"] < 65536
    else:
        assert calls == [], which


# ----------------------------------------------------------------------------- recognize --batch


BATCH_ARGS = {
    "files": st.tuples(
        st.integers(0, 2), st.sampled_from(["truncate", "garbage", "empty"]), st.integers(0, 4000)
    ),
    "out": OUT_KINDS,
    "particles": st.sampled_from([-1, 0, 1]) | INTS,
    "seed": INTS,
    "hold": INTS,
    "threshold": st.sampled_from(["nan", "-1", "2", "x", "1e999", "0"]) | TEXT,
    "batch": st.sampled_from(["file", "missing"]),
}


@FUZZ
@given(data=st.data())
def test_recognize_batch(cli, valid, data):
    which, m = _mutated(data, BATCH_ARGS)
    n_files, mutate, cut = m.get("files", (1, "none", 0))
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        obs_dir = root / "obs"
        obs_dir.mkdir()
        blob = valid["obs"].read_bytes()[:1500]  # a short recording: a bounded run
        for k in range(n_files):
            if k == 0 and mutate == "truncate":
                blob = blob[: cut % len(blob)]
            elif k == 0 and mutate == "garbage":
                blob = blob[:cut] + b"\xff,\x00nan\n" + blob[cut:]
            elif k == 0 and mutate == "empty":
                blob = b""
            (obs_dir / f"rec{k}.csv").write_bytes(blob)
        batch = {"folder": obs_dir, "file": valid["obs"], "missing": root / "none"}[
            m.get("batch", "folder")
        ]
        out = _out_place(m.get("out", "fresh"), root)
        before = _tree(root)
        argv = ["recognize", "--batch", str(batch), "--scene", str(valid["scene"])]
        argv += ["--out", str(out), "--serial", "--particles", str(m.get("particles", 20))]
        argv += ["--seed", str(m.get("seed", 0)), "--hold", str(m.get("hold", 2))]
        argv += ["--threshold", m.get("threshold", "0.7")]
        res = cli(argv)
        _ok_or_exit_2(res, "--batch", "--out", "--particles", "--seed", "--hold",
                      "--threshold", "rec0", "rec1", "obs")  # fmt: skip
        if res.code == 0 or (out.is_dir() and (out / "summary.csv").exists()):
            # done, or some recordings set aside (exit 2, errors.json): complete files only
            assert (out / "summary.csv").read_text().startswith("file,decision")
            for f in out.glob("*.json"):
                assert json.loads(f.read_text())["mirrorsim_version"] == __version__, f
        else:
            assert _tree(root) == before, f"a refused batch ({which}) wrote something"
        assert not [p for p in root.rglob("*") if ".tmp" in p.name], "a temporary file was left"


# ----------------------------------------------------------------------------- robot run


@FUZZ
@given(
    episodes=INTS,
    seed=INTS,
    out_kind=OUT_KINDS,
    flags=st.lists(st.sampled_from(["--quick", "--video", "--no-mirror"]), max_size=2),
)
def test_robot_run_arguments(cli, monkeypatch, episodes, seed, out_kind, flags):
    """The babbling is the stub: the arguments must be checked before the robot is built."""
    import numpy as np

    from mirrorsim.robot import episode

    def stub(rng, *, quick=False):
        raise Reached

    monkeypatch.setattr(episode, "build_robot", stub)
    with tempfile.TemporaryDirectory() as tmp:
        out = _out_place(out_kind, Path(tmp))
        before = _tree(Path(tmp))
        argv = ["robot", "run", "--episodes", str(episodes), "--seed", str(seed)]
        res = cli([*argv, "--out", str(out), *flags])
        _ok_or_exit_2(res, "--episodes", "--seed", "--out")
        if res.crash is not None:  # reached the work: every argument must be usable by it
            assert episodes >= 1
            np.random.default_rng(seed)
            assert out_kind == "fresh", "the robot would run for minutes, then fail to write"
        else:
            assert res.code == 2 and _tree(Path(tmp)) == before


def test_check_out_folder_refuses_files_in_the_way(tmp_path):
    from mirrorsim.io import InputError, check_out_folder

    afile = tmp_path / "afile"
    afile.write_text("x")
    assert check_out_folder(tmp_path / "a" / "b") == tmp_path / "a" / "b"
    assert not (tmp_path / "a").exists()
    for bad in (afile, afile / "sub", afile / "sub" / "deeper"):
        with pytest.raises(InputError, match="field '--out'"):
            check_out_folder(bad)


def test_a_valid_sweep_of_a_users_module_runs(cli, tiny_experiment, tmp_path):
    out = tmp_path / "sweep"
    res = cli(["sweep", tiny_experiment, "--seeds", "0:3", "--set", "size=1,4", "--serial"]
              + ["--out", str(out)])  # fmt: skip
    assert res.code == 0 and res.crash is None, res
    assert json.loads((out / "sweep.json").read_text())["mirrorsim_version"] == __version__


@pytest.mark.parametrize(
    "argv",
    [
        ["robot", "run", "--quick"],
        ["serve", "--port", "1"],
        ["recognize", "--batch", "OBS", "--scene", "SCENE", "--out", "OUT", "--serial"],
        ["recognize", "--observations", "OBS.csv", "--scene", "SCENE", "--out", "OUT/r.json"],
    ],
)
def test_a_negative_seed_is_exit_2_naming_seed(cli, valid, tmp_path, monkeypatch, argv):
    """numpy refuses negative seeds; each command says so before any work."""
    import uvicorn

    monkeypatch.setattr(uvicorn, "run", lambda *a, **k: pytest.fail("a server was started"))
    (tmp_path / "obs").mkdir()
    (tmp_path / "obs" / "r.csv").write_bytes(valid["obs"].read_bytes())
    subst = {"OBS": str(tmp_path / "obs"), "OBS.csv": str(valid["obs"]),
             "SCENE": str(valid["scene"]), "OUT": str(tmp_path / "out"),
             "OUT/r.json": str(tmp_path / "out.json")}  # fmt: skip
    res = cli([subst.get(a, a) for a in argv] + ["--seed", "-1"])
    assert res.crash is None and res.code == 2, res
    assert "--seed" in res.err + res.out
    assert not (tmp_path / "out").exists() and not (tmp_path / "out.json").exists()
