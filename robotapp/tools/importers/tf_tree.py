"""ROS transforms (``/tf_static``, ``/tf``) as a small buffer, and the camera mount from them.

A transform ``parent -> child`` (a ``geometry_msgs/TransformStamped`` with
``header.frame_id`` = parent, ``child_frame_id`` = child) is the child frame's pose in the
parent: p_parent = R p_child + t. :class:`TfBuffer` keeps the static ones and the
time-stamped ones of every edge and composes a chain between any two frames of one tree
(up from the source to the common ancestor, down to the target); each time-stamped edge
takes its latest value at or before the time asked for (its first value before that).

:func:`mount_from_transform` turns the pose of a camera's optical frame in the base frame
(REP 103: optical z forward, x right, y down) into the project's
:class:`~robotapp.common.types.CameraMount`, whose rotation is
R_bo = Rz(yaw) Ry(pitch) Rx(roll) B (:mod:`robotapp.common.geometry`): with
M = R_bo B^T = Rz(yaw) Ry(pitch) Rx(roll), yaw = atan2(M10, M00),
pitch = atan2(-M20, hypot(M00, M10)), roll = atan2(M21, M22), and (x, y, z) = t.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass, field

import numpy as np

from robotapp.common.geometry import BASE_FROM_OPTICAL
from robotapp.common.types import CameraMount, Pose2D


def matrix_from_quaternion(x: float, y: float, z: float, w: float) -> np.ndarray:
    """The (3, 3) rotation of a quaternion (x, y, z, w), normalised first; ValueError for
    a zero or non-finite quaternion."""
    q = np.array([x, y, z, w], dtype=np.float64)
    norm = float(np.linalg.norm(q))
    if not math.isfinite(norm) or norm < 1e-12:
        raise ValueError(f"quaternion {tuple(q)} is not a rotation")
    x, y, z, w = q / norm
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def quaternion_from_matrix(rotation: np.ndarray) -> tuple[float, float, float, float]:
    """(x, y, z, w) of a (3, 3) rotation matrix, w >= 0 (Shepperd's method)."""
    m = np.asarray(rotation, dtype=np.float64)
    trace = m[0, 0] + m[1, 1] + m[2, 2]
    if trace > 0:
        s = 2.0 * math.sqrt(1.0 + trace)
        q = ((m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, s / 4)
    elif m[0, 0] >= m[1, 1] and m[0, 0] >= m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        q = (s / 4, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s, (m[2, 1] - m[1, 2]) / s)
    elif m[1, 1] >= m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
        q = ((m[0, 1] + m[1, 0]) / s, s / 4, (m[1, 2] + m[2, 1]) / s, (m[0, 2] - m[2, 0]) / s)
    else:
        s = 2.0 * math.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
        q = ((m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, s / 4, (m[1, 0] - m[0, 1]) / s)
    sign = -1.0 if q[3] < 0 else 1.0
    return (sign * q[0], sign * q[1], sign * q[2], sign * q[3])


def mount_from_transform(rotation: np.ndarray, translation: np.ndarray) -> CameraMount:
    """The :class:`CameraMount` of an optical frame whose pose in the base frame is
    (``rotation``, ``translation``): p_base = R p_opt + t (module docstring)."""
    m = np.asarray(rotation, dtype=np.float64) @ BASE_FROM_OPTICAL.T
    yaw = math.atan2(m[1, 0], m[0, 0])
    pitch = math.atan2(-m[2, 0], math.hypot(m[0, 0], m[1, 0]))
    roll = math.atan2(m[2, 1], m[2, 2])
    x, y, z = (float(v) for v in translation)
    return CameraMount(x=x, y=y, z=z, roll=roll, pitch=pitch, yaw=yaw)


def pose2d_from_transform(rotation: np.ndarray, translation: np.ndarray) -> Pose2D:
    """The planar pose (x, y, yaw about z) of a 3-D pose."""
    return Pose2D(
        float(translation[0]), float(translation[1]), math.atan2(rotation[1, 0], rotation[0, 0])
    )


def frame_name(name: str) -> str:
    """A tf frame name without ROS 1's leading slash."""
    return name.strip().lstrip("/")


@dataclass
class _Edge:
    parent: str
    static: bool
    stamps: list[float] = field(default_factory=list)
    transforms: list[tuple[np.ndarray, np.ndarray]] = field(default_factory=list)

    def at(self, stamp: float | None) -> tuple[np.ndarray, np.ndarray]:
        if self.static or stamp is None or len(self.stamps) == 1:
            return self.transforms[-1] if self.static else self.transforms[0]
        index = bisect.bisect_right(self.stamps, stamp) - 1
        return self.transforms[max(index, 0)]


class TfBuffer:
    """The transforms of a bag: ``add`` them, then ``lookup`` a chain of them."""

    def __init__(self) -> None:
        self._edges: dict[str, _Edge] = {}

    def add(
        self,
        parent: str,
        child: str,
        rotation: np.ndarray,
        translation: np.ndarray,
        stamp: float,
        static: bool,
    ) -> None:
        """One transform parent -> child at ``stamp`` (s); a static one replaces an
        earlier static one and wins over time-stamped ones of the same child."""
        parent, child = frame_name(parent), frame_name(child)
        edge = self._edges.get(child)
        if edge is not None and edge.static and not static:
            return  # the static tree wins
        if edge is None or edge.static != static or edge.parent != parent:
            edge = self._edges[child] = _Edge(parent, static)
        value = (np.asarray(rotation, np.float64), np.asarray(translation, np.float64))
        if static:
            edge.stamps, edge.transforms = [stamp], [value]
            return
        index = bisect.bisect_right(edge.stamps, stamp)
        edge.stamps.insert(index, stamp)
        edge.transforms.insert(index, value)

    @property
    def frames(self) -> list[str]:
        """Every frame named, sorted."""
        return sorted({*self._edges, *(e.parent for e in self._edges.values())})

    def edges(self) -> list[str]:
        """``parent -> child`` of every edge (static or time-stamped), sorted."""
        return sorted(
            f"{e.parent} -> {child}{'' if e.static else ' (tf)'}"
            for child, e in self._edges.items()
        )

    def _up(self, frame: str) -> list[str]:
        """``frame`` and its ancestors, nearest first."""
        chain = [frame]
        while chain[-1] in self._edges and len(chain) <= len(self._edges):
            chain.append(self._edges[chain[-1]].parent)
        return chain

    def _path(self, target: str, source: str) -> tuple[str, list[str], list[str]] | None:
        """(the common ancestor, the frames from ``source`` up to it, from ``target`` up to
        it, the ancestor left out of both), None when they are not in one tree."""
        up_source, up_target = self._up(frame_name(source)), self._up(frame_name(target))
        common = next((f for f in up_source if f in up_target), None)
        if common is None:
            return None
        return common, up_source[: up_source.index(common)], up_target[: up_target.index(common)]

    def chain(self, target: str, source: str) -> list[str] | None:
        """The frames from ``target`` to ``source`` (both included), None when they are not
        in one tree."""
        path = self._path(target, source)
        if path is None:
            return None
        common, from_source, from_target = path
        return [*from_target, common, *reversed(from_source)]

    def is_static(self, target: str, source: str) -> bool:
        """Whether the chain target -> source uses static edges only."""
        path = self._path(target, source)
        return path is not None and all(self._edges[f].static for f in [*path[1], *path[2]])

    def lookup(
        self, target: str, source: str, stamp: float | None = None
    ) -> tuple[np.ndarray, np.ndarray] | None:
        """(R, t) with p_target = R p_source + t at ``stamp`` (None: each time-stamped edge
        at its first value), or None when the frames are not connected."""
        path = self._path(target, source)
        if path is None:
            return None
        _, from_source, from_target = path

        def to_common(frames: list[str]) -> tuple[np.ndarray, np.ndarray]:
            rotation, translation = np.eye(3), np.zeros(3)
            for frame in frames:  # p_parent = r p_frame + t, nearest first
                r, t = self._edges[frame].at(stamp)
                rotation, translation = r @ rotation, r @ translation + t
            return rotation, translation

        r_cs, t_cs = to_common(from_source)  # p_common = r_cs p_source + t_cs
        r_ct, t_ct = to_common(from_target)
        return r_ct.T @ r_cs, r_ct.T @ (t_cs - t_ct)
