"""The common, format-independent view of labelled depth frames.

Evaluation and training read every data source through this view:

- :class:`Annotation`: one labelled person in one image: project class name, box
  ``(xmin, ymin, xmax, ymax)`` in pixels of the depth image (float; the sources
  store inclusive integer pixel bounds), mean camera z (m) or None when
  unlabelled, track id and visible fraction where the source has them.
- :class:`LabelledFrame`: one depth image with its intrinsics, annotations,
  odometry pose and stamp; the depth itself is read only by
  :meth:`LabelledFrame.load_depth` (float32 metres, 0 = no reading).
- :class:`DatasetReader`: the protocol every reader follows (the MobilityAids
  dataset, :mod:`robotapp.tools.datasets.mobilityaids`; project recordings with ground
  truth, :mod:`robotapp.tools.datasets.recording_dataset`).
- :class:`DatasetError`: every problem with a data set's files; it names the file
  and, where known, the line and the key.

Class names are the project's (:data:`PROJECT_CLASSES`: pedestrian, wheelchair,
push_wheelchair, crutches, walker). The MobilityAids files call the walker
``walking_frame``: :func:`to_mobilityaids_class` and :func:`from_mobilityaids_class`
map between the two.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol, runtime_checkable

import numpy as np

from robotapp.common.classes import PERSON_CLASSES
from robotapp.common.types import Intrinsics, Pose2D

#: The project's class names, in the project's order (index + 1 = class id; 0 = background).
PROJECT_CLASSES: tuple[str, ...] = PERSON_CLASSES

#: The MobilityAids dataset's name of each project class.
_TO_MOBILITYAIDS: dict[str, str] = {
    "pedestrian": "pedestrian",
    "wheelchair": "wheelchair",
    "push_wheelchair": "push_wheelchair",
    "crutches": "crutches",
    "walker": "walking_frame",
}
#: MobilityAids names -> project names. ``person`` is read as ``pedestrian`` too: the
#: authors' own conversion tools call that class ``person``.
_FROM_MOBILITYAIDS: dict[str, str] = {v: k for k, v in _TO_MOBILITYAIDS.items()} | {
    "person": "pedestrian"
}
#: The MobilityAids class names, in the project's order.
MOBILITYAIDS_CLASSES: tuple[str, ...] = tuple(_TO_MOBILITYAIDS[c] for c in PROJECT_CLASSES)


class DatasetError(ValueError):
    """A data set's file is missing, malformed or holds a bad value.

    ``str(error)`` is ``"<path>:<line>: <key>: <message>"`` (the parts that are
    known); ``path``, ``line``, ``key`` and ``detail`` (the message alone) hold them.
    """

    def __init__(
        self,
        message: str,
        *,
        path: Path | str | None = None,
        line: int | None = None,
        key: str | None = None,
    ) -> None:
        where = ""
        if path is not None:
            where = f"{path}:{line}: " if line is not None else f"{path}: "
        what = f"{key}: " if key else ""
        super().__init__(where + what + message)
        self.path = Path(path) if path is not None else None
        self.line = line
        self.key = key
        self.detail = message


def to_mobilityaids_class(cls: str) -> str:
    """The MobilityAids name of a project class (``walker`` -> ``walking_frame``)."""
    try:
        return _TO_MOBILITYAIDS[cls]
    except KeyError:
        raise ValueError(f"unknown class {cls!r}; expected one of {PROJECT_CLASSES}") from None


def from_mobilityaids_class(name: str) -> str:
    """The project class of a MobilityAids name (``walking_frame`` -> ``walker``).

    Raises ValueError for an unknown name.
    """
    try:
        return _FROM_MOBILITYAIDS[name]
    except KeyError:
        raise ValueError(
            f"unknown class {name!r}; expected one of {MOBILITYAIDS_CLASSES}"
        ) from None


@dataclass(frozen=True)
class Annotation:
    """One labelled person in one depth image.

    ``cls`` is a project class name (:data:`PROJECT_CLASSES`). ``box`` is
    ``(xmin, ymin, xmax, ymax)`` in pixels, finite, with ``xmin <= xmax`` and
    ``ymin <= ymax``. ``depth_m`` is the mean camera z (m, > 0) of the person, None
    when not labelled. ``track_id`` identifies the person across frames, None where
    the source has no ids (MobilityAids). ``visible_fraction`` in [0, 1] is the share
    of the person that is not occluded, None where unknown. Raises ValueError for a
    bad value.
    """

    cls: str
    box: tuple[float, float, float, float]
    depth_m: float | None = None
    track_id: int | None = None
    visible_fraction: float | None = None

    def __post_init__(self) -> None:
        if self.cls not in PROJECT_CLASSES:
            raise ValueError(f"unknown class {self.cls!r}; expected one of {PROJECT_CLASSES}")
        try:
            box = tuple(float(v) for v in self.box)
        except (TypeError, ValueError):
            raise ValueError(f"box {self.box!r} is not 4 numbers") from None
        if len(box) != 4 or not all(math.isfinite(v) for v in box):
            raise ValueError(f"box {self.box!r} is not 4 finite numbers")
        if box[0] > box[2] or box[1] > box[3]:
            raise ValueError(f"box {self.box!r} has xmin > xmax or ymin > ymax")
        object.__setattr__(self, "box", box)
        if self.depth_m is not None:
            depth = float(self.depth_m)
            if not (math.isfinite(depth) and depth > 0):
                raise ValueError(f"depth_m {self.depth_m!r} must be a positive number or None")
            object.__setattr__(self, "depth_m", depth)
        if self.track_id is not None and (
            isinstance(self.track_id, bool) or not isinstance(self.track_id, int)
        ):
            raise ValueError(f"track_id {self.track_id!r} must be an integer or None")
        if self.visible_fraction is not None:
            fraction = float(self.visible_fraction)
            if not 0.0 <= fraction <= 1.0:
                raise ValueError(f"visible_fraction {self.visible_fraction!r} is not in [0, 1]")
            object.__setattr__(self, "visible_fraction", fraction)


@dataclass(frozen=True)
class LabelledFrame:
    """One labelled depth image.

    ``name`` identifies the frame within its source (a MobilityAids frame name like
    ``seq_1468843761.9306272380``, a recording's PNG stem like ``000042``).
    ``intrinsics`` is the pinhole model of the depth image (its width and height are
    the image's). ``odom`` is the robot's odometry pose, None where the source has
    none; ``stamp`` the time in seconds (the source's clock), None where unknown.
    ``depth_file`` is the depth PNG, if the source has one. The depth is read by
    :meth:`load_depth`.
    """

    name: str
    intrinsics: Intrinsics
    annotations: tuple[Annotation, ...]
    odom: Pose2D | None = None
    stamp: float | None = None
    depth_file: Path | None = None
    _loader: Callable[[], np.ndarray] | None = field(default=None, repr=False, compare=False)

    def load_depth(self) -> np.ndarray:
        """The depth as a float32 (height, width) array in metres, 0 = no reading.

        Reads the file each call. Raises the source's error (a ValueError naming the
        file) for a missing or broken image.
        """
        if self._loader is None:
            raise DatasetError(f"frame {self.name!r} has no depth image")
        return self._loader()


@runtime_checkable
class DatasetReader(Protocol):
    """What evaluation and training need of a data source.

    ``len()`` and iteration give the reader's frames, in order. ``split_names()``
    names the subsets the source defines (MobilityAids image sets; empty where
    there are none); ``frames(split)`` iterates one of them, ``frames(None)`` the
    same frames as iteration. An unknown split raises DatasetError.
    """

    def __len__(self) -> int: ...

    def __iter__(self) -> Iterator[LabelledFrame]: ...

    def split_names(self) -> tuple[str, ...]: ...

    def frames(self, split: str | None = None) -> Iterator[LabelledFrame]: ...
