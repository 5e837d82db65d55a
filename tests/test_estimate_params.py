"""robotapp estimate-params: the estimators on inputs with known answers, and a tiny run."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from robotapp.cli import main
from robotapp.common.classes import CLASSES
from robotapp.common.types import CameraMount, DepthFrame, Intrinsics, Pose2D
from robotapp.perception.pipeline import ProposalPipeline, ProposalPipelineConfig
from robotapp.perception.tracking.hmm import ClassModel
from robotapp.perception.tracking.params import TrackingParams, generic_params
from robotapp.perception.tracking.tracker import Tracker
from robotapp.tools.datasets.dataset_synth import synth_dataset
from robotapp.tools.evaluation import estimate_params as ep
from robotapp.tools.evaluation.run import expand_input, open_source

from .conftest import ROOT

MODEL = ROOT / "models" / "detector.onnx"
K = len(CLASSES)


# -- measurement model and prior ------------------------------------------------------------
def test_proposals_are_labelled_by_iou_and_difficult_people_are_left_out() -> None:
    gt = np.array([[0, 0, 10, 20], [100, 0, 110, 20], [200, 0, 210, 20]], float)
    rois = np.array(
        [
            [0, 0, 10, 20],  # exactly person 0 (wheelchair)
            [0, 0, 10, 12],  # IoU 0.6 with person 0
            [0, 0, 10, 8],  # IoU 0.4: background
            [100, 0, 110, 20],  # the difficult person only: left out
            [200, 0, 210, 19],  # person 2 (walker)
            [500, 0, 510, 20],  # nobody: background
        ],
        float,
    )
    labels = ep.label_proposals(rois, gt, [2, 1, 5], [False, True, False])
    assert labels.tolist() == [2, 2, 0, ep.LEFT_OUT, 5, 0]
    assert ep.label_proposals(rois, np.zeros((0, 4)), [], []).tolist() == [0] * 6


def test_proposals_are_classified_as_the_pipeline_decides() -> None:
    scores = np.array(
        [
            [0.05, 0.95, 0, 0, 0, 0],  # pedestrian >= 0.9
            [0.2, 0.8, 0, 0, 0, 0],  # best person class below the threshold: background
            [0.96, 0.0, 0.04, 0, 0, 0],  # background wins
            [0.0, 0.0, 0.0, 0.0, 0.0, 1.0],  # walker
        ]
    )
    assert ep.classify_proposals(scores, 0.9).tolist() == [1, 0, 0, 5]
    assert ep.classify_proposals(scores, 0.5).tolist() == [1, 1, 0, 5]
    assert ep.classify_proposals(scores, 0.04).tolist() == [1, 1, 2, 5]


def test_a_known_confusion_gives_the_expected_measurement_model_and_prior() -> None:
    labels = np.array([0] * 8 + [1] * 4 + [2] * 4 + [ep.LEFT_OUT] * 3)
    detected = np.array([0] * 7 + [1] + [1, 1, 1, 0] + [2, 2, 0, 0] + [3] * 3)
    counts = ep.confusion_counts(labels, detected)
    assert counts[0].tolist() == [7, 1, 0, 0, 0, 0]
    assert counts[1].tolist() == [1, 3, 0, 0, 0, 0]
    assert counts[2].tolist() == [2, 0, 2, 0, 0, 0]
    assert counts.sum() == 16  # left-out proposals are not counted
    m = ep.measurement_model(counts, pseudo_count=1.0)
    np.testing.assert_allclose(m[0], np.array([8, 2, 1, 1, 1, 1]) / 14)
    np.testing.assert_allclose(m[1], np.array([2, 4, 1, 1, 1, 1]) / 10)
    np.testing.assert_allclose(m[3], np.full(K, 1 / K))  # no data: uniform
    assert np.all(m > 0)
    np.testing.assert_allclose(m.sum(axis=1), 1.0)
    np.testing.assert_allclose(ep.class_prior(counts), [0.5, 0.25, 0.25, 0, 0, 0])
    with pytest.raises(ValueError, match="pseudo_count"):
        ep.measurement_model(counts, 0.0)


# -- transition model -----------------------------------------------------------------------
def test_constant_class_tracks_give_the_diagonal_plus_alpha_mass() -> None:
    frames = [{1: 1, 2: 2, 3: 2} for _ in range(11)]  # 10 transitions each
    frames[5] = {1: 1, 2: 2}  # person 3 missing once: 8 transitions of it
    n = ep.count_transitions(frames)
    assert n[1, 1] == 10 and n[2, 2] == 18 and n.sum() == 28
    alpha = 0.5
    t = ep.transition_model(n, alpha)
    np.testing.assert_array_equal(t[0], [1, 0, 0, 0, 0, 0])  # background absorbing
    assert t[1, 1] == pytest.approx(10 / (10 + 5 * alpha))
    assert t[1, 0] == pytest.approx(alpha / (10 + 5 * alpha))  # person -> background
    assert t[2, 3] == pytest.approx(alpha / (18 + 5 * alpha))
    np.testing.assert_allclose(t[3], np.full(K, 1 / K))  # never seen: the prior alone
    np.testing.assert_allclose(t.sum(axis=1), 1.0)


def test_an_observed_transition_gets_its_count_and_no_pseudo_count() -> None:
    n = ep.count_transitions([{7: 4}, {7: 4}, {7: 5}, {7: 5}])
    assert n[4, 4] == 1 and n[4, 5] == 1 and n[5, 5] == 1
    t = ep.transition_model(n, alpha=1.0)
    assert t[4, 5] == pytest.approx(1 / 6) and t[4, 4] == pytest.approx(1 / 6)
    assert t[4, 1] == pytest.approx(1 / 6)  # alpha on the unobserved ones
    with pytest.raises(ep.EstimateError, match="alpha = 0"):
        ep.transition_model(n, alpha=0.0)


# -- KF noise -------------------------------------------------------------------------------
def test_errors_are_rotated_into_radial_and_lateral() -> None:
    camera = np.array([1.0, 2.0])
    truth = np.array([[1.0, 7.0], [1.0, 7.0], [4.0, 2.0]])  # bearings 90, 90, 0 degrees
    detected = np.array([[1.0, 7.3], [0.8, 7.0], [3.9, 2.1]])
    e = ep.ground_frame_errors(detected, truth, camera)
    np.testing.assert_allclose(e, [[0.3, 0.0], [0.0, 0.2], [-0.1, 0.1]], atol=1e-12)


def test_known_noise_gives_its_covariance_in_the_trackers_convention() -> None:
    """World errors drawn with the tracker's own rotated R give back R (radial, lateral)."""
    r_cam = np.array([[0.09, 0.01], [0.01, 0.0225]])
    params = TrackingParams(generic_params().hmm, 1.0, r_cam, 5.0)
    tracker = Tracker(params=params)
    mount = CameraMount(x=0.2, y=0.1, z=1.0)
    odom = Pose2D(1.0, -2.0, 0.7)
    intr = Intrinsics(width=64, height=48, fx=50.0, fy=50.0, cx=31.5, cy=23.5)
    frame = DepthFrame(0, 0.0, np.zeros((48, 64), np.float32), intr, mount, odom)
    cam = ep.camera_xy(odom, mount)
    rng = np.random.default_rng(3)
    truth, detected = [], []
    for _ in range(4000):
        bearing = rng.uniform(-0.6, 0.6) + odom.yaw
        g = cam + rng.uniform(1.0, 7.0) * np.array([math.cos(bearing), math.sin(bearing)])
        r_world = tracker.observation_cov(g, frame)
        truth.append(g)
        detected.append(g + rng.multivariate_normal(np.zeros(2), r_world))
    e = ep.ground_frame_errors(np.array(detected), np.array(truth), cam)
    np.testing.assert_allclose(ep.second_moment(e), r_cam, atol=0.006)
    np.testing.assert_allclose(e.mean(axis=0), 0.0, atol=0.015)
    bias = ep.second_moment(np.full((10, 2), [0.3, -0.1]))  # a bias counts as noise
    np.testing.assert_allclose(bias, [[0.09, -0.03], [-0.03, 0.01]])


def test_accelerations_are_second_differences_over_the_stamps() -> None:
    s = np.array([0.0, 0.2, 0.5, 0.6, 1.0])
    walk = np.stack([1.0 + 1.2 * s, -0.5 * s], axis=1)
    np.testing.assert_allclose(ep.accelerations(walk, s), 0.0, atol=1e-12)
    accel = np.stack([0.5 * 0.8 * s**2, -0.5 * 0.3 * s**2], axis=1)
    np.testing.assert_allclose(ep.accelerations(accel, s), [[0.8, -0.3]] * 3, atol=1e-12)
    assert ep.accelerations(walk[:2], s[:2]).shape == (0, 2)
    q, axes = ep.acceleration_variance(ep.accelerations(accel, s), floor=0.05)
    assert q == pytest.approx((0.64 + 0.09) / 2) and axes == pytest.approx([0.64, 0.09])
    q, axes = ep.acceleration_variance(ep.accelerations(walk, s), floor=0.05)
    assert q == 0.05 and axes == pytest.approx([0, 0], abs=1e-20)  # straight walks: the floor


def test_matrices_still_sum_to_one_when_written_with_six_digits() -> None:
    rng = np.random.default_rng(0)
    m = rng.dirichlet(np.full(K, 0.3), size=200)
    fixed = ep.stochastic_for_toml(m)
    written = np.array([[float(f"{v:.6g}") for v in row] for row in fixed])
    assert np.max(np.abs(written.sum(axis=1) - 1.0)) <= 1e-6
    np.testing.assert_allclose(fixed, m, atol=2e-6)


def test_pairs_are_one_to_one_by_iou() -> None:
    gt = np.array([[0, 0, 10, 20], [4, 0, 14, 20]], float)
    det = np.array([[4, 0, 14, 20], [1, 0, 11, 20], [50, 0, 60, 20]], float)
    assert sorted(ep.pair_by_iou(det, gt)) == [(0, 1), (1, 0)]
    assert ep.pair_by_iou(det[2:], gt) == []


def test_truth_moves_into_the_odometry_frame() -> None:
    pts = np.array([[3.0, 1.0], [-1.0, 2.0]])
    same = Pose2D(0.5, 0.2, 0.3)
    np.testing.assert_allclose(ep.to_odometry_frame(pts, same, same), pts)
    drifted = ep.to_odometry_frame(np.array([[2.0, 0.0]]), Pose2D(1.0, 0.0, 0.0), Pose2D())
    np.testing.assert_allclose(drifted, [[1.0, 0.0]])  # 1 m ahead of the robot
    turned = ep.to_odometry_frame(np.array([[1.0, 1.0]]), Pose2D(1.0, 0.0, math.pi / 2), Pose2D())
    np.testing.assert_allclose(turned, [[1.0, 0.0]], atol=1e-12)


# -- a tiny run -----------------------------------------------------------------------------
@pytest.fixture(scope="module")
def tiny(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("tiny") / "data"
    synth_dataset(out, frames=8, seed=5, workers=1, frames_per_scene=4, fmt="recording")
    return out


def test_gathering_a_tiny_recording_gives_a_file_the_tracker_accepts(
    tiny: Path, tmp_path: Path
) -> None:
    sources = [open_source(p, None, tmp_path) for p in expand_input(tiny)]
    assert len(sources) == 2
    pipeline = ProposalPipeline(ProposalPipelineConfig(model=str(MODEL)))
    seen: list[tuple[int, int]] = []
    gathered = ep.gather(sources, pipeline, progress=lambda d, t: seen.append((d, t)))
    assert gathered.frames == gathered.frames_total == 8 and seen[-1] == (8, 8)
    assert gathered.frame_rates == {5.0}
    assert gathered.confusion.sum() + gathered.left_out == gathered.proposals > 0
    assert gathered.transitions.sum() > 0 and np.all(np.diag(gathered.transitions)[1:] >= 0)
    assert gathered.pairs > 0
    params = ep.estimate(gathered, alpha=1.0, source="test")
    assert params.frame_rate_hz == 5.0 and params.acceleration_var >= ep.ACCELERATION_VAR_FLOOR
    assert np.all(params.hmm.measurement > 0) and params.hmm.transition[0, 0] == 1.0
    assert params.extra["pairs"] == gathered.pairs and params.extra["frames"] == 8
    out = tmp_path / "p.toml"
    params.save(out)
    loaded = TrackingParams.load(out)
    np.testing.assert_allclose(loaded.hmm.measurement, params.hmm.measurement, rtol=1e-5)
    np.testing.assert_allclose(loaded.observation_cov, params.observation_cov, rtol=1e-5)
    assert loaded.extra["confusion_counts"] == gathered.confusion.tolist()
    # the tracker takes it and tracks the detections of a frame with it
    dataset, mount, _ = sources[1]
    f = dataset[0]
    frame = DepthFrame(0, 0.0, f.load_depth(), f.intrinsics, mount, f.odom or Pose2D())
    tracker = Tracker(params=loaded)
    result = pipeline.run(frame)
    tracker.update(result.detections, frame)
    assert bool(tracker.tracks) == bool(result.detections)
    # the detections gathered are the pipeline's (same decision on the same scores)
    one = ep.Gathered()
    ep.gather_frame(pipeline, frame, f.annotations, dataset.truth(0), one)
    assert one.detections == len(result.detections)
    # a frame subset is spread over the data
    few = ep.gather(sources, pipeline, frames=3)
    assert few.frames == 3 and few.transitions.tolist() == gathered.transitions.tolist()


def test_the_cli_writes_the_file_with_its_command(
    tiny: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "params" / "tiny.toml"
    argv = ["estimate-params", "--data", str(tiny), "--model", str(MODEL), "--out", str(out)]
    assert main([*argv, "--alpha", "2"]) == 0
    params = TrackingParams.load(out)
    assert f"--data {tiny}" in params.source and "--alpha 2" in params.source
    assert str(MODEL) in params.source and "sha256" in params.source
    assert out.read_text().splitlines()[2].startswith('source = "robotapp estimate-params')
    assert params.extra["alpha"] == 2 and isinstance(params.hmm, ClassModel)
    assert "written to" in capsys.readouterr().out


def test_the_cli_names_a_bad_path_with_exit_status_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    missing = tmp_path / "nowhere"
    out = str(tmp_path / "p.toml")
    argv = ["estimate-params", "--data", str(missing), "--model", str(MODEL), "--out", out]
    assert main(argv) == 2
    assert str(missing) in capsys.readouterr().err
    no_model = str(tmp_path / "m.onnx")
    assert (
        main(["estimate-params", "--data", str(tmp_path), "--model", no_model, "--out", out]) == 2
    )
    assert "m.onnx" in capsys.readouterr().err
    empty = tmp_path / "empty"  # neither a recording nor a dataset
    empty.mkdir()
    assert main(["estimate-params", "--data", str(empty), "--model", str(MODEL), "--out", out]) == 2
    assert str(empty) in capsys.readouterr().err
    assert not Path(out).exists()
    with pytest.raises(SystemExit) as exc:
        main(["estimate-params", "--model", str(MODEL), "--out", out])  # --data is required
    assert exc.value.code == 2
