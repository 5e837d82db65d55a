"""ROS 1 and ROS 2 bags into a recording (``robotapp import BAG -o RECORDING``), read with
``rosbags`` (pure Python, no ROS installation; the extra ``ros``).

A bag is a ROS 1 ``.bag`` file or a ROS 2 bag: its folder (``metadata.yaml`` with
``.db3`` or ``.mcap`` storage) or one of its storage files. What is read:

- the depth topic (``sensor_msgs/Image``): ``16UC1`` (or ``mono16``) millimetres or
  ``32FC1`` metres, NaN, infinite, 0 and negative = no reading; ``is_bigendian`` and the
  row ``step`` (padding) are honoured. Each message is a frame, stamped with its header's
  stamp (the bag's receive time when the header's is 0). Another encoding is refused
  (named) on the first message and skipped (counted) on later ones.
- its ``sensor_msgs/CameraInfo`` (default: ``camera_info`` beside the depth topic): the
  intrinsics from K (fx = K[0], fy = K[4], cx = K[2], cy = K[5]) of the first message. A
  distortion model other than ``plumb_bob`` with zero coefficients is noted (not
  applied: a rectified topic such as ``image_depth_rect`` has none).
- the mount from ``/tf_static`` (and ``/tf``): the transform ``base_frame`` -> the
  images' ``header.frame_id`` (an optical frame, REP 103), composed through intermediate
  frames, turned into the project's :class:`~robotapp.common.types.CameraMount`
  (:func:`~robotapp.tools.importers.tf_tree.mount_from_transform`).
- odometry from the odometry topic (``nav_msgs/Odometry``), else the transform
  ``odom_frame`` -> ``base_frame`` in ``/tf``: each frame gets the latest pose at or
  before its stamp (the first pose before that), as (x, y, yaw).
"""

from __future__ import annotations

import bisect
import math
import posixpath
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from robotapp.common.types import Intrinsics, Pose2D
from robotapp.tools.importers.common import (
    FrameSkipped,
    ImportFailure,
    ImportReport,
    IntrinsicsRequest,
    MountRequest,
    RecordingSink,
)
from robotapp.tools.importers.tf_tree import (
    TfBuffer,
    frame_name,
    matrix_from_quaternion,
    mount_from_transform,
    pose2d_from_transform,
)

DEFAULT_DEPTH_TOPIC = "/kinect2/qhd/image_depth_rect"
BAG_SUFFIXES = (".bag", ".db3", ".mcap")
IMAGE_TYPE = "sensor_msgs/msg/Image"
INFO_TYPE = "sensor_msgs/msg/CameraInfo"
ODOM_TYPE = "nav_msgs/msg/Odometry"
TF_TOPICS = ("/tf_static", "/tf")
#: encoding (lower case) -> (numpy type, metres per unit)
DEPTH_ENCODINGS = {"16uc1": ("u2", 0.001), "mono16": ("u2", 0.001), "32fc1": ("f4", 1.0)}


@dataclass(frozen=True)
class BagOptions:
    """The topics and frames to read (module docstring); ``info_topic`` None: the depth
    topic's namespace + ``/camera_info``; ``fps`` None: estimated from the stamps."""

    depth_topic: str = DEFAULT_DEPTH_TOPIC
    info_topic: str | None = None
    odom_topic: str = "/odom"
    base_frame: str = "base_link"
    odom_frame: str = "odom"
    fps: float | None = None

    def camera_info_topic(self) -> str:
        if self.info_topic:
            return self.info_topic
        return posixpath.join(posixpath.dirname(self.depth_topic) or "/", "camera_info")


def is_bag(path: Path) -> bool:
    """Whether ``path`` is a bag: a .bag, .db3 or .mcap file, or a ROS 2 bag folder."""
    if path.is_dir():
        return (path / "metadata.yaml").is_file()
    return path.suffix.lower() in BAG_SUFFIXES


def _reader_path(path: Path) -> Path:
    """A ROS 2 storage file inside a bag folder is read through the folder (its metadata)."""
    ros2_file = path.is_file() and path.suffix in (".db3", ".mcap")
    if ros2_file and (path.parent / "metadata.yaml").is_file():
        return path.parent
    return path


@contextmanager
def open_bag(path: Path) -> Iterator[Any]:
    """The bag, open (a rosbags AnyReader); ImportFailure when it cannot be read."""
    try:
        from rosbags.highlevel import AnyReader, AnyReaderError
        from rosbags.typesys import Stores, get_typestore
    except ImportError:
        raise ImportFailure(
            "reading bags needs rosbags: pip install 'robotapp[ros]' (or pip install rosbags)"
        ) from None
    try:
        reader = AnyReader(
            [_reader_path(path)], default_typestore=get_typestore(Stores.ROS2_HUMBLE)
        )
        reader.open()
    except (AnyReaderError, OSError, ValueError, KeyError) as exc:
        raise ImportFailure(f"{path}: cannot read the bag: {exc}") from None
    try:
        yield reader
    finally:
        reader.close()


def topic_rows(reader: Any) -> list[tuple[str, str, int]]:
    """(topic, message type, message count) of every topic, sorted by topic."""
    return sorted(
        (name, info.msgtype or "(several types)", info.msgcount)
        for name, info in reader.topics.items()
    )


def topic_table(rows: list[tuple[str, str, int]]) -> list[str]:
    """The rows as aligned lines: topic, type, count."""
    if not rows:
        return ["  (no topics)"]
    wide = max(len(r[0]) for r in rows)
    wide_type = max(len(r[1]) for r in rows)
    return [f"  {n:<{wide}}  {t:<{wide_type}}  {c:>7} messages" for n, t, c in rows]


def list_bag(path: Path) -> list[str]:
    """``robotapp import BAG --list``: the topics, their types and message counts."""
    with open_bag(path) as reader:
        rows = topic_rows(reader)
        seconds = reader.duration * 1e-9 if rows else 0.0
    return [f"{path}: {len(rows)} topics, {seconds:.2f} s", *topic_table(rows)]


def _missing(what: str, topic: str, path: Path, rows: list[tuple[str, str, int]]) -> str:
    return "\n".join(
        [f"{path}: no {what} topic {topic!r}; the bag's topics are:", *topic_table(rows)]
    )


def _connections(reader: Any, topic: str) -> list[Any]:
    return [c for c in reader.connections if c.topic == topic]


def stamp_s(header: Any, log_ns: int) -> float:
    """A header's stamp in seconds, the receive time ``log_ns`` when the stamp is 0."""
    stamp = header.stamp
    seconds = float(stamp.sec) + float(stamp.nanosec) * 1e-9
    return seconds if seconds > 0 else log_ns * 1e-9


def decode_depth(msg: Any, name: str) -> np.ndarray:
    """A ``sensor_msgs/Image`` as a (height, width) float32 depth image in metres, 0 = no
    reading; FrameSkipped naming the frame for another encoding or a bad layout."""
    encoding = str(msg.encoding)
    if encoding.lower() not in DEPTH_ENCODINGS:
        raise FrameSkipped(
            f"unsupported encoding {encoding}",
            f"{name}: unsupported image encoding {encoding!r}: a depth image is 16UC1 "
            "(millimetres) or 32FC1 (metres)",
        )
    kind, scale = DEPTH_ENCODINGS[encoding.lower()]
    dtype = np.dtype(kind).newbyteorder(">" if msg.is_bigendian else "<")
    width, height, step = int(msg.width), int(msg.height), int(msg.step)
    row = width * dtype.itemsize
    data = np.asarray(msg.data, dtype=np.uint8).reshape(-1)
    if width == 0 or height == 0:
        raise FrameSkipped("bad image layout", f"{name}: an empty {width}x{height} image")
    if step < row:
        raise FrameSkipped(
            "bad image layout", f"{name}: step {step} bytes < width {width} x {dtype.itemsize}"
        )
    if data.size < step * (height - 1) + row:
        raise FrameSkipped(
            "bad image layout",
            f"{name}: {data.size} data bytes, {height} rows of step {step} need "
            f"{step * (height - 1) + row}",
        )
    padded = np.zeros(step * height, np.uint8)
    padded[: min(data.size, padded.size)] = data[: padded.size]
    rows = np.ascontiguousarray(padded.reshape(height, step)[:, :row])
    values = rows.view(dtype).reshape(height, width)
    with np.errstate(invalid="ignore", over="ignore"):
        depth = values.astype(np.float64) * scale
        depth[~np.isfinite(depth) | (depth < 0)] = 0.0
    return depth.astype(np.float32)


def _distortion_note(info: Any, topic: str) -> str | None:
    model = str(info.distortion_model)
    coefficients = [float(v) for v in _field(info, "d")]
    if model == "plumb_bob" and not any(coefficients):
        return None
    shown = ", ".join(f"{v:g}" for v in coefficients) or "none"
    return (
        f"{topic}: distortion model {model or '(none given)'!r}, coefficients [{shown}]: not "
        "applied (the recording is a pinhole image; use a rectified topic)"
    )


def _field(msg: Any, name: str) -> Any:
    """A CameraInfo array by its ROS 2 name (``k``, ``d``, ``p``), ROS 1's upper case too."""
    return getattr(msg, name) if hasattr(msg, name) else getattr(msg, name.upper())


def intrinsics_of(info: Any) -> Intrinsics:
    """The pinhole intrinsics of a ``sensor_msgs/CameraInfo`` from K."""
    k = [float(v) for v in _field(info, "k")]
    return Intrinsics(int(info.width), int(info.height), k[0], k[4], k[2], k[5])


@dataclass
class Odometry:
    """Poses by stamp; ``at(t)``: the latest at or before t (the first before that)."""

    stamps: list[float] = field(default_factory=list)
    poses: list[Pose2D] = field(default_factory=list)
    early: int = 0

    def add(self, stamp: float, pose: Pose2D) -> None:
        index = bisect.bisect_right(self.stamps, stamp)
        self.stamps.insert(index, stamp)
        self.poses.insert(index, pose)

    def at(self, stamp: float) -> Pose2D:
        index = bisect.bisect_right(self.stamps, stamp) - 1
        if index < 0:
            self.early += 1
        return self.poses[max(index, 0)]


@dataclass
class _Context:
    """What the first pass found: transforms, odometry, the first camera_info."""

    tf: TfBuffer = field(default_factory=TfBuffer)
    odometry: Odometry = field(default_factory=Odometry)
    info: Any = None
    unread: dict[str, str] = field(default_factory=dict)  # topic -> the last error


def _first_pass(reader: Any, options: BagOptions, info_topic: str) -> _Context:
    """Read the transforms, the odometry topic and the first camera_info."""
    context = _Context()
    wanted = [*TF_TOPICS, options.odom_topic, info_topic]
    connections = [c for c in reader.connections if c.topic in wanted]
    for connection, log_ns, raw in reader.messages(connections=connections):
        try:
            _take(context, reader, connection, log_ns, raw, options, info_topic)
        except Exception as exc:  # a message rosbags cannot deserialise, a bad quaternion
            context.unread[connection.topic] = f"{type(exc).__name__}: {exc}"
    return context


def _take(
    context: _Context,
    reader: Any,
    connection: Any,
    log_ns: int,
    raw: bytes,
    options: BagOptions,
    info_topic: str,
) -> None:
    """One message of the first pass into ``context``."""
    topic, msgtype = connection.topic, connection.msgtype
    if topic == info_topic:
        if context.info is None and msgtype == INFO_TYPE:
            context.info = reader.deserialize(raw, msgtype)
        return
    if topic == options.odom_topic:
        if msgtype == ODOM_TYPE:
            msg = reader.deserialize(raw, msgtype)
            p, q = msg.pose.pose.position, msg.pose.pose.orientation
            rotation = matrix_from_quaternion(q.x, q.y, q.z, q.w)
            yaw = math.atan2(rotation[1, 0], rotation[0, 0])
            context.odometry.add(stamp_s(msg.header, log_ns), Pose2D(p.x, p.y, yaw))
        return
    msg = reader.deserialize(raw, msgtype)
    for item in getattr(msg, "transforms", []):
        t, q = item.transform.translation, item.transform.rotation
        context.tf.add(
            item.header.frame_id,
            item.child_frame_id,
            matrix_from_quaternion(q.x, q.y, q.z, q.w),
            np.array([t.x, t.y, t.z]),
            stamp_s(item.header, log_ns),
            static=topic == "/tf_static",
        )


def _mount(
    context: _Context,
    options: BagOptions,
    mount: MountRequest,
    camera_frame: str,
    stamp: float,
    report: ImportReport,
) -> Any:
    """The mount (None: --mount auto), its source in the report."""
    if mount.auto:
        return None
    if mount.given():
        report.mount_from = "--mount-height, --pitch, --roll"
        return mount.mount()
    tf, base = context.tf, frame_name(options.base_frame)
    found = tf.lookup(base, camera_frame, stamp) if camera_frame else None
    if found is None:
        edges = "\n".join(f"  {e}" for e in tf.edges()) or "  (none)"
        raise ImportFailure(
            f"no transform {base} -> {camera_frame or '(the images name no frame)'} in "
            f"/tf_static or /tf; the transforms are:\n{edges}\ngive --base-frame, or the "
            "mount: --mount-height M --pitch DEG --roll DEG, or --mount auto"
        )
    chain = " -> ".join(tf.chain(base, camera_frame) or [])
    where = "/tf_static" if tf.is_static(base, camera_frame) else "/tf at the first frame"
    report.mount_from = f"{where}: {chain}"
    if "optical" not in camera_frame:
        report.note(
            f"the images' frame {camera_frame!r} is taken as an optical frame (z forward, x "
            "right, y down: REP 103)"
        )
    if base != "base_footprint" and "base_footprint" in tf.frames:
        above = tf.lookup("base_footprint", base, stamp)
        if above is not None and abs(above[1][2]) > 1e-3:
            report.note(
                f"{base} is {above[1][2]:.3f} m above base_footprint: the mount height is "
                f"measured from {base}; --base-frame base_footprint measures it from the floor"
            )
    return mount_from_transform(*found)


def _odometry(
    context: _Context, options: BagOptions, rows: list[tuple[str, str, int]], report: ImportReport
) -> Callable[[float], Pose2D]:
    """Each frame's odometry pose by its stamp, the source in the report."""
    topics = {name: kind for name, kind, _ in rows}
    if context.odometry.stamps:
        report.odometry_from = f"{options.odom_topic} ({ODOM_TYPE}), latest at or before each frame"
        return context.odometry.at
    odom, base = frame_name(options.odom_frame), frame_name(options.base_frame)
    if context.tf.chain(odom, base) is not None and not context.tf.is_static(odom, base):
        report.odometry_from = f"/tf {odom} -> {base}, latest at or before each frame"

        def from_tf(stamp: float) -> Pose2D:
            found = context.tf.lookup(odom, base, stamp)
            assert found is not None
            return pose2d_from_transform(*found)

        return from_tf
    if options.odom_topic in topics:
        report.note(f"{options.odom_topic} is {topics[options.odom_topic]}, not {ODOM_TYPE}")
    report.odometry_from = (
        f"none (no {options.odom_topic} and no /tf {odom} -> {base}): every frame at the origin"
    )
    return lambda stamp: Pose2D()


def _first_image(reader: Any, connections: list[Any]) -> tuple[Any, int]:
    for connection, log_ns, raw in reader.messages(connections=connections):
        return reader.deserialize(raw, connection.msgtype), log_ns
    raise ImportFailure(f"{connections[0].topic}: no messages")


@dataclass
class _Plan:
    """How to import: the depth topic's connections, the mount (None: --mount auto), each
    frame's odometry by its stamp, whether the images' header stamps are used, and the
    odometry topic's poses (for the count of frames before the first)."""

    depth: list[Any]
    mount: Any
    odometry_at: Callable[[float], Pose2D]
    header_stamps: bool
    odometry: Odometry


def _setup(
    reader: Any,
    path: Path,
    options: BagOptions,
    intrinsics: IntrinsicsRequest,
    mount: MountRequest,
    report: ImportReport,
) -> _Plan:
    """The plan of the import; the intrinsics and the sources in the report."""
    rows = topic_rows(reader)
    depth = _connections(reader, options.depth_topic)
    if not depth:
        raise ImportFailure(_missing("depth", options.depth_topic, path, rows))
    types = {c.msgtype for c in depth}
    if types != {IMAGE_TYPE}:
        raise ImportFailure(
            f"{options.depth_topic} is {', '.join(sorted(types))}, not {IMAGE_TYPE} (compressed "
            "images are not read: record the raw depth topic)"
        )
    info_topic = options.camera_info_topic()
    context = _first_pass(reader, options, info_topic)
    for topic, error in context.unread.items():
        report.note(f"{topic}: messages that could not be read were left out ({error})")
    first, first_log = _first_image(reader, depth)
    if str(first.encoding).lower() not in DEPTH_ENCODINGS:
        raise ImportFailure(
            f"{options.depth_topic}: unsupported image encoding {first.encoding!r}: a depth "
            "image is 16UC1 (millimetres) or 32FC1 (metres)"
        )
    width, height = int(first.width), int(first.height)
    found, found_from = None, ""
    if context.info is not None:
        found, found_from = intrinsics_of(context.info), f"{info_topic} K"
        if (note := _distortion_note(context.info, info_topic)) is not None:
            report.note(note)
    elif not intrinsics.given():
        raise ImportFailure(
            _missing("camera_info", info_topic, path, rows)
            + "\ngive --info-topic, or the intrinsics: --camera NAME or --fx --fy --cx --cy"
        )
    report.intrinsics, report.intrinsics_from = intrinsics.resolve(width, height, found, found_from)
    header_stamps = stamp_s(first.header, 0) > 0
    report.stamps_from = (
        "the images' header stamps" if header_stamps else "the bag's receive times (header 0)"
    )
    camera_frame = frame_name(first.header.frame_id) or (
        frame_name(context.info.header.frame_id) if context.info is not None else ""
    )
    fixed = _mount(context, options, mount, camera_frame, stamp_s(first.header, first_log), report)
    odometry_at = _odometry(context, options, rows, report)
    return _Plan(depth, fixed, odometry_at, header_stamps, context.odometry)


def import_bag(
    path: Path,
    out: Path,
    options: BagOptions,
    intrinsics: IntrinsicsRequest,
    mount: MountRequest,
    report: ImportReport,
    progress: Callable[[int, int], None] | None = None,
) -> ImportReport:
    """Import the depth topic of the bag ``path`` into the new recording ``out`` (module
    docstring); ImportFailure for bad input, the report filled in."""
    mount.check()
    if options.fps is not None and not (math.isfinite(options.fps) and options.fps > 0):
        raise ImportFailure(f"--fps {options.fps}: expected a positive rate")
    with open_bag(path) as reader:
        plan = _setup(reader, path, options, intrinsics, mount, report)
        report.fps_from = "--fps" if options.fps is not None else report.fps_from
        with RecordingSink(
            out,
            report.intrinsics,
            plan.mount,
            options.fps,
            report,
            source=f"robotapp import: bag {path.resolve()} topic {options.depth_topic}",
            auto_frames=mount.auto_frames,
        ) as sink:
            total = sum(c.msgcount for c in plan.depth)
            intr = report.intrinsics
            for index, (connection, log_ns, raw) in enumerate(
                reader.messages(connections=plan.depth)
            ):
                name = f"{options.depth_topic} message {index}"
                try:
                    msg = reader.deserialize(raw, connection.msgtype)
                    image = decode_depth(msg, name)
                    if image.shape != (intr.height, intr.width):
                        raise FrameSkipped(
                            "wrong image size",
                            f"{name}: {image.shape[1]}x{image.shape[0]}, the intrinsics are "
                            f"{intr.width}x{intr.height}",
                        )
                except FrameSkipped as problem:
                    report.skip(problem)
                    continue
                except Exception as exc:  # a message rosbags cannot deserialise
                    report.skip(FrameSkipped("cannot deserialise", f"{name}: {exc}"))
                    continue
                stamp = stamp_s(msg.header, log_ns) if plan.header_stamps else log_ns * 1e-9
                sink.add(image, stamp, plan.odometry_at(stamp), f"{name} (t {stamp:.3f} s)")
                if progress is not None:
                    progress(index + 1, total)
    if early := plan.odometry.early:
        report.note(f"{early} frames before the first odometry pose took that pose")
    return report
