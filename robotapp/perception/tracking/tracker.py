"""Multi-person tracking: a Kalman filter and an HMM per person (paper III-C).

Per frame t with stamp s_t (dt = s_t - s_t-1, 0 on the first frame):

1. **Predict** every track's filterpy ``KalmanFilter`` with the constant-velocity
   model on the world floor, state x = (x, y, vx, vy):
   F = [[I, dt I], [0, I]], Q = q [[dt^4/4 I, dt^3/2 I], [dt^3/2 I, dt^2 I]]
   (q = ``acceleration_var`` of the parameter file).
2. **Associate**: for track i and detection j (floor position z_j with covariance
   R_j, the parameter file's radial/lateral R rotated to the detection's bearing),
   the squared Mahalanobis distance d_ij^2 = v^T S^-1 v, v = z_j - H x_i,
   S = H P_i H^T + R_j. Pairs with d^2 > ``gate_chi2`` (or farther than
   ``euclidean_gate_m``) are forbidden; ``scipy.optimize.linear_sum_assignment``
   picks the pairs of least total d^2 - strictly one detection per track and one
   track per detection.
3. **Update**: a matched track gets the KF update with z_j and the HMM step with the
   detection's class c_j. An unmatched track keeps its prediction; its HMM gets the
   observation "background" if it is in the field of view
   (:class:`~robotapp.perception.tracking.field_of_view.FieldOfView`, from the frame's
   intrinsics, mount and odometry: the whole body between the image's edges) and not
   hidden, and the transition only if it is outside the view (or cut by its edge:
   the detector cannot be expected to fire) or hidden behind something nearer in
   the depth image
   (``is_occluded``: most depth samples inside its expected box are nearer than it
   by ``occlusion_margin_m``; a person behind another is not evidence of
   background, the same reasoning as for leaving the view).
4. **Delete** (into a new list, never while iterating): both position standard
   deviations above ``delete_sigma_m``, or p(background) above ``delete_background``.
5. **Start** a track for each unmatched detection that is not within
   ``min_separation_m`` of a track (older or started this frame): x = (z_j, 0, 0),
   P = diag(R_j, sigma_v^2 I), b_1 = eta * prior * M[:, c_j]. No minimum speed: people
   who stand still are tracked like anyone else.

Tracks are reported from ``report_min_age`` frames of age on. A frame stamped
before the previous one (a replay that starts over) resets the tracker. The HMM transition
T of the parameter file holds per frame at its ``frame_rate_hz`` f0; for a frame
interval dt it is rescaled to first order, T(dt) = I + k (T - I) with k = dt f0
(capped so that the diagonal stays >= 0), and each observation's likelihood is
tempered to M[:, c]^w with w = min(1, dt f0) (:mod:`robotapp.perception.tracking.hmm`), so a
faster camera neither drifts beliefs faster nor counts correlated frames as
independent evidence.
"""

from __future__ import annotations

import dataclasses
import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from filterpy.common import Q_discrete_white_noise
from filterpy.kalman import KalmanFilter
from scipy.optimize import linear_sum_assignment

from robotapp.common.geometry import rot_2d, world_from_optical
from robotapp.common.options import option
from robotapp.common.types import DepthFrame
from robotapp.perception.detection.types import Detection
from robotapp.perception.tracking.field_of_view import (
    FieldOfView,
    FloorProjector,
    empty_side_columns,
)
from robotapp.perception.tracking.params import (
    TrackingParams,
    generic_params,
    params_file_problem,
)
from robotapp.perception.types import TrackedPerson

log = logging.getLogger(__name__)

_H = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0]])
_FORBIDDEN = 1e9


@dataclass
class TrackerConfig:
    """``[tracking]``: the people tracker (robotapp/perception/tracking/tracker.py)."""

    params: str = option(
        "",
        "tracking parameter file from `robotapp estimate-params` (empty = generic defaults; "
        '"shipped" = the parameters estimated for the shipped detector)',
        path="file",
        shipped="tracking-params",
        check=params_file_problem,
    )
    gate_chi2: float = option(
        5.991,
        "Mahalanobis gate on d^2 (chi-square, 2 dof: 5.991 = 95 %, 9.21 = 99 %)",
        min=0.0,
        min_exclusive=True,
    )
    euclidean_gate_m: float = option(
        1.0, "also forbid pairs farther apart than this (0 = no Euclidean gate)", min=0.0
    )
    min_separation_m: float = option(
        0.5, "no new track within this distance of an existing one", min=0.0
    )
    delete_sigma_m: float = option(
        1.0,
        "delete a track when both position standard deviations exceed this (the authors: "
        "3 m; at the 1 m Euclidean gate a vaguer track cannot be re-associated reliably)",
        min=0.01,
    )
    delete_background: float = option(
        0.8, "delete a track when p(background) exceeds this", min=0.0, max=1.0
    )
    report_min_age: int = option(2, "report tracks from this many frames of age on", min=1)
    initial_speed_sigma_mps: float = option(
        1.0, "standard deviation of a new track's velocity (it starts at rest)", min=0.01
    )
    min_range_m: float = option(0.5, "field of view: nearest depth the camera measures", min=0.0)
    max_range_m: float = option(
        8.0, "field of view: farthest depth at which people are detected", min=0.1
    )
    edge_band_fraction: float = option(
        0.0,
        "field of view: at least this fraction of the image width at each side is out of "
        "view; the columns without depth at the sides are measured on each frame (the "
        "Kinect v2 registered qHD's bands: 100 px of 960), so 0 follows the camera",
        min=0.0,
        max=0.45,
    )
    body_half_width_m: float = option(
        0.25, "field of view: half a body's width (the whole body must be in view)", min=0.0
    )
    occlusion_margin_m: float = option(
        0.5, "a depth sample this much nearer than a track hides it", min=0.0
    )
    occlusion_fraction: float = option(
        0.5,
        "a track is hidden when more than this fraction of its samples are nearer",
        min=0.0,
        max=1.0,
    )


class Track:
    """One tracked person's filters and bookkeeping (internal to :class:`Tracker`)."""

    __slots__ = (
        "age",
        "belief",
        "box",
        "in_fov",
        "kf",
        "last_label",
        "last_score",
        "matched",
        "occluded",
        "offsets",
        "since_match",
        "track_id",
    )  # fmt: skip

    def __init__(self, track_id: int, kf: KalmanFilter, belief: np.ndarray, det: Detection) -> None:
        self.track_id = track_id
        self.kf = kf
        self.belief = belief
        self.age = 1
        self.since_match = 0
        self.matched = True
        self.in_fov = True
        self.occluded = False
        self.offsets: np.ndarray | None = None  # box - floor point projection, times Z
        self.box: tuple[float, float, float, float] | None = tuple(det.box)
        self.last_label = det.label
        self.last_score = det.score

    @property
    def position(self) -> np.ndarray:
        return self.kf.x[:2, 0]

    def sigmas(self) -> tuple[float, float]:
        return math.sqrt(self.kf.P[0, 0]), math.sqrt(self.kf.P[1, 1])


class Tracker:
    """Kalman filter + Hungarian association + HMM per person (module docstring).

    Plain class, no asyncio: :meth:`update` once per frame, in stamp order.
    """

    def __init__(
        self, config: TrackerConfig | None = None, params: TrackingParams | None = None
    ) -> None:
        self.tracks: list[Track] = []
        self._next_id = 1
        self._stamp: float | None = None
        self.reconfigure(config or TrackerConfig(), params)

    def reconfigure(self, config: TrackerConfig, params: TrackingParams | None = None) -> None:
        """New options (and parameters: given, or read from ``config.params``); the
        tracks are kept (a parameter change never wipes them)."""
        if params is None:
            params = TrackingParams.load(config.params) if config.params else generic_params()
        self.config = config
        self.params = params
        self._transition_cache: dict[float, np.ndarray] = {}

    def reset(self) -> None:
        """Forget every track (a new recording, a jump in odometry)."""
        self.tracks = []
        self._stamp = None

    # -- the model ----------------------------------------------------------------------------
    def transition(self, dt: float) -> np.ndarray:
        """T(dt) = I + k (T - I), k = dt f0 capped so that the diagonal stays >= 0."""
        key = round(dt, 4)
        cached = self._transition_cache.get(key)
        if cached is not None:
            return cached
        t = self.params.hmm.transition
        eye = np.eye(len(t))
        leave = np.max(1.0 - np.diag(t))
        k = max(0.0, dt * self.params.frame_rate_hz)
        if leave > 0:
            k = min(k, 1.0 / leave)
        out = eye + k * (t - eye)
        if len(self._transition_cache) > 64:
            self._transition_cache.clear()
        self._transition_cache[key] = out
        return out

    def observation_cov(self, det_world: np.ndarray, frame: DepthFrame) -> np.ndarray:
        """R_j = Rot(theta) R_cam Rot(theta)^T with theta the bearing of the detection
        from the camera in the world frame (radial, lateral) -> (x, y)."""
        return self._observation_covs(np.asarray(det_world, float).reshape(1, 2), frame)[0]

    def _new_filter(self, z: np.ndarray, r: np.ndarray) -> KalmanFilter:
        kf = KalmanFilter(dim_x=4, dim_z=2)
        kf.x = np.array([[z[0]], [z[1]], [0.0], [0.0]])
        kf.P = np.zeros((4, 4))
        kf.P[:2, :2] = r
        kf.P[2, 2] = kf.P[3, 3] = self.config.initial_speed_sigma_mps**2
        kf.H = _H.copy()
        kf.R = r
        kf.inv = _inv2  # S is 2 x 2: the closed form, not numpy's general inverse
        return kf

    # -- one frame ----------------------------------------------------------------------------
    def update(
        self, detections: Sequence[Detection], frame: DepthFrame
    ) -> tuple[TrackedPerson, ...]:
        """Track the frame's detections (module docstring); returns the reported tracks."""
        cfg = self.config
        if self._stamp is not None and frame.stamp < self._stamp:
            log.info(
                "frame stamp %.3f s is before the last one (%.3f s): tracks reset",
                frame.stamp,
                self._stamp,
            )
            self.reset()
        dt = 0.0 if self._stamp is None else frame.stamp - self._stamp
        self._stamp = frame.stamp
        if dt > 0:
            f = np.eye(4)
            f[0, 2] = f[1, 3] = dt
            q = Q_discrete_white_noise(
                dim=2, dt=dt, var=self.params.acceleration_var, block_size=2, order_by_dim=False
            )
            for tr in self.tracks:
                tr.kf.predict(F=f, Q=q)
        for tr in self.tracks:
            tr.age += 1
        dets = [d for d in detections if np.all(np.isfinite(d.position_world))]
        z = np.array([d.position_world for d in dets], dtype=np.float64).reshape(-1, 2)
        r = self._observation_covs(z, frame)
        projector = FloorProjector(frame.intrinsics, frame.mount, frame.odom)
        det_px = np.column_stack(projector.pixels(z)) if len(z) else np.zeros((0, 3))
        pairs = self._associate(z, r)
        matched_tracks = {i for i, _ in pairs}
        matched_dets = {j for _, j in pairs}
        hmm = self.params.hmm
        # box offsets of every detection at once: (box - (u, v, u, v)) * Z
        det_off = np.full((len(dets), 4), np.nan)
        if dets:
            ok = np.isfinite(det_px[:, 0]) & (det_px[:, 2] > 0)
            boxes = np.array([d.box for d in dets], dtype=np.float64)
            uv = det_px[:, [0, 1, 0, 1]]
            det_off[ok] = (boxes[ok] - uv[ok]) * det_px[ok, 2:3]
        observed = np.full(len(self.tracks), -1)  # HMM observation per track, -1 = none
        for i, j in pairs:
            tr, det = self.tracks[i], dets[j]
            tr.kf.update(z[j].reshape(2, 1), R=r[j])
            observed[i] = det.label
            tr.matched, tr.since_match, tr.occluded, tr.in_fov = True, 0, False, True
            tr.last_label, tr.last_score = det.label, det.score
            tr.offsets = det_off[j] if np.isfinite(det_off[j, 0]) else None
        if self.tracks:  # where everyone is in the image now (one transform per frame)
            u, v, zc = projector.pixels(np.array([tr.position for tr in self.tracks]))
            self._move_boxes(u, v, zc)
            fov = self._fov(frame)
            whole = fov.contains_pixels(u, zc)  # the whole body in view: detectable
            centre = dataclasses.replace(fov, body_half_width_m=0.0).contains_pixels(u, zc)
            for k, tr in enumerate(self.tracks):
                if k in matched_tracks:
                    continue
                tr.matched = False
                tr.since_match += 1
                tr.in_fov = bool(centre[k])
                tr.occluded = bool(whole[k]) and self._hidden(tr.box, float(zc[k]), frame.depth)
                if whole[k] and not tr.occluded:
                    observed[k] = 0  # in view, not hidden, not detected: "background"
            self._hmm_step(observed, dt)
        self.tracks = [tr for tr in self.tracks if not self._dead(tr)]
        for j, det in enumerate(dets):
            if j in matched_dets:
                continue
            if self.tracks and cfg.min_separation_m > 0:
                existing = np.array([tr.position for tr in self.tracks])
                if np.min(np.hypot(*(existing - z[j]).T)) < cfg.min_separation_m:
                    continue
            tr = Track(self._next_id, self._new_filter(z[j], r[j]), hmm.start(det.label), det)
            tr.offsets = det_off[j] if np.isfinite(det_off[j, 0]) else None
            self._next_id += 1
            self.tracks.append(tr)
        return tuple(self._report(tr) for tr in self.tracks if tr.age >= cfg.report_min_age)

    def _hmm_step(self, observed: np.ndarray, dt: float) -> None:
        """Every track's class HMM in one :meth:`ClassModel.step`:
        b = eta * M^w[:, c] * (T(dt)^T b), w = min(1, dt f0), or only T(dt)^T b where
        ``observed`` is -1."""
        beliefs = self.params.hmm.step(
            np.array([tr.belief for tr in self.tracks]),
            observed,
            self.transition(dt),
            min(1.0, dt * self.params.frame_rate_hz),
        )
        for tr, b in zip(self.tracks, beliefs, strict=True):
            tr.belief = b

    def _move_boxes(self, u: np.ndarray, v: np.ndarray, zc: np.ndarray) -> None:
        """Each track's last box moved to its floor pixel (u, v) at depth Z:
        (u, v, u, v) + offsets / Z (None without offsets or behind the camera)."""
        offsets = np.array(
            [tr.offsets if tr.offsets is not None else (np.nan,) * 4 for tr in self.tracks]
        )
        with np.errstate(divide="ignore", invalid="ignore"):
            boxes = np.column_stack([u, v, u, v]) + offsets / zc[:, None]
        valid = np.all(np.isfinite(boxes), axis=1) & (zc > 0)
        for tr, box, ok in zip(self.tracks, boxes.tolist(), valid, strict=True):
            tr.box = tuple(box) if ok else None

    def _observation_covs(self, z: np.ndarray, frame: DepthFrame) -> np.ndarray:
        """(D, 2, 2): :meth:`observation_cov` of each detection, vectorised."""
        if not len(z):
            return np.zeros((0, 2, 2))
        camera = world_from_optical(frame.odom, frame.mount)[1]  # the optical centre c
        rot = rot_2d(np.arctan2(z[:, 1] - camera[1], z[:, 0] - camera[0]))  # (D, 2, 2)
        return rot @ self.params.observation_cov @ np.swapaxes(rot, 1, 2)

    def _associate(self, z: np.ndarray, r: np.ndarray) -> list[tuple[int, int]]:
        """Hungarian pairs (track index, detection index) within the gates."""
        if not self.tracks or not len(z):
            return []
        x = np.array([tr.kf.x[:2, 0] for tr in self.tracks])  # (T, 2)
        p = np.array([tr.kf.P[:2, :2] for tr in self.tracks])  # (T, 2, 2)
        v = z[None, :, :] - x[:, None, :]  # (T, D, 2)
        s = p[:, None] + r[None]  # (T, D, 2, 2): S = H P H^T + R
        det = s[..., 0, 0] * s[..., 1, 1] - s[..., 0, 1] * s[..., 1, 0]
        # v^T S^-1 v with the 2x2 inverse written out
        d2 = (
            s[..., 1, 1] * v[..., 0] ** 2
            - (s[..., 0, 1] + s[..., 1, 0]) * v[..., 0] * v[..., 1]
            + s[..., 0, 0] * v[..., 1] ** 2
        ) / det
        allowed = d2 <= self.config.gate_chi2
        if self.config.euclidean_gate_m > 0:
            allowed &= np.hypot(v[..., 0], v[..., 1]) <= self.config.euclidean_gate_m
        if not allowed.any():
            return []
        cost = np.where(allowed, d2, _FORBIDDEN)
        rows, cols = linear_sum_assignment(cost)
        return [(int(i), int(j)) for i, j in zip(rows, cols, strict=True) if allowed[i, j]]

    def _fov(self, frame: DepthFrame) -> FieldOfView:
        c = self.config
        return FieldOfView(
            frame.intrinsics, frame.mount, frame.odom, c.min_range_m, c.max_range_m,
            c.edge_band_fraction, c.body_half_width_m, empty_side_columns(frame.depth),
        )  # fmt: skip

    def _dead(self, tr: Track) -> bool:
        sx, sy = tr.sigmas()
        too_vague = sx > self.config.delete_sigma_m and sy > self.config.delete_sigma_m
        return too_vague or float(tr.belief[0]) > self.config.delete_background

    def _hidden(self, box: tuple[float, ...] | None, zc: float, depth: np.ndarray) -> bool:
        """Most valid depth samples in the central part of the track's expected box are
        nearer than the track by ``occlusion_margin_m`` (about 12 x 12 samples)."""
        if box is None:
            return False
        h, w = depth.shape[:2]
        x1, y1, x2, y2 = box
        cx, bw, bh = 0.5 * (x1 + x2), x2 - x1, y2 - y1
        c0, c1 = int(max(0, cx - 0.25 * bw)), int(min(w, cx + 0.25 * bw + 1))
        r0, r1 = int(max(0, y1 + 0.15 * bh)), int(min(h, y1 + 0.6 * bh + 1))
        if c1 <= c0 or r1 <= r0:
            return False
        step = max(1, int(min(c1 - c0, r1 - r0) // 12))
        patch = depth[r0:r1:step, c0:c1:step]
        valid = patch[np.isfinite(patch) & (patch > 0)]
        if valid.size == 0:
            return False
        nearer = np.count_nonzero(valid < zc - self.config.occlusion_margin_m)
        return bool(nearer > self.config.occlusion_fraction * valid.size)

    # -- output ---------------------------------------------------------------------------------
    @staticmethod
    def _report(tr: Track) -> TrackedPerson:
        x, p = tr.kf.x[:, 0], tr.kf.P
        return TrackedPerson(
            track_id=tr.track_id,
            position=(float(x[0]), float(x[1])),
            position_cov=p[:2, :2].copy(),
            velocity=(float(x[2]), float(x[3])),
            velocity_cov=p[2:, 2:].copy(),
            class_probs=tr.belief.copy(),
            age_frames=tr.age,
            is_matched=tr.matched,
            is_occluded=tr.occluded,
            frames_since_match=tr.since_match,
            in_fov=tr.in_fov,
            box=tr.box,
            last_label=tr.last_label,
            last_score=tr.last_score,
        )


def _inv2(m: np.ndarray) -> np.ndarray:
    """Inverse of a 2 x 2 matrix, [[d, -b], [-c, a]] / (ad - bc) (for filterpy's ``inv``)."""
    a, b, c, d = m[0, 0], m[0, 1], m[1, 0], m[1, 1]
    return np.array([[d, -b], [-c, a]]) / (a * d - b * c)
