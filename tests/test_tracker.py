"""The tracker (robotapp/perception/tracking/tracker.py) on scripted detections.

One test per mistake in the public code of the method (../shared/specs/perception.md,
last section), each of which would fail on that code:

- thresholds stored as 1-tuples:
  ``test_thresholds_are_numbers_and_the_gate_and_sigma_deletion_fire``
- tracks removed from a list while iterating: ``test_every_dead_track_goes_in_one_frame``
- several detections updating one track:
  ``test_one_detection_per_track_and_one_track_per_detection``
- matched tracks also updated with background: ``test_a_matched_track_gets_only_its_detection``
- image width 960 hard-coded: ``test_field_of_view_comes_from_the_intrinsics``
- a parameter change that wiped all tracks: ``test_reconfiguring_keeps_the_tracks``
- a stride declared int and set to 0.1: tests/test_templates.py::test_templates_really_slide
- an initiator needing a minimum velocity: ``test_a_person_standing_still_is_tracked``
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
from filterpy.kalman import KalmanFilter

from robotapp.common.geometry import world_to_optical
from robotapp.common.types import CameraMount, DepthFrame, Intrinsics, Pose2D
from robotapp.perception.detection.types import Detection
from robotapp.perception.tracking.field_of_view import FieldOfView
from robotapp.perception.tracking.params import generic_params
from robotapp.perception.tracking.tracker import Tracker, TrackerConfig
from robotapp.runtime.config import ConfigError, config_from_dict

QHD = Intrinsics.kinect2_qhd()
MOUNT = CameraMount(z=1.0)


def frame(t: float, *, intrinsics: Intrinsics = QHD, odom: Pose2D | None = None) -> DepthFrame:
    depth = np.zeros((intrinsics.height, intrinsics.width), np.float32)  # no occluders
    return DepthFrame(int(t * 15), t, depth, intrinsics, MOUNT, odom or Pose2D(), t)


def det(x: float, y: float, label: int = 1, score: float = 0.95, **kw) -> Detection:
    """A detection whose box is a 0.5 m x 1.7 m person standing at world (x, y)."""
    intr: Intrinsics = kw.get("intrinsics", QHD)
    opt = world_to_optical(np.array([[x, y, 0.0], [x, y, 1.7]]), Pose2D(), MOUNT)
    u = intr.fx * opt[:, 0] / opt[:, 2] + intr.cx
    v = intr.fy * opt[:, 1] / opt[:, 2] + intr.cy
    half = 0.25 * intr.fx / opt[0, 2]
    scores = np.full(6, (1 - score) / 5)
    scores[label] = score
    return Detection(
        box=(float(u[0] - half), float(v[1]), float(u[0] + half), float(v[0])),
        label=label,
        scores=scores,
        segment=0,
        distance_m=float(opt[0, 2]),
        position_optical=tuple(float(a) for a in opt[0]),
        position_world=(x, y),
    )


def run(tracker: Tracker, steps: list[list[Detection]], t0: float = 0.0, dt: float = 1 / 15):
    out = None
    for k, dets in enumerate(steps):
        out = tracker.update(dets, frame(t0 + k * dt))
    return out


# -- the mistakes --------------------------------------------------------------------------
def test_thresholds_are_numbers_and_the_gate_and_sigma_deletion_fire() -> None:
    cfg = TrackerConfig()
    for name in ("gate_chi2", "delete_sigma_m", "delete_background", "euclidean_gate_m"):
        assert isinstance(getattr(cfg, name), float), name
    with pytest.raises(ConfigError, match=r"tracking.*gate_chi2"):
        config_from_dict({"tracking": {"gate_chi2": [5.991]}}, Path("test.toml"))
    # the gate: a still person, then a detection 0.9 m away is not theirs (d^2 >> 5.991)
    tracker = Tracker(TrackerConfig(euclidean_gate_m=0.0))  # the Mahalanobis gate alone
    run(tracker, [[det(3.0, 0.0)]] * 30)
    (tid,) = [tr.track_id for tr in tracker.tracks]
    before = tracker.tracks[0].position.copy()
    people = tracker.update([det(3.0, 0.9)], frame(30 / 15))
    first = next(p for p in people if p.track_id == tid)
    assert not first.is_matched
    np.testing.assert_allclose(first.position, before, atol=0.02)
    assert len(tracker.tracks) == 2  # the far detection started its own track
    # the covariance deletion: out of view (behind the robot) the sigmas grow until deleted
    tracker = Tracker(TrackerConfig(delete_sigma_m=1.0))
    run(tracker, [[det(3.0, 0.0)]] * 3)
    tracker.tracks[0].kf.x[:2, 0] = (-3.0, 0.0)  # now behind the camera: no background
    for k in range(200):
        tracker.update([], frame((3 + k) / 15))
        if not tracker.tracks:
            break
    assert not tracker.tracks, "a track whose position sigma passed the limit must go"
    assert k > 5  # ... but not at once


def test_every_dead_track_goes_in_one_frame() -> None:
    tracker = Tracker()
    people = [det(2.0 + k, -1.0 + 0.5 * k, label=1 + k) for k in range(4)]
    run(tracker, [people] * 3)
    assert len(tracker.tracks) == 4
    for tr in tracker.tracks:
        tr.belief = np.array([0.9, 0.02, 0.02, 0.02, 0.02, 0.02])  # all doomed
    tracker.update([], frame(1.0))
    assert tracker.tracks == []  # removing while iterating would have left every other one


def test_one_detection_per_track_and_one_track_per_detection() -> None:
    tracker = Tracker()
    run(tracker, [[det(3.0, 0.0)]] * 5)
    (tr,) = tracker.tracks
    kf = KalmanFilter(dim_x=4, dim_z=2)  # what a single update with the nearer one gives
    kf.x, kf.P, kf.H = tr.kf.x.copy(), tr.kf.P.copy(), tr.kf.H.copy()
    near, far = det(3.05, 0.0), det(3.0, 0.3)
    t = 5 / 15
    f = np.eye(4)
    f[0, 2] = f[1, 3] = 1 / 15
    from filterpy.common import Q_discrete_white_noise

    q = Q_discrete_white_noise(2, 1 / 15, tracker.params.acceleration_var, 2, order_by_dim=False)
    kf.predict(F=f, Q=q)
    kf.update(np.array([[3.05], [0.0]]), R=tracker.observation_cov(np.array([3.05, 0.0]), frame(t)))
    people = tracker.update([far, near], frame(t))
    assert len(tracker.tracks) == 1  # the other detection is within 0.5 m: no second track
    np.testing.assert_allclose(tracker.tracks[0].kf.x, kf.x, atol=1e-12)
    assert people[0].is_matched
    # two tracks, two detections: each gets exactly one, the nearer pairing
    tracker = Tracker()
    run(tracker, [[det(3.0, -0.6), det(3.0, 0.6)]] * 5)
    a, b = tracker.tracks
    tracker.update([det(3.0, 0.55), det(3.0, -0.55)], frame(5 / 15))
    assert a.position[1] < -0.5 and b.position[1] > 0.5 and a.matched and b.matched


def test_a_matched_track_gets_only_its_detection() -> None:
    tracker = Tracker()
    run(tracker, [[det(3.0, 0.0, label=4)]] * 4)
    (tr,) = tracker.tracks
    before = tr.belief.copy()
    tracker.update([det(3.0, 0.0, label=4)], frame(4 / 15))
    hmm = tracker.params.hmm
    w = min(1.0, tracker.params.frame_rate_hz / 15)
    expected = hmm.correct(before @ tracker.transition(1 / 15), 4, w)
    np.testing.assert_allclose(tr.belief, expected, atol=1e-12)
    with_background = hmm.correct(expected, 0, w)
    assert not np.allclose(tr.belief, with_background)


def test_field_of_view_comes_from_the_intrinsics() -> None:
    """A person 35 degrees to the left at 3 m: inside a 960 x 540 Kinect v2 image
    (84 degrees wide), outside a 640 x 480 camera with fx 525 (63 degrees)."""
    where = np.array([[3.0 * math.cos(math.radians(35)), 3.0 * math.sin(math.radians(35))]])
    vga = Intrinsics(640, 480, 525.0, 525.0, 319.5, 239.5)
    assert FieldOfView(QHD, MOUNT, Pose2D()).contains(where)[0]
    assert not FieldOfView(vga, MOUNT, Pose2D()).contains(where)[0]
    # the same through the tracker: with the VGA camera the unmatched track is out of view
    for intr, in_view in ((QHD, True), (vga, False)):
        tracker = Tracker(TrackerConfig(edge_band_fraction=0.0))
        x, y = where[0]
        for k in range(3):
            tracker.update([det(x, y, intrinsics=intr)], frame(k / 15, intrinsics=intr))
        (person,) = tracker.update([], frame(3 / 15, intrinsics=intr))
        assert person.in_fov is in_view
    # range limits and the robot's pose count too
    fov = FieldOfView(QHD, MOUNT, Pose2D(0.0, 0.0, math.pi), max_range_m=8.0)
    assert not fov.contains(np.array([[3.0, 0.0]]))[0]  # the robot looks the other way
    assert fov.contains(np.array([[-3.0, 0.0]]))[0]
    assert not fov.contains(np.array([[-9.0, 0.0]]))[0]  # beyond range


def test_reconfiguring_keeps_the_tracks() -> None:
    tracker = Tracker()
    run(tracker, [[det(3.0, 0.0), det(4.0, 1.0)]] * 3)
    ids = [tr.track_id for tr in tracker.tracks]
    params = dataclasses.replace(generic_params(), acceleration_var=0.3)
    tracker.reconfigure(TrackerConfig(gate_chi2=9.21), params)
    assert [tr.track_id for tr in tracker.tracks] == ids
    people = tracker.update([det(3.0, 0.0), det(4.0, 1.0)], frame(3 / 15))
    assert sorted(p.track_id for p in people) == sorted(ids)
    assert tracker.params.acceleration_var == 0.3 and tracker.config.gate_chi2 == 9.21


def test_a_person_standing_still_is_tracked() -> None:
    tracker = Tracker()
    assert tracker.update([det(2.5, 0.3, label=2)], frame(0.0)) == ()  # reported from age 2
    for k in range(1, 30 * 15):
        people = tracker.update([det(2.5, 0.3, label=2)], frame(k / 15))
        assert [p.track_id for p in people] == [1]
    (p,) = people
    assert p.label == "wheelchair" and p.probability > 0.99
    assert np.hypot(*p.velocity) < 0.01 and p.age_frames == 450


# -- the rest of the contract --------------------------------------------------------------
def test_an_unmatched_track_is_predicted_with_its_velocity() -> None:
    tracker = Tracker()
    steps = [[det(3.0, -1.0 + 0.08 * k)] for k in range(20)]  # 1.2 m/s to the left
    run(tracker, steps)
    (tr,) = tracker.tracks
    assert tr.kf.x[3, 0] == pytest.approx(1.2, abs=0.15)
    y = tr.position[1]
    (p,) = tracker.update([], frame(20 / 15))
    assert not p.is_matched and p.frames_since_match == 1
    assert p.position[1] == pytest.approx(y + 0.08, abs=0.02)


def test_a_track_out_of_view_gets_the_transition_only() -> None:
    tracker = Tracker()
    run(tracker, [[det(3.0, 0.0, label=5)]] * 5)
    (tr,) = tracker.tracks
    b = tr.belief.copy()
    tr.kf.x[:2, 0] = (1.0, 4.0)  # beside the robot: out of view
    tracker.update([], frame(5 / 15))
    np.testing.assert_allclose(tr.belief, b @ tracker.transition(1 / 15), atol=1e-12)
    assert not tr.in_fov
    # in view and not detected: background evidence, p(background) rises
    tr.kf.x[:2, 0] = (3.0, 0.0)
    tracker.update([], frame(6 / 15))
    assert tr.in_fov and tr.belief[0] > b[0]


def test_a_track_hidden_behind_something_nearer_is_not_punished() -> None:
    tracker = Tracker()
    run(tracker, [[det(5.0, 0.0, label=1)]] * 5)
    (tr,) = tracker.tracks
    b = tr.belief.copy()
    f = frame(5 / 15)
    f.depth[:, 400:560] = 2.5  # someone at 2.5 m in front of them
    (p,) = tracker.update([], f)
    assert p.is_occluded and p.in_fov
    np.testing.assert_allclose(tr.belief, b @ tracker.transition(1 / 15), atol=1e-12)
    f = frame(6 / 15)
    f.depth[:, :] = 9.0  # nothing in front: the wall behind is visible where they were
    (p,) = tracker.update([], f)
    assert not p.is_occluded and p.class_probs[0] > b[0]


def test_a_false_detection_dies_by_background_evidence() -> None:
    tracker = Tracker()
    run(tracker, [[det(3.0, 0.0, label=3, score=0.9)]] * 2)
    assert len(tracker.tracks) == 1
    for k in range(2, 12):
        tracker.update([], frame(k / 15))
    assert tracker.tracks == []


def test_track_output_and_the_box_follows_the_track() -> None:
    tracker = Tracker()
    steps = [[det(4.0, -0.5 + 0.06 * k, label=2)] for k in range(10)]
    run(tracker, steps)
    (p,) = tracker.update([], frame(10 / 15))
    assert p.position_cov.shape == (2, 2) and p.velocity_cov.shape == (2, 2)
    assert p.class_probs.shape == (6,) and p.class_probs.sum() == pytest.approx(1.0)
    assert p.last_label == 2 and p.last_score == pytest.approx(0.95)
    expected = det(*p.position).box  # where a detection of them would be now
    assert p.box is not None
    np.testing.assert_allclose(p.box, expected, atol=3.0)


def test_new_tracks_keep_their_distance() -> None:
    tracker = Tracker()
    tracker.update([det(3.0, 0.0), det(3.0, 0.3), det(3.0, 1.0)], frame(0.0))
    assert len(tracker.tracks) == 2  # 0.3 m from the first: no track of its own


def test_transition_is_rescaled_to_the_frame_interval() -> None:
    tracker = Tracker()
    t0 = tracker.params.hmm.transition
    np.testing.assert_allclose(tracker.transition(1 / tracker.params.frame_rate_hz), t0)
    half = tracker.transition(0.5 / tracker.params.frame_rate_hz)
    np.testing.assert_allclose(half - np.eye(6), 0.5 * (t0 - np.eye(6)), atol=1e-15)
    np.testing.assert_allclose(tracker.transition(0.0), np.eye(6))
    assert np.all(tracker.transition(1e6) >= 0)


def test_time_going_backwards_starts_over() -> None:
    tracker = Tracker()
    run(tracker, [[det(3.0, 0.0)]] * 3, t0=10.0)
    assert [tr.track_id for tr in tracker.tracks] == [1]
    assert tracker.update([det(3.0, 0.0)], frame(0.0)) == ()  # a new track, not yet reported
    assert [tr.track_id for tr in tracker.tracks] == [2]


def test_a_bad_parameter_file_is_a_configuration_error(tmp_path: Path) -> None:
    bad = tmp_path / "params.toml"
    bad.write_text("classes = 3\n")
    with pytest.raises(ConfigError, match=r"params\.toml: 'classes' must be"):
        config_from_dict({"tracking": {"params": str(bad)}}, tmp_path / "x.toml")
    good = tmp_path / "good.toml"
    generic_params().save(good)
    config = config_from_dict({"tracking": {"params": str(good)}}, tmp_path / "x.toml")
    assert Tracker(config.tracking).params.frame_rate_hz == generic_params().frame_rate_hz
