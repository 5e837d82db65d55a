"""The MobilityAids dataset (Vasquez et al. 2017) on disk: reader and writer.

Layout under one root folder (as the dataset is published); the
reader needs only the depth images, one annotation folder and the calibration::

    camera_calibration.txt          fx, fy, cx, cy as "key = value" lines
    Images_Depth/<name>.png         16-bit greyscale PNG, millimetres, 0 = no reading
    Images_DepthJet/<name>.png      8-bit RGB: depth min-max scaled, OpenCV jet colours
    Annotations_DepthJet/<name>.yml one OpenCV-style YAML file per annotated image
    odometry_TestSet2/<name>.yml    robot odometry of the test set 2 frames
    ImageSets/<set>.txt             frame names, one a line (TrainSet_DepthJet, TestSet1, ...)

Frame names look like ``seq_1468843761.9306272380``: ``seq_<sec>.<fraction>``, the
capture time in seconds with a 10-digit fraction (:func:`frame_name`,
:func:`stamp_from_name`).

An annotation file, exactly as the dataset writes it (values are quoted strings;
``object`` is a list, or a single mapping when there is one object; ``depth`` is
the person's mean camera z in metres, ``-1`` when not labelled; the walker class
is ``walking_frame``)::

    %YAML:1.0
    annotation:
      filename: 'seq_1468843761.9306272380.png'
      object:
      - bndbox: {depth: '2.914', xmax: '647', xmin: '534', ymax: '420', ymin: '67'}
        name: 'pedestrian'
      size: {height: '540', width: '960'}

The reader maps the classes to the project's (``walking_frame`` -> ``walker``;
``person`` is read as ``pedestrian``, the name the authors' conversion tools use).
An image without an annotation file, or whose ``object`` is missing, null or
``[]``, has no objects; ``bndbox.depth`` may be missing (unlabelled, like -1);
``size`` may be missing (the image gives it) and keys it does not know are
ignored. Boxes are ``(xmin, ymin, xmax, ymax)`` pixels as stored.

An odometry file: ``transform: {translation: {x, y, z}, rotation: {x, y, z, w}}``,
the robot's pose in the odometry frame when the frame was taken (other keys, such
as a ROS header, are ignored); the reader gives Pose2D(x, y, yaw of the quaternion).

YAML: :func:`parse_opencv_yaml` reads the files with PyYAML after turning
OpenCV's ``%YAML:1.0`` line into a standard directive; every scalar comes back
as a string (``~``, ``null`` and an empty value as None), and callers convert and
validate numbers. Every problem raises
:class:`~robotapp.tools.datasets.annotations.DatasetError` naming the file and the
line or key.

The writer (:class:`MobilityAidsWriter`) produces this layout from the project's
frames, so the project's own data can be fed to tools made for the dataset and
read back by :class:`MobilityAidsReader`.
"""

from __future__ import annotations

import functools
import math
import os
import re
import struct
import threading
from collections.abc import Iterable, Iterator
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np
import yaml

from robotapp.common.types import Intrinsics, Pose2D
from robotapp.drivers.playback.depth_png import decode_depth, encode_depth_mm, read_depth_png
from robotapp.drivers.playback.errors import RecordingError
from robotapp.perception.detection.colormap import jet_colormap
from robotapp.tools.datasets.annotations import (
    Annotation,
    DatasetError,
    LabelledFrame,
    from_mobilityaids_class,
    to_mobilityaids_class,
)

DEPTH_DIR = "Images_Depth"
DEPTH_JET_DIR = "Images_DepthJet"
ANNOTATIONS_DIR = "Annotations_DepthJet"
ODOMETRY_DIR = "odometry_TestSet2"
IMAGE_SETS_DIR = "ImageSets"
CALIBRATION_FILE = "camera_calibration.txt"

_NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.\-]*")
_STAMPED_NAME = re.compile(r"seq_(\d+)\.(\d+)")
_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
_CALIBRATION_KEYS = ("fx", "fy", "cx", "cy")


# -- frame names ---------------------------------------------------------------------------------


def frame_name(stamp_s: float) -> str:
    """The dataset's name of a frame taken at ``stamp_s`` seconds: ``seq_<sec>.<10 digits>``.

    The fraction is the float's exact value rounded to 10 digits, so
    :func:`stamp_from_name` gives ``stamp_s`` back; but a float cannot hold 10
    decimals of a Unix time (``frame_name(1468843761.9306272380)`` is
    ``'seq_1468843761.9306273460'``): keep a dataset's names as strings, never
    rebuild them from stamps. Raises ValueError for a negative or non-finite stamp.
    """
    stamp = float(stamp_s)
    if not (math.isfinite(stamp) and stamp >= 0):
        raise ValueError(f"stamp {stamp_s!r} must be a finite number >= 0")
    return f"seq_{stamp:.10f}"


def stamp_from_name(name: str) -> float | None:
    """The capture time (s) in a ``seq_<sec>.<fraction>`` name; None for other names."""
    match = _STAMPED_NAME.fullmatch(name)
    return float(f"{match[1]}.{match[2]}") if match else None


def _check_name(name: str, what: str = "frame name") -> str:
    if not isinstance(name, str) or not _NAME.fullmatch(name):
        raise ValueError(f"{what} {name!r} must be letters, digits, '_', '.' or '-'")
    return name


# -- reader --------------------------------------------------------------------------------------


class MobilityAidsReader:
    """A MobilityAids root folder, as labelled depth frames.

    ``image_set`` names a list in ``ImageSets/`` (``"TestSet1"``; a trailing
    ``.txt`` is accepted); None lists every PNG in ``Images_Depth/``, by name.
    ``annotations`` is the annotation folder (``Annotations_DepthJet``, or
    ``Annotations_DepthJet_TestSet2`` for test set 2); ``odometry`` the odometry
    folder, which may be absent (then every frame's ``odom`` is None).

    Opening reads the calibration and the frame list and checks that the folders
    exist; each frame's annotation and odometry files are read as it is iterated,
    and its depth by :meth:`LabelledFrame.load_depth`. A frame's intrinsics are the
    calibration's with the size of its depth PNG (or the annotation's ``size`` when
    the PNG is missing); a ``size`` that disagrees with the PNG is an error.
    Every problem raises DatasetError naming the file and the key or line.
    """

    def __init__(
        self,
        root: Path | str,
        image_set: str | None = None,
        annotations: str = ANNOTATIONS_DIR,
        odometry: str = ODOMETRY_DIR,
    ) -> None:
        self.root = Path(root)
        self.image_set = image_set.removesuffix(".txt") if image_set else None
        self._folders = (annotations, odometry)
        self.annotations_dir = self.root / annotations
        self.odometry_dir = self.root / odometry
        if not self.root.is_dir():
            raise DatasetError("not a folder (the dataset's root)", path=self.root)
        if not self.annotations_dir.is_dir():
            raise DatasetError("missing annotation folder", path=self.annotations_dir)
        self.calibration = read_calibration(self.root / CALIBRATION_FILE)
        if self.image_set is None:
            self.names = _list_pngs(self.root / DEPTH_DIR)
        else:
            self.names = read_image_set(self.root / IMAGE_SETS_DIR / f"{self.image_set}.txt")

    def __len__(self) -> int:
        return len(self.names)

    def __iter__(self) -> Iterator[LabelledFrame]:
        return (self.frame(name) for name in self.names)

    def __getitem__(self, index: int) -> LabelledFrame:
        return self.frame(self.names[index])

    def split_names(self) -> tuple[str, ...]:
        """The image sets in ``ImageSets/`` (file stems, sorted); empty if there is none."""
        folder = self.root / IMAGE_SETS_DIR
        if not folder.is_dir():
            return ()
        return tuple(sorted(p.stem for p in folder.glob("*.txt") if not p.name.startswith(".")))

    def frames(self, split: str | None = None) -> Iterator[LabelledFrame]:
        """The frames of image set ``split`` (same folders), or this reader's own for None."""
        if split is None:
            return iter(self)
        return iter(MobilityAidsReader(self.root, split, *self._folders))

    def frame(self, name: str) -> LabelledFrame:
        """One frame by name (need not be in this reader's list)."""
        depth_file = self.root / DEPTH_DIR / f"{name}.png"
        annotation_file = self.annotations_dir / f"{name}.yml"
        annotations: tuple[Annotation, ...] = ()
        size = None
        if annotation_file.is_file():
            annotations, size = read_annotation_file(annotation_file)
        png_size = _png_size(depth_file)
        if png_size is not None and size is not None and png_size != size:
            raise DatasetError(
                f"is {size[0]}x{size[1]}, but the depth image {depth_file} is "
                f"{png_size[0]}x{png_size[1]}",
                path=annotation_file,
                key="annotation.size",
            )
        if png_size is None and size is None:
            raise DatasetError("missing (and no annotation gives the image size)", path=depth_file)
        width, height = png_size or size  # type: ignore[misc]
        intrinsics = Intrinsics(width, height, *self.calibration)
        odometry_file = self.odometry_dir / f"{name}.yml"
        odom = read_odometry_file(odometry_file) if odometry_file.is_file() else None
        return LabelledFrame(
            name=name,
            intrinsics=intrinsics,
            annotations=annotations,
            odom=odom,
            stamp=stamp_from_name(name),
            depth_file=depth_file,
            _loader=functools.partial(_load_depth, depth_file, intrinsics),
        )


def _load_depth(path: Path, intrinsics: Intrinsics) -> np.ndarray:
    try:
        return decode_depth(read_depth_png(path, intrinsics))
    except RecordingError as exc:
        raise DatasetError(exc.detail, path=path) from None


def _list_pngs(folder: Path) -> tuple[str, ...]:
    if not folder.is_dir():
        raise DatasetError("missing depth image folder", path=folder)
    return tuple(
        sorted(p.stem for p in folder.glob("*.png") if not p.name.startswith(".") and p.is_file())
    )


def _png_size(path: Path) -> tuple[int, int] | None:
    """(width, height) from a PNG's header; None if the file does not exist."""
    try:
        with path.open("rb") as f:
            head = f.read(24)
    except FileNotFoundError:
        return None
    except OSError as exc:
        raise DatasetError(f"cannot be read: {exc.strerror or exc}", path=path) from None
    if len(head) < 24 or head[:8] != _PNG_SIGNATURE or head[12:16] != b"IHDR":
        raise DatasetError("not a PNG file", path=path)
    width, height = struct.unpack(">II", head[16:24])
    if width == 0 or height == 0:
        raise DatasetError("the PNG is empty (0 pixels)", path=path)
    return width, height


def read_image_set(path: Path) -> tuple[str, ...]:
    """The frame names of an ``ImageSets/<set>.txt`` file.

    One name a line; surrounding whitespace, blank lines and a ``.png`` suffix are
    ignored. A bad or repeated name is an error naming the line.
    """
    text = _read_text(path, "missing image set")
    names: list[str] = []
    seen: set[str] = set()
    for number, line in enumerate(text.splitlines(), start=1):
        name = line.strip().removesuffix(".png")
        if not name:
            continue
        if not _NAME.fullmatch(name):
            raise DatasetError(f"{name!r} is not a frame name", path=path, line=number)
        if name in seen:
            raise DatasetError(f"frame {name!r} is listed twice", path=path, line=number)
        seen.add(name)
        names.append(name)
    return tuple(names)


def _read_text(path: Path, missing: str) -> str:
    try:
        return path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise DatasetError(missing, path=path) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise DatasetError(f"cannot be read: {exc}", path=path) from None


# -- calibration ---------------------------------------------------------------------------------

_CALIBRATION_LINE = re.compile(r"\s*([A-Za-z_][\w.]*)\s*[=:]\s*(.*?)\s*[;,]?\s*")


def read_calibration(path: Path) -> tuple[float, float, float, float]:
    """(fx, fy, cx, cy) from a ``camera_calibration.txt``.

    Lines are ``key = value`` (``key: value`` too); keys are case-insensitive, and
    other keys, lines that are no ``key = value`` and ``#`` comments are ignored.
    Missing, repeated with another value or non-numeric fx, fy, cx, cy are errors.
    """
    text = _read_text(path, "missing camera calibration")
    values: dict[str, float] = {}
    for number, raw in enumerate(text.splitlines(), start=1):
        line = raw.split("#", 1)[0]
        if line.lstrip().startswith(("//", ";", "%")):
            continue
        match = _CALIBRATION_LINE.fullmatch(line)
        if not match or match[1].lower() not in _CALIBRATION_KEYS:
            continue
        key = match[1].lower()
        try:
            value = float(match[2])
        except ValueError:
            value = math.nan
        if not math.isfinite(value) or (key in ("fx", "fy") and value <= 0):
            what = "a positive number" if key in ("fx", "fy") else "a number"
            raise DatasetError(f"{match[2]!r} is not {what}", path=path, line=number, key=key)
        if key in values and values[key] != value:
            raise DatasetError(
                f"given twice ({values[key]} and {value})", path=path, line=number, key=key
            )
        values[key] = value
    missing = [k for k in _CALIBRATION_KEYS if k not in values]
    if missing:
        raise DatasetError("missing", path=path, key=", ".join(missing))
    fx, fy, cx, cy = (values[k] for k in _CALIBRATION_KEYS)
    return fx, fy, cx, cy


def format_calibration(intrinsics: Intrinsics) -> str:
    """The text of a ``camera_calibration.txt`` for these intrinsics."""
    i = intrinsics
    values = (i.fx, i.fy, i.cx, i.cy)
    return "".join(
        f"{k} = {_number_text(v)}\n" for k, v in zip(_CALIBRATION_KEYS, values, strict=True)
    )


# -- annotation and odometry files ---------------------------------------------------------------


def read_annotation_file(path: Path) -> tuple[tuple[Annotation, ...], tuple[int, int] | None]:
    """The annotations of one ``<name>.yml`` and its ``annotation.size`` (w, h) if given."""
    doc = parse_opencv_yaml(_read_text(path, "missing annotation file"), path)
    root = _mapping(doc, "annotation", path)
    size = None
    if root.get("size") is not None:
        node = _mapping(root, "size", path, prefix="annotation.")
        size = (
            _integer(node, "width", path, "annotation.size."),
            _integer(node, "height", path, "annotation.size."),
        )
    filename = root.get("filename")
    if filename is not None and not isinstance(filename, str):
        raise DatasetError("expected a file name", path=path, key="annotation.filename")
    objects = root.get("object")
    if objects is None:
        items: list[tuple[str, Any]] = []
    elif isinstance(objects, dict):
        items = [("annotation.object", objects)]
    elif isinstance(objects, list):
        items = [(f"annotation.object[{k}]", obj) for k, obj in enumerate(objects)]
    else:
        raise DatasetError(
            f"{objects!r} is neither a list of objects nor one object",
            path=path,
            key="annotation.object",
        )
    return tuple(_annotation(obj, key, path) for key, obj in items), size


def _annotation(obj: Any, key: str, path: Path) -> Annotation:
    if not isinstance(obj, dict):
        raise DatasetError(f"expected an object (name, bndbox), got {obj!r}", path=path, key=key)
    name = obj.get("name")
    if not isinstance(name, str):
        raise DatasetError(f"{name!r} is not a class name", path=path, key=f"{key}.name")
    try:
        cls = from_mobilityaids_class(name)
    except ValueError as exc:
        raise DatasetError(str(exc), path=path, key=f"{key}.name") from None
    box_key = f"{key}.bndbox"
    box = _mapping(obj, "bndbox", path, prefix=f"{key}.")
    xmin, ymin, xmax, ymax = (
        _float(box, c, path, f"{box_key}.") for c in ("xmin", "ymin", "xmax", "ymax")
    )
    depth: float | None = None
    if box.get("depth") is not None:
        depth = _float(box, "depth", path, f"{box_key}.")
        if depth == -1.0:
            depth = None
        elif depth <= 0:
            raise DatasetError(
                f"{box['depth']!r} is neither a positive depth (m) nor -1 (unlabelled)",
                path=path,
                key=f"{box_key}.depth",
            )
    try:
        return Annotation(cls, (xmin, ymin, xmax, ymax), depth_m=depth)
    except ValueError as exc:
        raise DatasetError(str(exc), path=path, key=box_key) from None


def read_odometry_file(path: Path) -> Pose2D:
    """Pose2D(x, y, yaw) of an odometry ``<name>.yml`` (``transform.translation/rotation``)."""
    doc = parse_opencv_yaml(_read_text(path, "missing odometry file"), path)
    transform = _mapping(doc, "transform", path)
    translation = _mapping(transform, "translation", path, prefix="transform.")
    rotation = _mapping(transform, "rotation", path, prefix="transform.")
    x, y = (_float(translation, k, path, "transform.translation.") for k in ("x", "y"))
    qx, qy, qz, qw = (_float(rotation, k, path, "transform.rotation.") for k in "xyzw")
    norm = math.sqrt(qx * qx + qy * qy + qz * qz + qw * qw)
    if norm < 1e-9:
        raise DatasetError(
            "is not a rotation (a zero quaternion)", path=path, key="transform.rotation"
        )
    qx, qy, qz, qw = qx / norm, qy / norm, qz / norm, qw / norm
    yaw = math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
    return Pose2D(x, y, yaw)


def format_annotation_yaml(
    name: str, width: int, height: int, annotations: Iterable[Annotation]
) -> str:
    """The text of ``Annotations_DepthJet/<name>.yml`` in the dataset's exact form.

    Every value is a single-quoted string; a box coordinate that is a whole number
    is written without decimals (``'647'``), others as the shortest decimal that
    reads back as the same float; a depth of None is ``'-1'``; ``object`` is ``[]``
    for an image without people. Track ids and visible fractions are not stored.
    """
    lines = ["%YAML:1.0", "annotation:", f"  filename: {_quote(name + '.png')}"]
    objects = list(annotations)
    if not objects:
        lines.append("  object: []")
    else:
        lines.append("  object:")
    for a in objects:
        xmin, ymin, xmax, ymax = a.box
        depth = "-1" if a.depth_m is None else _number_text(a.depth_m)
        fields = (
            ("depth", depth),
            ("xmax", _number_text(xmax)),
            ("xmin", _number_text(xmin)),
            ("ymax", _number_text(ymax)),
            ("ymin", _number_text(ymin)),
        )
        lines.append("  - bndbox: {" + ", ".join(f"{k}: {_quote(v)}" for k, v in fields) + "}")
        lines.append(f"    name: {_quote(to_mobilityaids_class(a.cls))}")
    lines.append(f"  size: {{height: {_quote(str(height))}, width: {_quote(str(width))}}}")
    return "\n".join(lines) + "\n"


def format_odometry_yaml(odom: Pose2D) -> str:
    """The text of ``odometry_TestSet2/<name>.yml``: the pose as a transform (plain numbers)."""
    half = odom.yaw / 2.0
    rotation = {"w": math.cos(half), "x": 0.0, "y": 0.0, "z": math.sin(half)}
    translation = {"x": odom.x, "y": odom.y, "z": 0.0}

    def flow(values: dict[str, float]) -> str:
        return "{" + ", ".join(f"{k}: {_float_text(v)}" for k, v in values.items()) + "}"

    return (
        f"%YAML:1.0\ntransform:\n  rotation: {flow(rotation)}\n  translation: {flow(translation)}\n"
    )


def _float_text(value: float) -> str:
    """The shortest decimal of a float, with a '.' so that YAML 1.1 reads it as a float."""
    text = repr(float(value))
    mantissa, e, exponent = text.partition("e")
    if e and "." not in mantissa:
        text = f"{mantissa}.0e{exponent}"
    return text


def _number_text(value: float) -> str:
    value = float(value)
    if value.is_integer() and abs(value) < 1e15:
        return str(int(value))
    return repr(value)


def _quote(text: str) -> str:
    return "'" + text.replace("'", "''") + "'"


def _mapping(node: Any, key: str, path: Path, prefix: str = "") -> dict[str, Any]:
    """``node[key]`` (``key`` may be dotted) as a mapping, else DatasetError."""
    value = node
    for part in key.split("."):
        if not isinstance(value, dict):
            break
        value = value.get(part)
    if not isinstance(value, dict):
        what = "missing" if value is None else f"{value!r} is not a mapping"
        raise DatasetError(what, path=path, key=prefix + key)
    return value


def _float(node: dict[str, Any], key: str, path: Path, prefix: str) -> float:
    value = node.get(key)
    if value is None:
        raise DatasetError("missing", path=path, key=prefix + key)
    try:
        number = float(value) if isinstance(value, str) else math.nan
    except ValueError:
        number = math.nan
    if not math.isfinite(number):
        raise DatasetError(f"{value!r} is not a number", path=path, key=prefix + key)
    return number


def _integer(node: dict[str, Any], key: str, path: Path, prefix: str) -> int:
    number = _float(node, key, path, prefix)
    if not number.is_integer() or number <= 0:
        raise DatasetError(f"{node[key]!r} is not a positive integer", path=path, key=prefix + key)
    return int(number)


# -- writer --------------------------------------------------------------------------------------


class MobilityAidsWriter:
    """Writes frames in the dataset's layout under ``root``; use it as a context manager.

    Opening creates the folders and writes ``camera_calibration.txt`` (an existing
    one must hold the same fx, fy, cx, cy). Each :meth:`write` adds one frame's
    files; existing files are never overwritten. :meth:`write_image_set` writes an
    ``ImageSets/<set>.txt``. With ``depth_jet`` False no ``Images_DepthJet/`` images
    are written. Not thread-safe.
    """

    def __init__(
        self,
        root: Path | str,
        intrinsics: Intrinsics,
        *,
        annotations: str = ANNOTATIONS_DIR,
        odometry: str = ODOMETRY_DIR,
        depth_jet: bool = True,
    ) -> None:
        self.root = Path(root)
        self.intrinsics = intrinsics
        self.depth_jet = depth_jet
        self.annotations_dir = self.root / annotations
        self.odometry_dir = self.root / odometry
        self.closed = False
        folders = [self.root / DEPTH_DIR, self.annotations_dir, self.odometry_dir]
        if depth_jet:
            folders.append(self.root / DEPTH_JET_DIR)
        for folder in folders:
            folder.mkdir(parents=True, exist_ok=True)
        calibration = self.root / CALIBRATION_FILE
        wanted = (intrinsics.fx, intrinsics.fy, intrinsics.cx, intrinsics.cy)
        if calibration.exists():
            if read_calibration(calibration) != wanted:
                raise DatasetError(
                    f"holds another calibration than {wanted}; not overwriting it",
                    path=calibration,
                )
        else:
            _write_atomically(calibration, format_calibration(intrinsics))

    def write(
        self,
        name: str,
        depth_m: np.ndarray,
        annotations: Iterable[Annotation],
        odom: Pose2D | None = None,
    ) -> Path:
        """Write one frame and return its depth PNG's path.

        ``name`` is the frame's name (:func:`frame_name`); ``depth_m`` a (height,
        width) array in metres (stored rounded to mm; 0, NaN, negative and > 65.535 m
        as 0); ``annotations`` the people in it; ``odom`` (optional) the robot's pose.
        The annotation and odometry files are written first and the depth PNG last,
        so an interrupted write leaves no depth image with a missing annotation.
        Raises ValueError for bad arguments, DatasetError if a file exists already.
        """
        if self.closed:
            raise ValueError("the MobilityAids writer is closed")
        _check_name(name)
        depth = np.asarray(depth_m)
        intr = self.intrinsics
        if depth.shape != (intr.height, intr.width):
            raise ValueError(
                f"depth has shape {depth.shape}, the intrinsics say ({intr.height}, {intr.width})"
            )
        objects = list(annotations)
        if not all(isinstance(a, Annotation) for a in objects):
            raise ValueError("annotations must be Annotation objects")
        if odom is not None and not all(math.isfinite(v) for v in (odom.x, odom.y, odom.yaw)):
            raise ValueError(f"odom {odom} must be finite")
        files = {
            "depth": self.root / DEPTH_DIR / f"{name}.png",
            "annotation": self.annotations_dir / f"{name}.yml",
        }
        if odom is not None:
            files["odometry"] = self.odometry_dir / f"{name}.yml"
        if self.depth_jet:
            files["jet"] = self.root / DEPTH_JET_DIR / f"{name}.png"
        for path in files.values():
            if path.exists():
                raise DatasetError("already exists; not overwriting it", path=path)
        units = encode_depth_mm(depth)
        text = format_annotation_yaml(name, intr.width, intr.height, objects)
        _write_atomically(files["annotation"], text)
        if odom is not None:
            _write_atomically(files["odometry"], format_odometry_yaml(odom))
        if self.depth_jet:
            _write_png(files["jet"], depth_jet_image(units))
        _write_png(files["depth"], units)
        return files["depth"]

    def write_image_set(self, set_name: str, frame_names: Iterable[str]) -> Path:
        """Write ``ImageSets/<set_name>.txt`` (one frame name a line) and return its path.

        Replaces an existing list of that name. Raises ValueError for a bad or
        repeated name.
        """
        _check_name(set_name, "image set name")
        names = [_check_name(n) for n in frame_names]
        if len(set(names)) != len(names):
            raise ValueError(f"image set {set_name!r} lists a frame twice")
        folder = self.root / IMAGE_SETS_DIR
        folder.mkdir(parents=True, exist_ok=True)
        path = folder / f"{set_name}.txt"
        _write_atomically(path, "".join(n + "\n" for n in names))
        return path

    def close(self) -> None:
        """Stop accepting frames (every file is complete once its write returns). Idempotent."""
        self.closed = True

    def __enter__(self) -> MobilityAidsWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _tmp_name(path: Path, suffix: str) -> Path:
    """A hidden temporary beside ``path``, unique to this process and thread (writers in
    several processes may share one root)."""
    return path.with_name(f".{path.stem}.{os.getpid()}-{threading.get_ident()}.tmp{suffix}")


def _write_atomically(path: Path, text: str) -> None:
    tmp = _tmp_name(path, path.suffix)
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, path)


@functools.cache
def _open3d() -> ModuleType:
    import open3d

    open3d.utility.set_verbosity_level(open3d.utility.VerbosityLevel.Error)
    return open3d


def _write_png(path: Path, pixels: np.ndarray) -> None:
    """Write a uint16 (h, w) or uint8 (h, w, 3) RGB array as a PNG, via a hidden temporary."""
    o3d = _open3d()
    tmp = _tmp_name(path, ".png")
    image = o3d.geometry.Image(np.ascontiguousarray(pixels))
    if not o3d.io.write_image(str(tmp), image, quality=1):
        tmp.unlink(missing_ok=True)
        raise DatasetError("could not write the PNG (open3d failed)", path=path)
    os.replace(tmp, path)


# -- DepthJet images -----------------------------------------------------------------------------


def depth_jet_image(depth_mm: np.ndarray) -> np.ndarray:
    """The dataset's DepthJet image of a uint16 millimetre depth image: (h, w, 3) uint8 RGB.

    The image is min-max scaled to 0..255 over all its pixels (no-reading 0s
    included), as cv2.normalize(NORM_MINMAX, CV_8U) does, then coloured with
    :func:`jet_colormap` (cv2.applyColorMap(COLORMAP_JET), in RGB order). A
    constant image becomes all 0 (dark blue).
    """
    units = np.asarray(depth_mm)
    if units.dtype != np.uint16 or units.ndim != 2:
        raise ValueError(f"expected a 2-D uint16 array, got {units.dtype} {units.shape}")
    lo, hi = float(units.min()), float(units.max())
    scale = 255.0 * (1.0 / (hi - lo)) if hi > lo else 0.0  # cv::normalize's arithmetic
    shift = 0.0 - lo * scale
    # OpenCV scales in float32 with one rounding (a fused multiply-add).
    s32, h32 = float(np.float32(scale)), float(np.float32(shift))
    scaled = (units.astype(np.float64) * s32 + h32).astype(np.float32)
    index = np.clip(np.rint(scaled), 0, 255).astype(np.uint8)
    return jet_colormap()[index]


# -- YAML ---------------------------------------------------------------------------------------

_OPENCV_DIRECTIVE = re.compile(r"\A\ufeff?%YAML:1\.\d+[ \t]*\r?\n")
_NULLS = frozenset({"", "~", "null", "Null", "NULL"})


def parse_opencv_yaml(text: str, path: Path | str | None = None) -> Any:
    """Parse an OpenCV-style YAML file: nested dicts and lists of strings (None for null).

    OpenCV's first line ``%YAML:1.0`` is not standard YAML; it becomes
    ``%YAML 1.1`` + ``---`` before PyYAML reads the document with its BaseLoader,
    which resolves no implicit types: every scalar stays the string it is in the
    file (the authors' files quote their numbers anyway), and callers convert and
    validate. A syntax error raises DatasetError naming ``path`` and the line.
    """
    body, replaced = _OPENCV_DIRECTIVE.subn("%YAML 1.1\n---\n", text, count=1)
    try:
        doc = yaml.load(body, Loader=yaml.BaseLoader)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        problem = getattr(exc, "problem", None) or str(exc)
        line = None if mark is None else max(1, mark.line + 1 - replaced)  # the file's numbering
        raise DatasetError(f"not valid YAML: {problem}", path=path, line=line) from None
    return _nulls(doc)


def _nulls(node: Any) -> Any:
    if isinstance(node, dict):
        return {k: _nulls(v) for k, v in node.items()}
    if isinstance(node, list):
        return [_nulls(v) for v in node]
    return None if node in _NULLS else node
