"""``robotapp import``: ROS bags written here with rosbags (ROS 1 .bag, ROS 2 MCAP and
sqlite3), folders of PNG and PGM depth images, the mount from tf and from the floor, the
errors, a replay of an imported recording through ``robotapp run``, and the real frames
beside the repository (skipped when they are absent)."""

from __future__ import annotations

import importlib.util
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest

from robotapp.cli.common import Parser
from robotapp.common.geometry import base_from_optical
from robotapp.common.types import CameraMount, Intrinsics, Pose2D
from robotapp.drivers.playback.depth_png import encode_depth_mm, read_depth_png, write_depth_png
from robotapp.drivers.playback.recording import RecordingReader
from tests.helpers import REALDATA

#: the bag tests write their bags with rosbags (the extras 'ros' and 'dev'); the folder
#: tests need nothing more
needs_rosbags = pytest.mark.skipif(
    importlib.util.find_spec("rosbags") is None, reason="rosbags is not installed (extra 'ros')"
)

ROOT = Path(__file__).resolve().parents[1]
DEPTH_TOPIC = "/kinect2/qhd/image_depth_rect"
INFO_TOPIC = "/kinect2/qhd/camera_info"
OPTICAL = "kinect2_rgb_optical_frame"
INTR = Intrinsics(width=32, height=24, fx=30.0, fy=31.0, cx=15.5, cy=11.5)
MOUNT = CameraMount(
    x=0.12, y=-0.05, z=1.1, roll=math.radians(2.0), pitch=math.radians(12.0), yaw=-0.08
)
T0 = 1_700_000_000.0  # the bag's clock: header stamps from here
FPS = 15.0


# -- the command ---------------------------------------------------------------------------------


def robotapp_import(*words: str) -> int:
    """``robotapp import WORDS`` through the command module (as robotapp.cli.main would)."""
    from robotapp.cli import import_cmd

    parser = Parser(prog="robotapp")
    import_cmd.add_parser(parser.add_subparsers(dest="command", parser_class=Parser))
    args = parser.parse_args(["import", *words])
    args.argv = ["import", *words]
    return import_cmd.run(args)


# -- writing bags --------------------------------------------------------------------------------

_NUMPY = {
    "float32": np.float32,
    "float64": np.float64,
    "uint8": np.uint8,
    "int8": np.int8,
    "uint16": np.uint16,
    "int16": np.int16,
    "uint32": np.uint32,
    "int32": np.int32,
    "uint64": np.uint64,
    "int64": np.int64,
}


def message(ts, typename: str, **values):
    """A message of ``typename`` with every field at its default but ``values``."""
    _, fields = ts.fielddefs[typename]
    built = {name: _default(ts, node, spec) for name, (node, spec) in fields}
    for name, value in values.items():
        key = name if name in built else name.upper()
        assert key in built, (typename, name)
        built[key] = value
    return ts.types[typename](**built)


def _default(ts, node, spec):
    from rosbags.typesys.base import Nodetype

    if node == Nodetype.BASE:
        base = spec[0]
        if base == "string":
            return ""
        return False if base == "bool" else 0.0 if base.startswith("float") else 0
    if node == Nodetype.NAME:
        return message(ts, spec)
    (inner_node, inner_spec), count = spec
    if inner_node == Nodetype.BASE and inner_spec[0] in _NUMPY:
        return np.zeros(count or 0, _NUMPY[inner_spec[0]])
    return [_default(ts, inner_node, inner_spec) for _ in range(count or 0)]


def quaternion_rpy(roll: float, pitch: float, yaw: float) -> tuple[float, float, float, float]:
    """(x, y, z, w) of Rz(yaw) Ry(pitch) Rx(roll), the Hamilton product qz qy qx."""

    def product(a, b):
        ax, ay, az, aw = a
        bx, by, bz, bw = b
        return (
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz,
        )

    qx = (math.sin(roll / 2), 0.0, 0.0, math.cos(roll / 2))
    qy = (0.0, math.sin(pitch / 2), 0.0, math.cos(pitch / 2))
    qz = (0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2))
    return product(product(qz, qy), qx)


#: the optical frame in a body frame (x forward): rpy (-90, 0, -90) deg, ROS's optical rotation
OPTICAL_IN_BODY = quaternion_rpy(-math.pi / 2, 0.0, -math.pi / 2)


@dataclass
class Bag:
    """What to write into a test bag; ``frames`` are depth in metres (16UC1: rounded to mm)."""

    frames: list[np.ndarray]
    encoding: str = "16UC1"
    bigendian: bool = False
    pad: int = 0
    info: bool = True
    distortion: tuple[str, list[float]] = ("plumb_bob", [0.0] * 5)
    tf_static: str = "chain"  # chain (base -> kinect2_link -> optical), direct, none
    odom: str = "topic"  # topic (/odom), tf (/tf odom -> base_link), none
    encodings: dict[int, str] = field(default_factory=dict)  # per-frame exceptions

    def stamp(self, k: int) -> float:
        return T0 + k / FPS

    def odom_stamps(self) -> list[float]:
        return [T0 - 0.2 + 0.05 * j for j in range(int(len(self.frames) / FPS / 0.05) + 8)]

    @staticmethod
    def pose(j: int) -> Pose2D:
        return Pose2D(0.1 * j, -0.02 * j, 0.01 * j)

    def expected_odom(self, k: int) -> Pose2D:
        stamps = self.odom_stamps()
        j = max(i for i, s in enumerate(stamps) if s <= self.stamp(k) + 1e-9)
        return self.pose(j)


def _header(ts, stamp: float, frame: str, ros1: bool):
    sec = math.floor(stamp)
    time = message(ts, "builtin_interfaces/msg/Time", sec=sec, nanosec=round((stamp - sec) * 1e9))
    return message(ts, "std_msgs/msg/Header", stamp=time, frame_id=("/" if ros1 else "") + frame)


def _transform(ts, stamp, parent, child, xyz, q, ros1):
    return message(
        ts,
        "geometry_msgs/msg/TransformStamped",
        header=_header(ts, stamp, parent, ros1),
        child_frame_id=child,
        transform=message(
            ts,
            "geometry_msgs/msg/Transform",
            translation=message(ts, "geometry_msgs/msg/Vector3", x=xyz[0], y=xyz[1], z=xyz[2]),
            rotation=message(ts, "geometry_msgs/msg/Quaternion", x=q[0], y=q[1], z=q[2], w=q[3]),
        ),
    )


def _image(ts, spec: Bag, k: int, ros1: bool):
    depth = spec.frames[k]
    encoding = spec.encodings.get(k, spec.encoding)
    order = ">" if spec.bigendian else "<"
    if encoding == "16UC1":
        values = encode_depth_mm(depth).astype(order + "u2")
    elif encoding == "32FC1":
        values = depth.astype(order + "f4")
    else:  # an 8-bit image
        values = np.clip(depth * 20, 0, 255).astype(np.uint8)
    rows = values.view(np.uint8).reshape(depth.shape[0], -1)
    padded = np.zeros((rows.shape[0], rows.shape[1] + spec.pad), np.uint8)
    padded[:, : rows.shape[1]] = rows
    return message(
        ts,
        "sensor_msgs/msg/Image",
        header=_header(ts, spec.stamp(k), OPTICAL, ros1),
        height=depth.shape[0],
        width=depth.shape[1],
        encoding=encoding,
        is_bigendian=int(spec.bigendian),
        step=padded.shape[1],
        data=padded.reshape(-1),
    )


def _camera_info(ts, spec: Bag, ros1: bool):
    k = np.array([INTR.fx, 0, INTR.cx, 0, INTR.fy, INTR.cy, 0, 0, 1], np.float64)
    p = np.array([INTR.fx, 0, INTR.cx, 0, 0, INTR.fy, INTR.cy, 0, 0, 0, 1, 0], np.float64)
    return message(
        ts,
        "sensor_msgs/msg/CameraInfo",
        header=_header(ts, T0, OPTICAL, ros1),
        height=INTR.height,
        width=INTR.width,
        distortion_model=spec.distortion[0],
        d=np.array(spec.distortion[1], np.float64),
        k=k,
        r=np.eye(3).reshape(-1),
        p=p,
    )


def _tf_static(ts, spec: Bag, ros1: bool):
    m = MOUNT
    if spec.tf_static == "direct":
        rotation, t = base_from_optical(m)
        from robotapp.tools.importers.tf_tree import quaternion_from_matrix

        items = [
            _transform(ts, T0, "base_link", OPTICAL, t, quaternion_from_matrix(rotation), ros1)
        ]
    else:
        body = quaternion_rpy(m.roll, m.pitch, m.yaw)
        items = [
            _transform(ts, T0, "base_footprint", "base_link", (0, 0, 0), (0, 0, 0, 1), ros1),
            _transform(ts, T0, "base_link", "kinect2_link", (m.x, m.y, m.z), body, ros1),
            _transform(ts, T0, "kinect2_link", OPTICAL, (0, 0, 0), OPTICAL_IN_BODY, ros1),
        ]
    return message(ts, "tf2_msgs/msg/TFMessage", transforms=items)


def _odometry(ts, stamp: float, pose: Pose2D, ros1: bool):
    q = quaternion_rpy(0.0, 0.0, pose.yaw)
    return message(
        ts,
        "nav_msgs/msg/Odometry",
        header=_header(ts, stamp, "odom", ros1),
        child_frame_id="base_link",
        pose=message(
            ts,
            "geometry_msgs/msg/PoseWithCovariance",
            pose=message(
                ts,
                "geometry_msgs/msg/Pose",
                position=message(ts, "geometry_msgs/msg/Point", x=pose.x, y=pose.y, z=0.0),
                orientation=message(
                    ts, "geometry_msgs/msg/Quaternion", x=q[0], y=q[1], z=q[2], w=q[3]
                ),
            ),
        ),
    )


def bag_messages(ts, spec: Bag, ros1: bool):
    """(topic, type, log time s, message) of the whole bag, in time order."""
    out = []
    if spec.tf_static != "none":
        out.append(("/tf_static", "tf2_msgs/msg/TFMessage", T0 - 1, _tf_static(ts, spec, ros1)))
    if spec.info:
        for k in range(2):
            out.append(
                (INFO_TOPIC, "sensor_msgs/msg/CameraInfo", T0 + k, _camera_info(ts, spec, ros1))
            )
    for j, stamp in enumerate(spec.odom_stamps()):
        pose = spec.pose(j)
        if spec.odom == "topic":
            out.append(("/odom", "nav_msgs/msg/Odometry", stamp, _odometry(ts, stamp, pose, ros1)))
        elif spec.odom == "tf":
            q = quaternion_rpy(0.0, 0.0, pose.yaw)
            child = "base_footprint" if spec.tf_static == "chain" else "base_link"
            item = _transform(ts, stamp, "odom", child, (pose.x, pose.y, 0), q, ros1)
            tf = message(ts, "tf2_msgs/msg/TFMessage", transforms=[item])
            out.append(("/tf", "tf2_msgs/msg/TFMessage", stamp, tf))
    for k in range(len(spec.frames)):
        image = _image(ts, spec, k, ros1)
        out.append((DEPTH_TOPIC, "sensor_msgs/msg/Image", spec.stamp(k) + 0.01, image))
    return sorted(out, key=lambda m: m[2])


def write_bag(path: Path, storage: str, spec: Bag) -> Path:
    """A bag at ``path``: storage "ros1" (a .bag file), "mcap" or "db3" (a ROS 2 folder)."""
    from rosbags.rosbag1 import Writer as Writer1
    from rosbags.rosbag2 import StoragePlugin
    from rosbags.rosbag2 import Writer as Writer2
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    ros1 = storage == "ros1"
    if ros1:
        ts = get_typestore(Stores.ROS1_NOETIC)
        ts.register(
            get_types_from_msg(
                "geometry_msgs/TransformStamped[] transforms", "tf2_msgs/msg/TFMessage"
            )
        )
        writer = Writer1(path)
    else:
        ts = get_typestore(Stores.ROS2_HUMBLE)
        plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
        writer = Writer2(path, version=9, storage_plugin=plugin)
    with writer:
        connections = {}
        for topic, typename, log_s, msg in bag_messages(ts, spec, ros1):
            if topic not in connections:
                connections[topic] = writer.add_connection(topic, typename, typestore=ts)
            data = ts.serialize_ros1(msg, typename) if ros1 else ts.serialize_cdr(msg, typename)
            writer.write(connections[topic], round(log_s * 1e9), data)
    return path


def scene(n: int, seed: int = 0, width: int = INTR.width, height: int = INTR.height):
    """``n`` depth frames (m): a ramp with a moving box, random holes."""
    rng = np.random.default_rng(seed)
    frames = []
    for k in range(n):
        depth = np.tile(np.linspace(4.0, 1.2, height, dtype=np.float32)[:, None], (1, width))
        depth += rng.uniform(0, 0.05, depth.shape).astype(np.float32)
        depth[height // 4 : height // 2, 3 + k % 10 : 9 + k % 10] = 2.0 + 0.01 * k
        depth[rng.random(depth.shape) < 0.05] = 0.0
        frames.append(depth)
    return frames


def bag_path(tmp_path: Path, storage: str) -> Path:
    return tmp_path / ("in.bag" if storage == "ros1" else f"in_{storage}")


def mm(depth: np.ndarray) -> np.ndarray:
    return np.rint(np.asarray(depth, np.float64) * 1000).astype(np.int64)


def assert_mount(mount: CameraMount, expected: CameraMount, tol: float = 1e-6) -> None:
    for key in ("x", "y", "z", "roll", "pitch", "yaw"):
        assert getattr(mount, key) == pytest.approx(getattr(expected, key), abs=tol), key


# -- bags ----------------------------------------------------------------------------------------

CASES = [
    ("ros1", "16UC1", False, 0, "topic", "chain"),
    ("ros1", "32FC1", True, 4, "tf", "direct"),
    ("mcap", "32FC1", False, 0, "tf", "chain"),
    ("mcap", "16UC1", True, 6, "topic", "direct"),
    ("db3", "16UC1", False, 2, "topic", "chain"),
]


@needs_rosbags
@pytest.mark.parametrize(("storage", "encoding", "bigendian", "pad", "odom", "tf"), CASES)
def test_a_bag_imports_frames_intrinsics_mount_and_odometry_as_written(
    tmp_path: Path, storage, encoding, bigendian, pad, odom, tf, capsys
) -> None:
    frames = scene(12)
    if encoding == "32FC1":  # no reading, the ways a float image says it
        frames[1][0, 0], frames[1][0, 1], frames[1][0, 2], frames[1][0, 3] = (
            np.nan,
            np.inf,
            -1.0,
            0.0,
        )
    spec = Bag(frames, encoding=encoding, bigendian=bigendian, pad=pad, odom=odom, tf_static=tf)
    source = write_bag(bag_path(tmp_path, storage), storage, spec)
    out = tmp_path / "rec"
    assert robotapp_import(str(source), "-o", str(out)) == 0
    summary = capsys.readouterr().out
    assert "12 frames imported" in summary and "skipped: none" in summary
    reader = RecordingReader(out)
    assert reader.meta.intrinsics == INTR
    assert_mount(reader.meta.mount, MOUNT)
    assert reader.meta.fps == pytest.approx(FPS, abs=0.01)
    assert len(reader) == 12
    for k, entry in enumerate(reader):
        written = np.where(np.isfinite(frames[k]) & (frames[k] > 0), frames[k], 0.0)
        assert np.array_equal(mm(reader.load_depth(entry)), mm(written)), k
        assert entry.stamp == pytest.approx(k / FPS, abs=1e-6)
        want = spec.expected_odom(k)
        assert (entry.odom.x, entry.odom.y, entry.odom.yaw) == pytest.approx(
            (want.x, want.y, want.yaw), abs=1e-9
        ), k
    source_text = "/odom" if odom == "topic" else "/tf odom -> base_link"
    assert f"odometry: {source_text}" in summary
    assert "/tf_static: base_link -> " in summary


@needs_rosbags
@pytest.mark.parametrize("storage", ["mcap", "db3"])
def test_a_ros2_storage_file_alone_is_read_too(tmp_path: Path, storage, capsys) -> None:
    folder = write_bag(tmp_path / "bag", storage, Bag(scene(3)))
    lone = tmp_path / f"lone.{storage}"
    lone.write_bytes(next(folder.glob(f"*.{storage}")).read_bytes())
    assert robotapp_import(str(lone), "-o", str(tmp_path / "rec")) == 0
    reader = RecordingReader(tmp_path / "rec")
    assert len(reader) == 3 and reader.meta.intrinsics == INTR
    assert_mount(reader.meta.mount, MOUNT)


@needs_rosbags
def test_a_bag_takes_mount_auto_and_intrinsics_options_over_its_own(tmp_path: Path, capsys):
    intr = Intrinsics(width=160, height=120, fx=140.0, fy=140.0, cx=79.5, cy=59.5)
    truth = CameraMount(z=0.9, pitch=math.radians(6.0))
    frames = [render_floor(intr, truth)] * 6
    source = write_bag(tmp_path / "in.bag", "ros1", Bag(frames))  # camera_info: 32x24
    words = ["--mount", "auto", "--fx", "140", "--fy", "140", "--cx", "79.5", "--cy", "59.5"]
    assert robotapp_import(str(source), "-o", str(tmp_path / "rec"), *words) == 0
    meta = RecordingReader(tmp_path / "rec").meta
    assert meta.intrinsics == intr
    assert meta.mount.z == pytest.approx(0.9, abs=0.005)
    assert math.degrees(meta.mount.pitch) == pytest.approx(6.0, abs=0.2)
    assert "RANSAC floor in 5 of the first 5 frames" in capsys.readouterr().out
    assert robotapp_import(str(source), "-o", str(tmp_path / "rec2"), "--fx", "140") == 2
    assert "is for 32x24 images, the depth images are 160x120" in capsys.readouterr().err


@needs_rosbags
def test_list_prints_the_topics_types_and_counts(tmp_path: Path, capsys) -> None:
    source = write_bag(tmp_path / "in.bag", "ros1", Bag(scene(3)))
    assert robotapp_import(str(source), "--list") == 0
    out = capsys.readouterr().out
    assert DEPTH_TOPIC in out and "sensor_msgs/msg/Image" in out
    line = next(x for x in out.splitlines() if DEPTH_TOPIC in x)
    assert line.split()[-2:] == ["3", "messages"]
    assert "/odom" in out and "nav_msgs/msg/Odometry" in out and "/tf_static" in out


@needs_rosbags
def test_a_missing_topic_lists_the_topics_there(tmp_path: Path, capsys) -> None:
    source = write_bag(tmp_path / "in_mcap", "mcap", Bag(scene(3)))
    assert robotapp_import(str(source), "-o", str(tmp_path / "r"), "--depth-topic", "/x") == 2
    err = capsys.readouterr().err
    assert "no depth topic '/x'" in err
    for topic in (DEPTH_TOPIC, INFO_TOPIC, "/odom", "/tf_static"):
        assert topic in err
    assert not (tmp_path / "r").exists()


@needs_rosbags
def test_an_8_bit_encoding_is_named(tmp_path: Path, capsys) -> None:
    source = write_bag(tmp_path / "in.bag", "ros1", Bag(scene(3), encoding="mono8"))
    assert robotapp_import(str(source), "-o", str(tmp_path / "r")) == 2
    err = capsys.readouterr().err
    assert "unsupported image encoding 'mono8'" in err and "16UC1" in err


@needs_rosbags
def test_a_later_frame_of_another_encoding_is_skipped_and_counted(tmp_path: Path, capsys) -> None:
    spec = Bag(scene(5), encodings={2: "rgb8"})
    source = write_bag(tmp_path / "in.bag", "ros1", spec)
    assert robotapp_import(str(source), "-o", str(tmp_path / "r")) == 0
    captured = capsys.readouterr()
    assert "4 frames imported" in captured.out
    assert "skipped: 1 frames (unsupported encoding rgb8: 1)" in captured.out
    assert f"{DEPTH_TOPIC} message 2: unsupported image encoding 'rgb8'" in captured.err
    assert len(RecordingReader(tmp_path / "r")) == 4


@needs_rosbags
def test_without_camera_info_the_intrinsics_are_asked_for(tmp_path: Path, capsys) -> None:
    source = write_bag(tmp_path / "in.bag", "ros1", Bag(scene(3), info=False))
    assert robotapp_import(str(source), "-o", str(tmp_path / "r")) == 2
    err = capsys.readouterr().err
    assert f"no camera_info topic {INFO_TOPIC!r}" in err and DEPTH_TOPIC in err
    words = ["--fx", "30", "--fy", "31", "--cx", "15.5", "--cy", "11.5"]
    assert robotapp_import(str(source), "-o", str(tmp_path / "r"), *words) == 0
    assert RecordingReader(tmp_path / "r").meta.intrinsics == INTR


@needs_rosbags
def test_without_tf_static_the_mount_options_are_used(tmp_path: Path, capsys) -> None:
    source = write_bag(tmp_path / "in.bag", "ros1", Bag(scene(3), tf_static="none", odom="none"))
    assert robotapp_import(str(source), "-o", str(tmp_path / "r")) == 2
    err = capsys.readouterr().err
    assert f"no transform base_link -> {OPTICAL}" in err and "--mount-height" in err
    words = ["--mount-height", "1.3", "--pitch", "10", "--roll", "-2"]
    assert robotapp_import(str(source), "-o", str(tmp_path / "r"), *words) == 0
    mount = RecordingReader(tmp_path / "r").meta.mount
    assert_mount(mount, CameraMount(z=1.3, pitch=math.radians(10), roll=math.radians(-2)))
    out = capsys.readouterr().out
    assert "odometry: none" in out
    assert all(e.odom == Pose2D() for e in RecordingReader(tmp_path / "r"))


@needs_rosbags
def test_a_distortion_model_is_noted(tmp_path: Path, capsys) -> None:
    spec = Bag(scene(2), distortion=("rational_polynomial", [0.1, -0.2, 0, 0, 0.01, 0, 0, 0]))
    source = write_bag(tmp_path / "in_mcap", "mcap", spec)
    assert robotapp_import(str(source), "-o", str(tmp_path / "r")) == 0
    out = capsys.readouterr().out
    assert "distortion model 'rational_polynomial', coefficients [0.1, -0.2" in out


@needs_rosbags
def test_an_imported_bag_replays_through_robotapp_run(tmp_path: Path, capsys) -> None:
    from robotapp.cli import main

    intr = Intrinsics(width=64, height=48, fx=50.0, fy=50.0, cx=31.5, cy=23.5)
    frames = scene(20, width=64, height=48)
    source = write_bag(tmp_path / "in.bag", "ros1", Bag(frames, info=False))
    words = ["--fx", "50", "--cx", "31.5", "--cy", "23.5"]
    rec = tmp_path / "rec"
    assert robotapp_import(str(source), "-o", str(rec), *words) == 0
    assert RecordingReader(rec).meta.intrinsics == intr
    capsys.readouterr()
    code = main(
        [
            "run",
            "--config",
            str(ROOT / "config" / "dry-run.toml"),
            "--set",
            f"camera.path={rec}",
            "--set",
            "camera.pace=fast",
        ]
    )
    out = capsys.readouterr().out
    assert code == 0
    summary = next(line for line in out.splitlines() if "summary:" in line)
    assert ": 20 frames," in summary and "0 bad" in summary


def test_the_help_names_every_camera_preset() -> None:
    from robotapp.cli import import_cmd
    from robotapp.tools.importers.camera_presets import PRESETS

    parser = Parser(prog="robotapp")
    import_cmd.add_parser(parser.add_subparsers(dest="command", parser_class=Parser))
    text = " ".join(parser._subparsers._group_actions[0].choices["import"].format_help().split())
    for name in PRESETS:
        assert name in text
    docs = (ROOT / "docs" / "importing.md").read_text(encoding="utf-8")
    rows = {
        cells[1].strip("` "): cells[2:7]
        for line in docs.splitlines()
        if line.startswith("| `") and len(cells := line.split("|")) > 7
    }
    for preset in PRESETS.values():  # the table of docs/importing.md, number for number
        i = preset.intrinsics
        size, *numbers = rows[preset.name]
        assert size.strip() == f"{i.width}x{i.height}"
        assert [float(n) for n in numbers] == [i.fx, i.fy, i.cx, i.cy]


# -- the mount from tf ----------------------------------------------------------------------------


@pytest.mark.parametrize("seed", range(5))
def test_the_mount_from_a_transform_inverts_base_from_optical(seed: int) -> None:
    from robotapp.tools.importers.tf_tree import mount_from_transform

    rng = np.random.default_rng(seed)
    mount = CameraMount(
        x=rng.uniform(-1, 1),
        y=rng.uniform(-1, 1),
        z=rng.uniform(0.2, 2),
        roll=rng.uniform(-0.5, 0.5),
        pitch=rng.uniform(-1, 1),
        yaw=rng.uniform(-3, 3),
    )
    assert_mount(mount_from_transform(*base_from_optical(mount)), mount, 1e-9)


def test_a_tf_chain_is_composed_up_and_down() -> None:
    from robotapp.tools.importers.tf_tree import TfBuffer

    tf = TfBuffer()
    eye = np.eye(3)
    tf.add("/odom", "base_link", eye, [1.0, 0.0, 0.0], 0.0, static=False)
    tf.add("odom", "base_link", eye, [2.0, 0.0, 0.0], 1.0, static=False)
    tf.add("base_link", "cam", eye, [0.0, 0.0, 1.0], 0.0, static=True)
    tf.add("odom", "marker", eye, [0.0, 5.0, 0.0], 0.0, static=True)
    rotation, t = tf.lookup("marker", "cam", 0.5)
    assert np.allclose(t, [1.0, -5.0, 1.0]) and np.allclose(rotation, eye)
    assert np.allclose(tf.lookup("marker", "cam", 1.5)[1], [2.0, -5.0, 1.0])
    assert np.allclose(tf.lookup("marker", "cam", -1.0)[1], [1.0, -5.0, 1.0])  # the first
    assert tf.chain("marker", "cam") == ["marker", "odom", "base_link", "cam"]
    assert tf.is_static("base_link", "cam") and not tf.is_static("odom", "cam")
    assert tf.lookup("cam", "elsewhere") is None


# -- image folders ---------------------------------------------------------------------------------

FOLDER_WORDS = ["--fx", "30", "--fy", "31", "--cx", "15.5", "--cy", "11.5", "--mount-height", "1"]


def write_pgm(path: Path, units: np.ndarray, maxval: int = 65535) -> None:
    h, w = units.shape
    header = f"P5\n# written by the tests\n{w} {h}\n{maxval}\n".encode()
    body = units.astype(">u2" if maxval > 255 else np.uint8).tobytes()
    path.write_bytes(header + body)


def folder_of(tmp_path: Path, frames: list[np.ndarray], kind: str = "png") -> Path:
    folder = tmp_path / f"images_{kind}"
    folder.mkdir()
    for k, depth in enumerate(frames):
        units = encode_depth_mm(depth)
        if kind == "png":
            write_depth_png(folder / f"frame_{k}.png", units)
        elif kind == "swapped":
            write_depth_png(folder / f"frame_{k}.png", units.byteswap())
        else:
            write_pgm(folder / f"frame_{k}.pgm", units)
    return folder


@pytest.mark.parametrize(
    ("kind", "order"),
    [("png", "auto"), ("png", "big"), ("swapped", "little"), ("swapped", "auto"), ("pgm", "auto")],
)
def test_a_folder_imports_in_either_byte_order(tmp_path: Path, kind, order, capsys) -> None:
    frames = scene(12)
    folder = folder_of(tmp_path, frames, kind)
    out = tmp_path / "rec"
    words = [*FOLDER_WORDS, "--pitch", "5", "--fps", "10", "--byte-order", order]
    assert robotapp_import(str(folder), "-o", str(out), *words) == 0
    summary = capsys.readouterr().out
    reader = RecordingReader(out)
    assert len(reader) == 12 and reader.meta.intrinsics == INTR and reader.meta.fps == 10
    assert_mount(reader.meta.mount, CameraMount(z=1.0, pitch=math.radians(5)))
    for k, entry in enumerate(reader):  # natural order: frame_2 before frame_10
        assert np.array_equal(mm(reader.load_depth(entry)), mm(frames[k])), k
        assert entry.stamp == pytest.approx(k / 10)
    if order == "auto":
        swapped = "little-endian (bytes swapped)" if kind == "swapped" else "big-endian"
        assert f"byte order auto: {swapped}" in summary


def test_scale_sets_the_metres_per_unit(tmp_path: Path) -> None:
    folder = tmp_path / "tenths"
    folder.mkdir()
    units = np.full((24, 32), 12346, np.uint16)  # 0.1 mm units: 1.2346 m
    units[0, 0] = 0
    write_depth_png(folder / "a.png", units)
    out = tmp_path / "rec"
    assert robotapp_import(str(folder), "-o", str(out), *FOLDER_WORDS, "--scale", "0.0001") == 0
    reader = RecordingReader(out)
    depth = reader.load_depth(reader[0])
    assert depth[0, 0] == 0 and mm(depth)[1, 1] == 1235  # 1234.6 mm, to the millimetre


def test_corrupt_and_8_bit_images_are_named_skipped_and_counted(tmp_path: Path, capsys) -> None:
    frames = scene(4)
    folder = folder_of(tmp_path, frames)
    data = (folder / "frame_1.png").read_bytes()
    (folder / "frame_1.png").write_bytes(data[: len(data) // 2])
    write_pgm(folder / "frame_3.pgm", np.full((24, 32), 7, np.uint16), maxval=255)
    (folder / "notes.txt").write_text("not an image")
    out = tmp_path / "rec"
    assert robotapp_import(str(folder), "-o", str(out), *FOLDER_WORDS) == 0
    captured = capsys.readouterr()
    assert "3 frames imported" in captured.out  # frame_0, 2, 3 (png); 1 cut, 3.pgm 8-bit
    assert "skipped: 2 frames" in captured.out
    assert "unreadable PNG: 1" in captured.out and "8-bit image: 1" in captured.out
    assert "frame_1.png: unreadable PNG: truncated" in captured.err
    assert "frame_3.pgm: an 8-bit PGM (maxval 255)" in captured.err
    reader = RecordingReader(out)
    assert len(reader) == 3
    assert np.array_equal(mm(reader.load_depth(reader[1])), mm(frames[2]))


def test_times_in_the_file_names_are_the_stamps(tmp_path: Path, capsys) -> None:
    folder = tmp_path / "stamped"
    folder.mkdir()
    stamps = [1541587221.0, 1541587221.1, 1541587221.25, 1541587221.3]
    for k, stamp in enumerate(stamps):
        write_depth_png(folder / f"depth_{stamp:.6f}.png", encode_depth_mm(scene(1, k)[0]))
    out = tmp_path / "rec"
    assert robotapp_import(str(folder), "-o", str(out), *FOLDER_WORDS) == 0
    assert "the times in the file names" in capsys.readouterr().out
    reader = RecordingReader(out)
    assert [e.stamp for e in reader] == pytest.approx([s - stamps[0] for s in stamps], abs=1e-6)


def render_floor(intr: Intrinsics, mount: CameraMount, wall_x_m: float = 4.0) -> np.ndarray:
    """Depth (m) of a floor z = 0 and a wall x = wall_x_m (base frame), seen from ``mount``."""
    u, v = np.meshgrid(np.arange(intr.width), np.arange(intr.height))
    rays = np.stack([(u - intr.cx) / intr.fx, (v - intr.cy) / intr.fy, np.ones(u.shape)], -1)
    rotation, t = base_from_optical(mount)
    base = rays @ rotation.T
    with np.errstate(divide="ignore", invalid="ignore"):
        floor = np.where(base[..., 2] < 0, -t[2] / base[..., 2], np.inf)
        wall = np.where(base[..., 0] > 0, (wall_x_m - t[0]) / base[..., 0], np.inf)
    depth = np.minimum(floor, wall)
    return np.where(depth < 10.0, depth, 0.0).astype(np.float32)


def test_mount_auto_finds_the_height_pitch_and_roll_of_a_rendered_floor(
    tmp_path: Path, capsys
) -> None:
    intr = Intrinsics(width=160, height=120, fx=140.0, fy=140.0, cx=79.5, cy=59.5)
    truth = CameraMount(z=1.15, pitch=math.radians(9.0), roll=math.radians(-3.0))
    folder = folder_of(tmp_path, [render_floor(intr, truth)] * 3)
    words = ["--fx", "140", "--mount", "auto"]
    assert robotapp_import(str(folder), "-o", str(tmp_path / "rec"), *words) == 0
    captured = capsys.readouterr()
    mount = RecordingReader(tmp_path / "rec").meta.mount
    assert mount.z == pytest.approx(1.15, abs=0.005)
    assert math.degrees(mount.pitch) == pytest.approx(9.0, abs=0.2)
    assert math.degrees(mount.roll) == pytest.approx(-3.0, abs=0.2)
    assert "--mount auto: height 1.1" in captured.err
    assert "RANSAC floor in 3 of the first 3 frames" in captured.out


@pytest.mark.parametrize(
    ("setup", "words", "message"),
    [
        ("none", FOLDER_WORDS, "no such bag or folder"),
        ("empty", FOLDER_WORDS, "no PNG or PGM images"),
        ("exists", FOLDER_WORDS, "exists and is not an empty folder"),
        ("images", ["--mount-height", "1"], "no intrinsics: give --camera NAME"),
        ("images", ["--camera", "kinect1", "--mount-height", "1"], "preset kinect1 is for 640x480"),
        ("images", ["--camera", "nope", "--mount-height", "1"], "no such preset"),
        ("images", ["--fx", "30"], "an image folder has no mount"),
        ("images", ["--fx", "30", "--pitch", "3"], "--pitch and --roll need --mount-height"),
        ("images", ["--fx", "30", "--mount", "auto"], "no floor plane found"),
    ],
)
def test_bad_input_exits_2_with_the_reason(tmp_path: Path, setup, words, message, capsys) -> None:
    source = tmp_path / "images"
    out = tmp_path / "rec"
    if setup != "none":
        source.mkdir()
    if setup in ("exists", "images"):
        write_depth_png(source / "a.png", encode_depth_mm(np.full((24, 32), 2.0)))
    if setup == "exists":
        out.mkdir()
        (out / "x").write_text("taken")
    assert robotapp_import(str(source), "-o", str(out), *words) == 2
    assert message in capsys.readouterr().err
    if setup != "exists":
        assert not out.exists()


# -- the real frames beside the repository (not part of it) --------------------------------------


@pytest.mark.parametrize(
    ("name", "frames", "fps", "height", "pitch_deg"),
    [("five_people", 1, None, 1.27, 4.4), ("urfd_fall01_cam0", 49, "15", 1.0, 4.0)],
)
def test_the_real_kinect_v1_frames_import(
    tmp_path: Path, name, frames, fps, height, pitch_deg, capsys
) -> None:
    folder = REALDATA / name
    if not folder.is_dir():
        pytest.skip(f"real-data check: {folder} (developer data, not in the repository) is absent")
    words = ["--camera", "kinect1", "--mount", "auto", *(["--fps", fps] if fps else [])]
    out = tmp_path / name
    assert robotapp_import(str(folder), "-o", str(out), *words) == 0
    summary = capsys.readouterr().out
    assert f"{frames} frames imported" in summary and "skipped: none" in summary
    reader = RecordingReader(out)
    assert len(reader) == frames
    assert reader.meta.intrinsics == Intrinsics(640, 480, 525.0, 525.0, 319.5, 239.5)
    originals = sorted(folder.glob("*.png"))
    assert len(originals) == frames
    for entry, original in zip(reader, originals, strict=True):
        depth = reader.load_depth(entry)  # readable, and the source's millimetres
        assert depth.shape == (480, 640) and 1.5 < float(np.median(depth[depth > 0])) < 6.0
        assert np.array_equal(mm(depth), read_depth_png(original).astype(np.int64))
    # the floor the README of the data gives: within a few cm and about a degree
    assert reader.meta.mount.z == pytest.approx(height, abs=0.06)
    assert math.degrees(reader.meta.mount.pitch) == pytest.approx(pitch_deg, abs=1.0)
