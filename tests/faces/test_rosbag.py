"""``mirrorsim recognize --observations RUN.bag | RUN.mcap | RUN_DIR --topic ...``.

The bags are written by ``rosbags`` itself (ROS 1, ROS 2 sqlite3, ROS 2 MCAP); the oracle is
the same recognition on an OBS.csv holding the same stamps and positions.
"""

from __future__ import annotations

import json
import sys

import numpy as np
import pytest

pytest.importorskip("rosbags", reason="rosbags is not installed")

from rosbags.typesys import Stores, get_typestore  # noqa: E402

from mirrorsim import cli  # noqa: E402
from mirrorsim.understand.repertoire import build_repertoire, simulate  # noqa: E402

SCENE = {
    "start": [0.0, 0.0],
    "targets": [
        {"id": "cup-A", "position": [-0.2, 0.4], "handle": "none"},
        {"id": "cup-B", "position": [0.2, 0.4], "handle": "none"},
    ],
}
REP = build_repertoire(SCENE)
_, _, Z = simulate(REP, REP.index("cup-A/approach-from-left"), 30, rng=np.random.default_rng(7))
T0 = 1_700_000_000
NS = [T0 * 10**9 + 40_000_000 * k + 1234 for k in range(len(Z))]  # 25 fps, stamps in ns


def _time(ts, ns):
    return ts.types["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9)


def _header(ts, ns, frame="world", ros1=False):
    H = ts.types["std_msgs/msg/Header"]
    if ros1:
        return H(seq=0, stamp=_time(ts, ns), frame_id=frame)
    return H(stamp=_time(ts, ns), frame_id=frame)


def _vec(ts, name, x, y):
    return ts.types[name](x=float(x), y=float(y), z=0.0)


def _point(ts, ns, xy, ros1=False, frame="world"):
    return ts.types["geometry_msgs/msg/PointStamped"](
        header=_header(ts, ns, frame, ros1), point=_vec(ts, "geometry_msgs/msg/Point", *xy)
    )


def _pose(ts, ns, xy, ros1=False):
    q = ts.types["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0)
    pose = ts.types["geometry_msgs/msg/Pose"](
        position=_vec(ts, "geometry_msgs/msg/Point", *xy), orientation=q
    )
    return ts.types["geometry_msgs/msg/PoseStamped"](header=_header(ts, ns, ros1=ros1), pose=pose)


def _transform(ts, ns, xy, child, ros1=False):
    q = ts.types["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0)
    tr = ts.types["geometry_msgs/msg/Transform"](
        translation=_vec(ts, "geometry_msgs/msg/Vector3", *xy), rotation=q
    )
    return ts.types["geometry_msgs/msg/TransformStamped"](
        header=_header(ts, ns, ros1=ros1), child_frame_id=child, transform=tr
    )


def write_ros1(path, topic, kind, extra=()):
    from rosbags.rosbag1 import Writer

    ts = get_typestore(Stores.ROS1_NOETIC)
    make = {"point": _point, "pose": _pose}[kind]
    with Writer(path) as w:
        conn = w.add_connection(topic, f"geometry_msgs/msg/{kind.title()}Stamped", typestore=ts)
        for ns, xy in zip(NS, Z, strict=True):
            w.write(
                conn, ns + 5_000_000, ts.serialize_ros1(make(ts, ns, xy, ros1=True), conn.msgtype)
            )
        for name, typ, msg in extra:
            c = w.add_connection(name, typ, typestore=ts)
            w.write(c, NS[0], ts.serialize_ros1(msg, typ))
    return path


def write_ros2(path, topic, kind, storage="sqlite3"):
    from rosbags.rosbag2 import StoragePlugin, Writer

    ts = get_typestore(Stores.ROS2_HUMBLE)
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    with Writer(path, version=9, storage_plugin=plugin) as w:
        if kind == "tf":
            typ = "tf2_msgs/msg/TFMessage"
            conn = w.add_connection(topic, typ, typestore=ts)
            for ns, xy in zip(NS, Z, strict=True):
                msg = ts.types[typ](
                    transforms=[
                        _transform(ts, ns, xy, "hand"),
                        _transform(ts, ns, (9.0, 9.0), "head"),
                    ]
                )
                w.write(conn, ns, ts.serialize_cdr(msg, typ))
        else:
            typ = {
                "point": "geometry_msgs/msg/PointStamped",
                "pose": "geometry_msgs/msg/PoseStamped",
            }[kind]
            make = {"point": _point, "pose": _pose}[kind]
            conn = w.add_connection(topic, typ, typestore=ts)
            for ns, xy in zip(NS, Z, strict=True):
                w.write(conn, ns + 7_000_000, ts.serialize_cdr(make(ts, ns, xy), typ))
        s = w.add_connection("/chatter", "std_msgs/msg/String", typestore=ts)
        w.write(s, NS[0], ts.serialize_cdr(ts.types["std_msgs/msg/String"](data="hi"), s.msgtype))
    return path


@pytest.fixture
def scene(tmp_path):
    p = tmp_path / "SCENE.json"
    p.write_text(json.dumps(SCENE))
    return p


@pytest.fixture
def oracle(tmp_path, scene):
    """The recognition of an OBS.csv holding the bag's stamps and positions exactly."""
    from mirrorsim.understand.cli_recognize import recognition_document

    csv = tmp_path / "OBS.csv"
    rows = [
        f"{ns // 10**9 + (ns % 10**9) * 1e-9!r},{float(x)!r},{float(y)!r}"
        for ns, (x, y) in zip(NS, Z, strict=True)
    ]
    csv.write_text("t,x,y\n" + "\n".join(rows) + "\n")
    doc, _, _ = recognition_document(csv, scene=scene, particles=200)
    return doc


def run(argv, capsys, monkeypatch):
    monkeypatch.setattr(sys, "argv", ["mirrorsim", *argv])
    with pytest.raises(SystemExit) as exc:
        cli.main()
    out = capsys.readouterr()
    return exc.value.code, out.out, "".join(out.err.split())


def recognise(bag, scene, tmp_path, capsys, monkeypatch, *more):
    out = tmp_path / "RESULT.json"
    code, text, err = run(
        [
            "recognize",
            "--scene",
            str(scene),
            "--observations",
            str(bag),
            "--particles",
            "200",
            "--out",
            str(out),
            *more,
        ],
        capsys,
        monkeypatch,
    )
    assert code in (0, None), err
    return json.loads(out.read_text()), text


@pytest.mark.parametrize(
    "make",
    [
        lambda d: write_ros1(d / "run.bag", "/hand", "point"),
        lambda d: write_ros1(d / "run.bag", "/hand", "pose"),
        lambda d: write_ros2(d / "run_sqlite", "/hand", "point"),
        lambda d: write_ros2(d / "run_mcap", "/hand", "pose", storage="mcap"),
    ],
    ids=["ros1-point", "ros1-pose", "ros2-sqlite3-point", "ros2-mcap-pose"],
)
def test_a_bag_is_recognised_as_the_same_csv(make, tmp_path, scene, oracle, capsys, monkeypatch):
    bag = make(tmp_path)
    doc, text = recognise(bag, scene, tmp_path, capsys, monkeypatch, "--topic", "/hand")
    # stamps from the messages (not the bag's receive times, 5-7 ms later)
    np.testing.assert_allclose(doc["t"], oracle["t"], rtol=0, atol=1e-6)
    assert doc["posterior"] == oracle["posterior"]
    assert doc["decision"] == oracle["decision"] and doc["goal"] == oracle["goal"]
    assert "decision:" in text


def test_a_single_mcap_file_and_tf_with_a_frame(tmp_path, scene, oracle, capsys, monkeypatch):
    folder = write_ros2(tmp_path / "tf_bag", "/tf", "tf", storage="mcap")
    files = list(folder.glob("*.mcap"))
    assert len(files) == 1
    for bag in (folder, files[0]):
        doc, _ = recognise(
            bag, scene, tmp_path, capsys, monkeypatch, "--topic", "/tf", "--frame", "hand"
        )
        assert doc["posterior"] == oracle["posterior"]
    code, _, err = run(
        ["recognize", "--scene", str(scene), "--observations", str(folder), "--topic", "/tf"],
        capsys,
        monkeypatch,
    )
    assert code == 2 and "--frame" in err and "hand,head" in err
    code, _, err = run(
        [
            "recognize",
            "--scene",
            str(scene),
            "--observations",
            str(folder),
            "--topic",
            "/tf",
            "--frame",
            "foot",
        ],
        capsys,
        monkeypatch,
    )
    assert code == 2 and "foot" in err and "framesseen:hand,head" in err


def test_the_result_as_mcap_has_the_posterior_and_decisions(
    tmp_path, scene, oracle, capsys, monkeypatch
):
    from mcap.reader import make_reader

    bag = write_ros2(tmp_path / "run_sqlite", "/hand", "point")
    out = tmp_path / "RESULT.mcap"
    code, _, err = run(
        [
            "recognize",
            "--scene",
            str(scene),
            "--observations",
            str(bag),
            "--topic",
            "/hand",
            "--particles",
            "200",
            "--out",
            str(out),
        ],
        capsys,
        monkeypatch,
    )
    assert code in (0, None), err
    with out.open("rb") as fh:
        reader = make_reader(fh)
        summary = reader.get_summary()
        schemas = {s.name: s for s in summary.schemas.values()}
        assert all(s.encoding == "jsonschema" for s in schemas.values())
        msgs = {}
        for _schema, channel, message in reader.iter_messages():
            assert channel.message_encoding == "json"
            msgs.setdefault(channel.topic, []).append((message.log_time, json.loads(message.data)))
    post = msgs["/mirrorsim/posterior"]
    assert len(post) == len(NS) and [m[1]["probabilities"] for m in post] == oracle["posterior"]
    assert [m[0] for m in post] == pytest.approx(NS, abs=1000)
    assert post[0][1]["labels"] == list(REP.labels)
    ((when, dec),) = msgs["/mirrorsim/decision"]
    assert dec["label"] == oracle["decision"]["label"] and when == post[dec["frame"]][0]
    assert len(msgs["/mirrorsim/goal"]) == len(NS)


def test_bad_bags_exit_2_with_the_reason(tmp_path, scene, capsys, monkeypatch):
    ros1 = write_ros1(tmp_path / "run.bag", "/hand", "point")
    broken = tmp_path / "broken.bag"
    broken.write_bytes(b"#ROSBAG V2.0\n" + b"\x00garbage" * 20)
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"not an mcap file at all")
    cases = [
        (ros1, ["--topic", "/head"], "notopic'/head'"),
        (ros1, [], "--topic"),
        (
            write_ros2(tmp_path / "r2", "/hand", "point"),
            ["--topic", "/chatter"],
            "std_msgs/msg/String",
        ),
        (broken, ["--topic", "/hand"], "notareadableROSbag"),
        (junk, ["--topic", "/hand"], "notareadableROSbag"),
        (tmp_path / "missing.bag", ["--topic", "/hand"], "nosuchbag"),
    ]
    for bag, more, why in cases:
        code, _, err = run(
            ["recognize", "--scene", str(scene), "--observations", str(bag), *more],
            capsys,
            monkeypatch,
        )
        assert code == 2 and why in err, (bag.name, more, err)
    csv = tmp_path / "OBS.csv"
    csv.write_text("t,x,y\n0,0,0\n0.04,0,0.01\n")
    code, _, err = run(
        ["recognize", "--scene", str(scene), "--observations", str(csv), "--topic", "/hand"],
        capsys,
        monkeypatch,
    )
    assert code == 2 and "--topicgoeswithaROSbag" in err


def test_stamps_that_go_back_are_an_error(tmp_path, scene, capsys, monkeypatch):
    from rosbags.rosbag1 import Writer

    ts = get_typestore(Stores.ROS1_NOETIC)
    bag = tmp_path / "back.bag"
    with Writer(bag) as w:
        conn = w.add_connection("/hand", "geometry_msgs/msg/PointStamped", typestore=ts)
        for k, ns in enumerate([NS[0], NS[2], NS[1]]):  # received in order, stamped out of it
            w.write(
                conn, NS[0] + k, ts.serialize_ros1(_point(ts, ns, Z[k], ros1=True), conn.msgtype)
            )
    code, _, err = run(
        ["recognize", "--scene", str(scene), "--observations", str(bag), "--topic", "/hand"],
        capsys,
        monkeypatch,
    )
    assert code == 2 and "stampsmustincrease" in err and "message2" in err
