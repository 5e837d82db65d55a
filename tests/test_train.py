"""Training (issue 6): RoI Align = ONNX RoiAlign, the network, ROI sampling, the loss,
the ONNX export against torch, and a few real iterations through ``robotapp train``
(one process, resumed, two gloo processes under torchrun, MobilityAids layout)."""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import onnx
import onnxruntime as ort
import pytest
from onnx import TensorProto, helper

torch = pytest.importorskip("torch", reason="the 'train' extra (torch) is not installed")

from robotapp.common.classes import CLASSES  # noqa: E402
from robotapp.common.types import CameraMount, Intrinsics  # noqa: E402
from robotapp.perception.detection.canonical import InputGeometry, same_camera  # noqa: E402
from robotapp.perception.detection.detector import (  # noqa: E402
    Detector,
    DetectorConfig,
    box_iou,
    decode_deltas,
)
from robotapp.perception.detection.encoding import INVALID_RGB, jet_encode  # noqa: E402
from robotapp.perception.detection.model_meta import (  # noqa: E402
    BBOX_MEANS,
    BBOX_STDS,
    ModelMeta,
)
from robotapp.tools.datasets.annotations import Annotation  # noqa: E402
from robotapp.tools.datasets.dataset_synth import synth_dataset  # noqa: E402
from robotapp.tools.evaluation.types import GtBox, Hypothesis  # noqa: E402
from robotapp.tools.train.data import (  # noqa: E402
    MIN_VISIBLE,
    Encoding,
    TrainDataError,
    _candidates,
    find_sources,
    frame_image,
    inside_fraction,
    visible_boxes,
)
from robotapp.tools.train.export import to_onnx  # noqa: E402
from robotapp.tools.train.network import FastRCNN, count_layers  # noqa: E402
from robotapp.tools.train.operating_point import sweep  # noqa: E402
from robotapp.tools.train.roi_align import roi_align  # noqa: E402
from robotapp.tools.train.sampling import SamplingConfig, box_targets, sample_rois  # noqa: E402
from robotapp.tools.train.trainer import TrainConfig, fast_rcnn_loss, model_meta  # noqa: E402
from tests.helpers import ROOT, run_robotapp  # noqa: E402


def _random_rois(rng: np.random.Generator, n: int, w: float, h: float) -> np.ndarray:
    a = rng.uniform([-30, -30], [w + 30, h + 30], (n, 2))
    b = rng.uniform([-30, -30], [w + 30, h + 30], (n, 2))
    boxes = np.concatenate([np.minimum(a, b), np.maximum(a, b)], 1)
    boxes[:4] = [[0, 0, 0.3, 0.2], [w - 1, h - 1, w + 40, h + 40], [5, 5, 5, 5], [0, 0, w, h]]
    return boxes.astype(np.float32)


def _onnx_roi_align(feat: np.ndarray, rois: np.ndarray, out: int, scale: float) -> np.ndarray:
    node = helper.make_node(
        "RoiAlign",
        ["x", "boxes", "idx"],
        ["y"],
        mode="avg",
        output_height=out,
        output_width=out,
        sampling_ratio=2,
        spatial_scale=scale,
        coordinate_transformation_mode="half_pixel",
    )
    graph = helper.make_graph(
        [node],
        "g",
        [
            helper.make_tensor_value_info("x", TensorProto.FLOAT, list(feat.shape)),
            helper.make_tensor_value_info("boxes", TensorProto.FLOAT, ["R", 4]),
            helper.make_tensor_value_info("idx", TensorProto.INT64, ["R"]),
        ],
        [helper.make_tensor_value_info("y", TensorProto.FLOAT, None)],
    )
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 8
    sess = ort.InferenceSession(model.SerializeToString(), providers=["CPUExecutionProvider"])
    return sess.run(
        None, {"x": feat, "boxes": rois[:, 1:].copy(), "idx": rois[:, 0].astype(np.int64)}
    )[0]


def test_roi_align_equals_onnx_roialign_including_boxes_off_the_map() -> None:
    rng = np.random.default_rng(1)
    feat = rng.standard_normal((2, 5, 9, 13)).astype(np.float32)
    boxes = _random_rois(rng, 60, 13 * 16, 9 * 16)
    rois = np.concatenate([rng.integers(0, 2, (60, 1)).astype(np.float32), boxes], 1)
    ours = roi_align(torch.from_numpy(feat), torch.from_numpy(rois), (6, 6), 1 / 16, 2).numpy()
    np.testing.assert_allclose(ours, _onnx_roi_align(feat, rois, 6, 1 / 16), atol=1e-5)


def test_roi_align_passes_gradients_to_the_features() -> None:
    feat = torch.randn(1, 3, 8, 8, requires_grad=True)
    rois = torch.tensor([[0.0, 16.0, 16.0, 80.0, 96.0]])
    roi_align(feat, rois, (2, 2), 1 / 16, 2).sum().backward()
    assert feat.grad is not None and feat.grad.abs().sum() > 0


@pytest.mark.parametrize(
    ("stride", "width", "shape"), [(16, 1.0, (64, 17, 30)), (8, 1.5, (96, 34, 60))]
)
def test_network_is_googlenet_xxs_with_21_conv_and_6_max_pool_layers(
    stride: int, width: float, shape: tuple[int, int, int]
) -> None:
    model = FastRCNN(stride, width)
    assert count_layers(model) == (21, 6)
    logits, deltas = model(torch.zeros(1, 3, 270, 480), torch.tensor([[0.0, 10, 10, 60, 150]]))
    assert logits.shape == (1, 6) and deltas.shape == (1, 24)
    assert model.backbone(torch.zeros(1, 3, 270, 480)).shape == (1, *shape)


def _randomised_model(stride: int = 16, width: float = 1.0) -> FastRCNN:
    torch.manual_seed(3)
    model = FastRCNN(stride, width)
    with torch.no_grad():
        for m in model.modules():
            if isinstance(m, torch.nn.BatchNorm2d):
                m.running_mean.uniform_(-0.5, 0.5)
                m.running_var.uniform_(0.5, 2.0)
                m.weight.uniform_(0.5, 1.5)
                m.bias.uniform_(-0.2, 0.2)
        model.bbox.weight.normal_(0, 0.05)
    return model.eval()


@pytest.mark.parametrize(("stride", "width"), [(16, 1.0), (8, 0.75)])
def test_onnx_export_agrees_with_torch_to_1e4_and_meets_the_model_contract(
    tmp_path: Path, stride: int, width: float
) -> None:
    model = _randomised_model(stride, width)
    meta = model_meta(TrainConfig(), "test export")
    path = to_onnx(model, meta, tmp_path / "m.onnx", {"iterations": 0})
    onnx.checker.check_model(str(path))
    ops = [n.op_type for n in onnx.load(str(path)).graph.node]
    assert ops.count("Conv") == 21 and ops.count("MaxPool") == 6 and "RoiAlign" in ops
    rng = np.random.default_rng(0)
    image = rng.standard_normal((1, 3, 270, 480)).astype(np.float32)
    rois = np.concatenate([np.zeros((300, 1), np.float32), _random_rois(rng, 300, 480, 270)], 1)
    with torch.no_grad():
        logits, deltas = model(torch.from_numpy(image), torch.from_numpy(rois))
    session = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    scores, onnx_deltas = session.run(None, {"image": image, "rois": rois})
    np.testing.assert_allclose(scores, torch.softmax(logits, 1).numpy(), atol=1e-4)
    np.testing.assert_allclose(onnx_deltas, deltas.numpy(), atol=1e-4)
    loaded = ModelMeta.from_session(session)
    assert loaded.trained and loaded.encoding == "jet-fixed"
    assert json.loads(session.get_modelmeta().custom_metadata_map["robotapp.training"]) == {
        "iterations": 0
    }
    Detector(DetectorConfig(model_path=path))  # the inference side accepts it


def test_box_targets_invert_the_detectors_decoding() -> None:
    rng = np.random.default_rng(2)
    rois = _random_rois(rng, 50, 480, 270)[4:] + np.array([0, 0, 5, 5], np.float32)
    gt = rois + rng.normal(0, 4, rois.shape).astype(np.float32)
    gt[:, 2:] = np.maximum(gt[:, 2:], gt[:, :2] + 1)
    t = box_targets(rois, gt, np.asarray(BBOX_MEANS), np.asarray(BBOX_STDS))
    decoded = decode_deltas(rois, t, BBOX_MEANS, BBOX_STDS)[:, 0]
    np.testing.assert_allclose(decoded, gt, atol=1e-3)


def test_sampling_labels_by_iou_and_keeps_the_foreground_fraction() -> None:
    rng = np.random.default_rng(4)
    gt = np.array([[100, 50, 140, 200], [300, 80, 360, 230]], np.float32)
    labels = np.array([2, 5])
    grid = np.stack(np.meshgrid(np.arange(0, 440, 6.0), np.arange(0, 120, 6.0)), -1).reshape(-1, 2)
    cands = np.concatenate([grid, grid + np.array([40.0, 150.0])], 1)
    cfg = SamplingConfig()
    batch = sample_rois(cands, gt, labels, 64, rng, np.zeros(4), np.ones(4), cfg, (270, 480))
    assert len(batch.boxes) == 64
    iou = box_iou(batch.boxes, gt)
    fg = batch.labels > 0
    assert 0 < fg.sum() <= round(cfg.fg_fraction * 64)
    assert (iou[fg].max(1) > cfg.fg_iou).all()
    np.testing.assert_array_equal(batch.labels[fg], labels[iou[fg].argmax(1)])
    assert (iou[~fg].max(1) < cfg.bg_iou).all()
    assert (np.abs(batch.targets[~fg]) == 0).all() and np.abs(batch.targets[fg]).sum() > 0
    # near misses make up half of the background where there are enough
    hard = iou[~fg].max(1) >= cfg.hard_bg_iou
    assert hard.sum() >= (~fg).sum() // 2
    # no people: all background
    empty = sample_rois(cands, np.zeros((0, 4)), np.zeros(0), 32, rng, np.zeros(4), np.ones(4))
    assert len(empty.boxes) == 32 and (empty.labels == 0).all()


def test_loss_is_cross_entropy_plus_smooth_l1_of_the_true_class_only() -> None:
    logits = torch.zeros(4, 6)
    deltas = torch.zeros(4, 24)
    deltas[1, 8:12] = 2.0  # class 2 of ROI 1 (its true class): |d - t| = 2 -> 1.5 each
    deltas[1, 0:4] = 9.0  # other classes' deltas do not count
    deltas[0, 8:12] = 9.0  # nor do background ROIs'
    labels = torch.tensor([0, 2, 0, 0])
    total, cls, loc = fast_rcnn_loss(logits, deltas, labels, torch.zeros(4, 4))
    assert cls.item() == pytest.approx(np.log(6))
    assert loc.item() == pytest.approx(4 * 1.5 / 4)
    assert total.item() == pytest.approx(cls.item() + loc.item())


def test_train_config_rejects_bad_values() -> None:
    with pytest.raises(ValueError, match="iterations"):
        TrainConfig(iterations=0)
    with pytest.raises(ValueError, match="lr"):
        TrainConfig(lr=0.0)
    with pytest.raises(ValueError, match="val_frames"):
        TrainConfig(val_frames=0)
    with pytest.raises(ValueError, match="lr_step"):
        TrainConfig(lr_step=1.5)
    with pytest.raises(ValueError, match="width"):
        TrainConfig(width=-1.0)
    assert TrainConfig(iterations=100, lr_step=0.5).learning_rate(49) == 0.001
    assert TrainConfig(iterations=100, lr_step=0.5).learning_rate(50) == pytest.approx(1e-4)


# -- a few real iterations --------------------------------------------------------------
@pytest.fixture(scope="module")
def tiny(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("tiny") / "rec"
    synth_dataset(out, frames=6, seed=5, workers=1, frames_per_scene=3, fmt="recording")
    return out


def _train_args(data: Path, out: Path, *extra: str) -> list[str]:
    return [
        "train", "--data", str(data), "--val", str(data), "--out", str(out),
        "--iterations", "4", "--val-every", "2", "--val-frames", "3",
        "--checkpoint-every", "2", "--rois-per-batch", "32", *extra,
    ]  # fmt: skip


def test_train_writes_a_model_the_pipeline_loads_and_a_checkpoint(
    tiny: Path, tmp_path: Path
) -> None:
    out = tmp_path / "m.onnx"
    done = run_robotapp(*_train_args(tiny, out))
    assert done.returncode == 0, done.stderr[-3000:]
    assert "trained 4 iterations" in done.stdout
    assert "loss" in done.stderr  # the progress bar
    assert "validation MAP" in done.stdout  # the log
    summary = json.loads((tmp_path / "m.onnx.json").read_text())
    assert summary["iterations"] == 4 and len(summary["history"]) == 2
    assert summary["train_frames"] == 6
    assert (tmp_path / "m.onnx.ckpt" / "checkpoint.pt").exists()
    detector = Detector(DetectorConfig(model_path=out))
    assert detector.meta.trained


def test_resume_continues_exactly_where_the_run_stopped(tiny: Path, tmp_path: Path) -> None:
    from robotapp.tools.train.trainer import train

    cfg = TrainConfig(iterations=4, rois_per_batch=32, val_every=100, checkpoint_every=2)
    train([str(tiny)], tmp_path / "a.onnx", cfg)
    half = dataclasses.replace(cfg, iterations=2)
    train([str(tiny)], tmp_path / "b.onnx", half, checkpoint_dir=tmp_path / "ck")
    train([str(tiny)], tmp_path / "b.onnx", cfg, checkpoint_dir=tmp_path / "ck", resume=True)
    a = torch.load(tmp_path / "a.onnx.ckpt" / "checkpoint.pt", weights_only=False)
    b = torch.load(tmp_path / "ck" / "checkpoint.pt", weights_only=False)
    assert a["iteration"] == b["iteration"] == 4
    for key, value in a["model"].items():
        torch.testing.assert_close(b["model"][key], value, rtol=0, atol=1e-6, msg=key)


def test_two_gloo_processes_under_torchrun(tiny: Path, tmp_path: Path) -> None:
    out = tmp_path / "ddp.onnx"
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    cmd = [
        sys.executable, "-m", "torch.distributed.run", "--nproc-per-node", "2",
        "--master-port", "29533", "-m", "robotapp", *_train_args(tiny, out), "--threads", "1",
    ]  # fmt: skip
    done = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    summary = json.loads((tmp_path / "ddp.onnx.json").read_text())
    assert summary["processes"] == 2 and summary["iterations"] == 4
    assert done.stdout.count("trained 4 iterations") == 1  # rank 0 reports, rank 1 does not
    Detector(DetectorConfig(model_path=out))


def test_train_reads_the_mobilityaids_layout(tmp_path: Path) -> None:
    data = tmp_path / "ma"
    synth_dataset(data, frames=4, seed=6, workers=1, frames_per_scene=2, fmt="mobilityaids")
    sources = find_sources(data, "train")
    assert len(sources) == 1 and "MobilityAids" in sources[0].description
    done = run_robotapp(
        "train", "--data", str(data), "--image-set", "nonexistent", "--out",
        str(tmp_path / "m.onnx"), "--iterations", "2", "--rois-per-batch", "16",
    )  # fmt: skip
    assert done.returncode == 0, done.stderr[-3000:]
    assert "no validation data" in done.stdout


def test_bad_data_paths_are_named(tmp_path: Path) -> None:
    with pytest.raises(TrainDataError, match="nothing to train on"):
        find_sources(tmp_path)
    done = run_robotapp("train", "--data", str(tmp_path / "missing"), "--out", "x.onnx")
    assert done.returncode == 2 and "missing" in done.stderr and "not a folder" in done.stderr


def test_resume_from_a_foreign_checkpoint_is_refused_clearly(tiny: Path, tmp_path: Path) -> None:
    from robotapp.tools.train.trainer import CheckpointError, train

    ck = tmp_path / "ck"
    ck.mkdir()
    (ck / "checkpoint.pt").write_bytes(b"not a checkpoint")
    cfg = TrainConfig(iterations=2, rois_per_batch=16)
    with pytest.raises(CheckpointError, match="cannot resume"):
        train([str(tiny)], tmp_path / "m.onnx", cfg, checkpoint_dir=ck, resume=True)
    with pytest.raises(TrainDataError, match="nothing to train on"):  # before any iteration
        train([str(tiny)], tmp_path / "m.onnx", cfg, val=[str(tmp_path / "ck")])


def test_init_fine_tunes_from_the_weights_of_a_checkpoint(tiny: Path, tmp_path: Path) -> None:
    from robotapp.tools.train.trainer import CheckpointError, train

    cfg = TrainConfig(iterations=2, rois_per_batch=16, val_every=100)
    train([str(tiny)], tmp_path / "a.onnx", cfg)
    # one step with a vanishing rate: the weights must stay those of the checkpoint
    still = dataclasses.replace(cfg, iterations=1, lr=1e-12, momentum=0.0, weight_decay=0.0)
    summary = train([str(tiny)], tmp_path / "b.onnx", still, init=tmp_path / "a.onnx.ckpt")
    assert summary["init"] == str(tmp_path / "a.onnx.ckpt") and summary["iterations"] == 1
    a = torch.load(tmp_path / "a.onnx.ckpt" / "checkpoint.pt", weights_only=False)
    b = torch.load(tmp_path / "b.onnx.ckpt" / "checkpoint.pt", weights_only=False)
    assert b["iteration"] == 1  # a new run, not a continuation of a's two iterations
    weights = [k for k in a["model"] if "running_" not in k and "num_batches" not in k]
    for key in weights:
        torch.testing.assert_close(b["model"][key], a["model"][key], rtol=0, atol=1e-6)
    scratch = train([str(tiny)], tmp_path / "c.onnx", still)
    c = torch.load(tmp_path / "c.onnx.ckpt" / "checkpoint.pt", weights_only=False)
    assert scratch["init"] is None
    assert any(not torch.equal(c["model"][k], a["model"][k]) for k in weights)
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a checkpoint")
    with pytest.raises(CheckpointError, match="cannot take initial weights"):
        train([str(tiny)], tmp_path / "d.onnx", still, init=bad)


# -- training frames through the canonical camera ----------------------------------------
def _vga_frame() -> tuple[np.ndarray, Intrinsics, list[Annotation]]:
    """A 640x480 Kinect v1-like frame: a floor-to-wall ramp with holes, and three people:
    one in the middle, one at the left edge, one whose box runs past the right border
    (the VGA view is narrower than qHD's, so all three lie in the canonical view)."""
    intr = Intrinsics(width=640, height=480, fx=580.0, fy=580.0, cx=319.5, cy=239.5)
    rng = np.random.default_rng(3)
    depth = np.linspace(0.6, 7.5, 640, dtype=np.float32)[None, :].repeat(480, 0)
    depth = depth + rng.normal(0, 0.02, depth.shape).astype(np.float32)
    depth[rng.random(depth.shape) < 0.05] = 0.0
    depth[255:286, 315:346] = 3.0  # the pedestrian's centre, (330, 270)
    people = [
        Annotation("pedestrian", (300.0, 120.0, 360.0, 420.0)),
        Annotation("walker", (0.0, 200.0, 80.0, 470.0)),
        Annotation("wheelchair", (610.0, 300.0, 700.0, 479.0)),
    ]
    return depth, intr, people


def test_a_vga_training_image_is_the_detectors_canonical_input(tmp_path: Path) -> None:
    """The training image of a 640x480 frame equals what the detector feeds the network
    for the same depth (the re-projection into the model's qHD canonical camera), and its
    boxes sit where the detector maps the frame's pixels."""
    depth, intr, people = _vga_frame()
    enc = Encoding()
    detector = Detector(DetectorConfig(model_path=ROOT / "models" / "detector.onnx"))
    assert same_camera(detector.meta.canonical_camera, enc.camera)
    served, geometry = detector.encode(depth, intr)
    assert isinstance(geometry, InputGeometry)
    image, boxes, labels = frame_image(depth, intr, people, enc)
    assert image.shape == (270, 480, 3) and np.array_equal(image, served)
    # not the old stretch: the VGA view is narrower than qHD, its sides are no reading
    assert not np.array_equal(image, enc.image(depth))
    assert (image[:, 0] == INVALID_RGB).all() and (image[:, -1] == INVALID_RGB).all()
    expected = geometry.to_input(np.array([p.box for p in people], np.float32))
    inside = inside_fraction(expected, 270, 480) >= MIN_VISIBLE
    assert inside.sum() >= 2
    np.testing.assert_allclose(boxes, np.clip(expected[inside], 0, [480, 270, 480, 270]))
    kept = [p for p, k in zip(people, inside, strict=True) if k]
    assert labels.tolist() == [CLASSES.index(p.cls) for p in kept]
    # the box and the image agree: the person's depth (a 3.0 m block around its box
    # centre in the frame) lies at the centre of its mapped box in the training image
    x1, y1, x2, y2 = boxes[0]
    u, v = int((x1 + x2) / 2), int((y1 + y2) / 2)
    assert (image[v, u] == jet_encode(np.full((1, 1), 3.0, np.float32))[0, 0]).all()
    # the candidates go through the same map
    assert len(_candidates(intr, CameraMount(z=1.0), enc)) > 0


def test_a_box_outside_the_canonical_view_is_left_out_and_a_partial_one_clipped() -> None:
    boxes = np.array([[-100, 0, -10, 100], [-20, 0, 80, 100], [400, 200, 500, 300]], np.float32)
    labels = np.array([1, 2, 3], np.int64)
    kept, kept_labels = visible_boxes(boxes, labels, 270, 480)
    assert kept_labels.tolist() == [2, 3]
    np.testing.assert_allclose(kept, [[0, 0, 80, 100], [400, 200, 480, 270]])


def test_a_canonical_camera_frame_keeps_the_plain_scaling() -> None:
    """A frame of the canonical camera (qHD) is not resampled: the image is the plain
    nearest resize and the boxes the (W_in / W, H_in / H) scaling, bit for bit."""
    intr = Intrinsics.kinect2_qhd()
    rng = np.random.default_rng(4)
    depth = rng.uniform(0.5, 8.0, (540, 960)).astype(np.float32)
    people = [Annotation("crutches", (-30.5, 10.25, 130.75, 539.0))]
    enc = Encoding()
    assert enc.canonical_map(intr) is None
    image, boxes, _ = frame_image(depth, intr, people, enc)
    assert np.array_equal(image, enc.image(depth))
    sx, sy = 480 / 960, 270 / 540
    b = people[0].box
    assert boxes.tolist() == [
        np.array([b[0] * sx, b[1] * sy, b[2] * sx, b[3] * sy], np.float32).tolist()
    ]


def test_operating_point_sweep_counts_hits_and_false_alarms_per_threshold() -> None:
    """Two people; three detections: a hit at 0.95, a wrong class at 0.8 (a false alarm
    and its person missed), a hit at 0.6. Precision and recall follow at each threshold."""
    gts = [
        GtBox(0, "pedestrian", (10, 10, 50, 100), False),
        GtBox(1, "walker", (10, 10, 50, 100), False),
    ]
    hyps = [
        Hypothesis(0, "pedestrian", (11, 10, 50, 100), 0.95),
        Hypothesis(1, "wheelchair", (10, 10, 50, 100), 0.8),
        Hypothesis(1, "walker", (10, 12, 50, 100), 0.6),
    ]
    rows = {r["threshold"]: r for r in sweep(gts, hyps, (0.5, 0.7, 0.9, 0.99))}
    assert (rows[0.9]["tp"], rows[0.9]["fp"], rows[0.9]["recall"]) == (1, 0, 0.5)
    assert rows[0.7]["precision"] == pytest.approx(0.5) and rows[0.7]["recall"] == 0.5
    assert rows[0.5]["precision"] == pytest.approx(2 / 3) and rows[0.5]["recall"] == 1.0
    assert rows[0.99]["tp"] == 0 and rows[0.99]["precision"] == 1.0
    assert rows[0.5]["map_at"] > rows[0.9]["map_at"]
