"""Project recordings with synthetic ground truth, as a labelled data set.

A recording (``docs/recording-format.md``) made by the synthetic world carries, in
each ``frames.jsonl`` line's ``truth`` field, this ground truth (all keys
required; keys not listed are ignored, so later versions may add some)::

    {
      "robot": [x, y, yaw],
      "people": [
        {
          "id": 3,
          "class": "walker",
          "visible_box": [xmin, ymin, xmax, ymax],
          "amodal_box": [xmin, ymin, xmax, ymax],
          "visible_fraction": 0.82,
          "world": [x, y],
          "camera": [x, y, z],
          "in_fov": true
        }
      ]
    }

- ``robot``: the robot's true pose in the world frame (m, m, rad); the line's
  ``odom`` is its odometry.
- ``id``: the person's track id (int), unique within a frame; ``class``: one of
  ``pedestrian, wheelchair, push_wheelchair, crutches, walker``.
- ``visible_box``: integer pixel bounds, inclusive, of the pixels whose rays hit
  the person (``null`` if none); ``amodal_box``: the whole person's projection
  clipped to the image (``null`` if entirely outside the field of view); both
  have xmin <= xmax and ymin <= ymax.
- ``visible_fraction``: visible pixels / pixels the person would cover
  unoccluded, in [0, 1].
- ``world``: the body centre on the floor in the world frame (m); ``camera``: the
  same point in the camera optical frame (x right, y down, z forward; m).
- ``in_fov``: some part of the person projects into the image within range.

:func:`truth_to_json` builds this object from :class:`~robotapp.world.spec.PersonTruth`
values, :func:`truth_from_json` validates and reads it back.

:class:`RecordingDataset` serves such a recording through the
:class:`~robotapp.tools.datasets.annotations.DatasetReader` protocol: every person with a
visible box becomes an :class:`~robotapp.tools.datasets.annotations.Annotation` (box =
visible box, depth = camera z when > 0, track id = id, visible fraction).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from robotapp.common.classes import PERSON_CLASSES
from robotapp.common.types import Pose2D
from robotapp.drivers.playback.recording import FRAMES_FILE, FrameEntry, RecordingReader
from robotapp.tools.datasets.annotations import Annotation, DatasetError, LabelledFrame
from robotapp.world.spec import PersonTruth

_PERSON_KEYS = (
    "id",
    "class",
    "visible_box",
    "amodal_box",
    "visible_fraction",
    "world",
    "camera",
    "in_fov",
)


# -- the truth object ----------------------------------------------------------------------------


def truth_to_json(robot: Pose2D, people: Sequence[PersonTruth]) -> dict[str, Any]:
    """The ``truth`` object of one frame (see the module docstring).

    Raises DatasetError (a ValueError) naming the key of a bad value: a non-finite
    number, an unknown class, a malformed box, a repeated id.
    """

    def box(b: tuple[int, int, int, int] | None) -> list[int] | None:
        return None if b is None else [_as_int(v) for v in b]

    obj = {
        "robot": [float(robot.x), float(robot.y), float(robot.yaw)],
        "people": [
            {
                "id": _as_int(p.id),
                "class": p.cls,
                "visible_box": box(p.visible_box),
                "amodal_box": box(p.amodal_box),
                "visible_fraction": float(p.visible_fraction),
                "world": [float(v) for v in p.world],
                "camera": [float(v) for v in p.camera],
                "in_fov": bool(p.in_fov) if isinstance(p.in_fov, bool | np.bool_) else p.in_fov,
            }
            for p in people
        ],
    }
    truth_from_json(obj)  # validates
    return obj


def _as_int(value: Any) -> Any:
    """An integral number as int (numpy integers included); anything else unchanged."""
    try:
        if not isinstance(value, bool) and int(value) == value:
            return int(value)
    except (TypeError, ValueError, OverflowError):
        pass
    return value


def truth_from_json(obj: Any) -> tuple[Pose2D, list[PersonTruth]]:
    """The robot's true pose and the people of a ``truth`` object, validated.

    Raises DatasetError whose ``key`` names the bad value (``people[2].visible_box``).
    """
    if not isinstance(obj, dict):
        raise DatasetError(f"expected an object with 'robot' and 'people', got {_kind(obj)}")
    x, y, yaw = _numbers(obj, "robot", 3, "")
    people_obj = obj.get("people")
    if not isinstance(people_obj, list):
        raise DatasetError(f"expected a list, got {_kind(people_obj)}", key="people")
    people: list[PersonTruth] = []
    seen: set[int] = set()
    for k, p in enumerate(people_obj):
        prefix = f"people[{k}]."
        if not isinstance(p, dict):
            raise DatasetError(f"expected an object, got {_kind(p)}", key=f"people[{k}]")
        for key in _PERSON_KEYS:
            if key not in p:
                raise DatasetError("missing", key=prefix + key)
        pid = p["id"]
        if isinstance(pid, bool) or not isinstance(pid, int):
            raise DatasetError(f"{pid!r} is not an integer", key=prefix + "id")
        if pid in seen:
            raise DatasetError(f"id {pid} appears twice in the frame", key=prefix + "id")
        seen.add(pid)
        cls = p["class"]
        if cls not in PERSON_CLASSES:
            raise DatasetError(
                f"unknown class {cls!r}; expected one of {PERSON_CLASSES}", key=prefix + "class"
            )
        fraction = p["visible_fraction"]
        if not _is_number(fraction) or not 0.0 <= fraction <= 1.0:
            raise DatasetError(
                f"{fraction!r} is not a number in [0, 1]", key=prefix + "visible_fraction"
            )
        in_fov = p["in_fov"]
        if not isinstance(in_fov, bool):
            raise DatasetError(f"{in_fov!r} is not true or false", key=prefix + "in_fov")
        wx, wy = _numbers(p, "world", 2, prefix)
        cx, cy, cz = _numbers(p, "camera", 3, prefix)
        people.append(
            PersonTruth(
                id=pid,
                cls=cls,
                visible_box=_box(p, "visible_box", prefix),
                amodal_box=_box(p, "amodal_box", prefix),
                visible_fraction=float(fraction),
                world=(wx, wy),
                camera=(cx, cy, cz),
                in_fov=in_fov,
            )
        )
    return Pose2D(x, y, yaw), people


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


def _numbers(obj: dict[str, Any], key: str, count: int, prefix: str) -> list[float]:
    value = obj.get(key)
    if not isinstance(value, list) or len(value) != count or not all(map(_is_number, value)):
        raise DatasetError(f"{value!r} is not a list of {count} finite numbers", key=prefix + key)
    return [float(v) for v in value]


def _box(obj: dict[str, Any], key: str, prefix: str) -> tuple[int, int, int, int] | None:
    value = obj[key]
    if value is None:
        return None
    if (
        not isinstance(value, list)
        or len(value) != 4
        or not all(isinstance(v, int) and not isinstance(v, bool) for v in value)
    ):
        raise DatasetError(
            f"{value!r} is neither null nor [xmin, ymin, xmax, ymax] integers", key=prefix + key
        )
    xmin, ymin, xmax, ymax = value
    if xmin > xmax or ymin > ymax:
        raise DatasetError(f"{value!r} has xmin > xmax or ymin > ymax", key=prefix + key)
    return xmin, ymin, xmax, ymax


def _kind(value: Any) -> str:
    return {dict: "an object", list: "a list", str: "a string", bool: "a boolean"}.get(
        type(value), "null" if value is None else "a number"
    )


# -- the data set --------------------------------------------------------------------------------


class RecordingDataset:
    """A project recording whose frames carry the ground truth above, as a DatasetReader.

    Opening reads the recording (RecordingError, a ValueError naming the file, for
    a bad one) and validates every frame's truth: a frame without ``truth``, or
    with a truth of another shape, raises DatasetError naming ``frames.jsonl``, the
    frame and the key (the built-in sample, :mod:`robotapp.world.sample`, is read). People without a
    visible box, and those whose visible fraction is below
    ``min_visible_fraction``, get no annotation. Frames are named after their PNG
    (``000042``); ``stamp`` is seconds since the recording started, ``odom`` the
    line's odometry. :meth:`truth` gives a frame's full ground truth.
    """

    def __init__(self, path: Path | str, min_visible_fraction: float = 0.0) -> None:
        if not 0.0 <= min_visible_fraction <= 1.0:
            raise ValueError(f"min_visible_fraction {min_visible_fraction!r} is not in [0, 1]")
        self.min_visible_fraction = float(min_visible_fraction)
        self.reader = RecordingReader(path)
        self.path = self.reader.path
        frames_file = self.path / FRAMES_FILE
        truths: list[tuple[Pose2D, list[PersonTruth]]] = []
        for entry in self.reader:
            if entry.truth is None:
                raise DatasetError(
                    f"frame {entry.index} has no ground truth", path=frames_file, key="truth"
                )
            try:
                truths.append(truth_from_json(entry.truth))
            except DatasetError as exc:
                key = "truth." + exc.key if exc.key else "truth"
                raise DatasetError(
                    f"frame {entry.index}: {exc.detail}", path=frames_file, key=key
                ) from None
        self._truths = tuple(truths)

    def __len__(self) -> int:
        return len(self.reader)

    def __iter__(self) -> Iterator[LabelledFrame]:
        return (self[k] for k in range(len(self)))

    def __getitem__(self, index: int) -> LabelledFrame:
        entry = self.reader[index]
        _robot, people = self._truths[index]
        return LabelledFrame(
            name=entry.depth_file.stem,
            intrinsics=self.reader.meta.intrinsics,
            annotations=self._annotations(people),
            odom=entry.odom,
            stamp=entry.stamp,
            depth_file=entry.depth_file,
            _loader=functools.partial(self._load_depth, entry),
        )

    def split_names(self) -> tuple[str, ...]:
        """A recording has no splits: ``()``."""
        return ()

    def frames(self, split: str | None = None) -> Iterator[LabelledFrame]:
        """All frames (``split`` None); any split name raises DatasetError."""
        if split is not None:
            raise DatasetError(f"a recording has no split {split!r}", path=self.path)
        return iter(self)

    def truth(self, index: int) -> tuple[Pose2D, list[PersonTruth]]:
        """Frame ``index``'s ground truth: the robot's true pose and every person."""
        robot, people = self._truths[index]
        return robot, list(people)

    def _annotations(self, people: list[PersonTruth]) -> tuple[Annotation, ...]:
        return tuple(
            Annotation(
                cls=p.cls,
                box=tuple(float(v) for v in p.visible_box),  # type: ignore[arg-type]
                depth_m=p.camera[2] if p.camera[2] > 0 else None,
                track_id=p.id,
                visible_fraction=p.visible_fraction,
            )
            for p in people
            if p.visible_box is not None and p.visible_fraction >= self.min_visible_fraction
        )

    def _load_depth(self, entry: FrameEntry) -> np.ndarray:
        return self.reader.load_depth(entry)
