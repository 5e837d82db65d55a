"""Detector stage: model contract, scoring, box decoding, voting, NMS."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import onnx
import onnxruntime as ort
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from robotapp.common.classes import CLASSES
from robotapp.common.types import Intrinsics
from robotapp.perception.detection.detector import (
    Detector,
    DetectorConfig,
    box_iou,
    decide,
    decode_deltas,
    nms,
    place,
    resize_nearest,
)
from robotapp.perception.detection.model_meta import ModelError, ModelMeta
from robotapp.perception.detection.types import RoiSet, Segment
from robotapp.tools.untrained_model import build_untrained_model, untrained_meta

H, W = 540, 960  # depth image (qHD)


@pytest.fixture(scope="module")
def model_path(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return build_untrained_model(tmp_path_factory.mktemp("model") / "untrained.onnx")


@pytest.fixture(scope="module")
def detector(model_path: Path) -> Detector:
    return Detector(DetectorConfig(model_path))


def _image(seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).integers(0, 256, (H, W, 3), dtype=np.uint8)


def _rois(n: int, seed: int = 0, segment: int = -1) -> RoiSet:
    rng = np.random.default_rng(seed)
    x1 = rng.uniform(0, W - 60, n)
    y1 = rng.uniform(0, H - 120, n)
    bw = rng.uniform(20, 200, n)
    bh = rng.uniform(60, 400, n)
    boxes = np.stack([x1, y1, np.minimum(x1 + bw, W), np.minimum(y1 + bh, H)], 1)
    return RoiSet(
        boxes=boxes.astype(np.float32),
        segment=np.full(n, segment, np.int32),
        template=np.ones(n, np.int8),
    )


def _edit_model(src: Path, dst: Path, edit) -> Path:
    model = onnx.load(str(src))
    edit(model)
    onnx.save(model, str(dst))
    return dst


def _set_prop(model: onnx.ModelProto, key: str, value: str | None) -> None:
    props = {p.key: p.value for p in model.metadata_props}
    if value is None:
        props.pop(key)
    else:
        props[key] = value
    del model.metadata_props[:]
    onnx.helper.set_model_props(model, props)


# -- model contract ------------------------------------------------------------------
def test_untrained_model_is_valid_and_loads(model_path: Path) -> None:
    onnx.checker.check_model(onnx.load(str(model_path)), full_check=True)
    sess = ort.InferenceSession(str(model_path), providers=["CPUExecutionProvider"])
    meta = ModelMeta.from_session(sess)
    assert meta == untrained_meta()
    assert meta.trained is False
    assert "untrained" in meta.description.lower()
    assert meta.classes == CLASSES


def test_untrained_model_is_deterministic(tmp_path: Path) -> None:
    a = build_untrained_model(tmp_path / "a.onnx", input_size=(64, 96), width=16, seed=3)
    b = build_untrained_model(tmp_path / "b.onnx", input_size=(64, 96), width=16, seed=3)
    assert a.read_bytes() == b.read_bytes()


def test_metadata_round_trip() -> None:
    meta = untrained_meta((100, 200))
    props = meta.to_props()
    assert all(isinstance(v, str) for v in props.values())
    assert json.loads(props["classes"]) == list(CLASSES)
    assert ModelMeta.from_props(props) == meta
    minmax = ModelMeta.from_props(
        {**{k: v for k, v in props.items() if k != "encoding_range_m"}, "encoding": "jet-minmax"}
    )
    assert minmax.encoding_range_m is None
    assert ModelMeta.from_props(minmax.to_props()) == minmax


@pytest.mark.parametrize(
    ("key", "value", "message"),
    [
        ("classes", None, "missing 'classes'"),
        ("robotapp.format", None, "missing 'robotapp.format'"),
        ("classes", json.dumps(["background", "pedestrian"]), "classes"),
        ("encoding", "grey", "encoding 'grey'"),
        ("encoding_range_m", None, "encoding_range_m"),
        ("input_height", "abc", "input_height"),
        ("pixel_scale", "[1, 1]", "pixel_scale"),
        ("bbox_normalization", '{"means": [0,0,0,0]}', "bbox_normalization"),
        ("trained", "yes", "trained"),
    ],
)
def test_bad_metadata_is_refused(key: str, value: str | None, message: str) -> None:
    props = untrained_meta().to_props()
    if value is None:
        props.pop(key)
    else:
        props[key] = value
    with pytest.raises(ModelError, match=message):
        ModelMeta.from_props(props)


def test_missing_key_in_model_file_is_refused(model_path: Path, tmp_path: Path) -> None:
    bad = _edit_model(model_path, tmp_path / "bad.onnx", lambda m: _set_prop(m, "trained", None))
    with pytest.raises(ModelError, match="missing 'trained'"):
        Detector(DetectorConfig(bad))


def test_wrong_classes_in_model_file_are_refused(model_path: Path, tmp_path: Path) -> None:
    swapped = list(CLASSES)
    swapped[1], swapped[2] = swapped[2], swapped[1]
    bad = _edit_model(
        model_path, tmp_path / "bad.onnx", lambda m: _set_prop(m, "classes", json.dumps(swapped))
    )
    with pytest.raises(ModelError, match="disagree"):
        Detector(DetectorConfig(bad))


def test_wrong_input_name_is_refused(model_path: Path, tmp_path: Path) -> None:
    def rename(m: onnx.ModelProto) -> None:
        m.graph.input[1].name = "boxes"
        for node in m.graph.node:
            node.input[:] = ["boxes" if i == "rois" else i for i in node.input]

    bad = _edit_model(model_path, tmp_path / "bad.onnx", rename)
    with pytest.raises(ModelError, match=r"inputs are \['image', 'boxes'\]"):
        Detector(DetectorConfig(bad))


class _Arg:
    def __init__(self, name: str, shape: list, type_: str = "tensor(float)") -> None:
        self.name, self.shape, self.type = name, shape, type_


class _FakeSession:
    """Duck-typed InferenceSession: ONNX Runtime itself refuses to load some bad graphs."""

    def __init__(self, inputs: list[_Arg], outputs: list[_Arg] | None = None) -> None:
        self._inputs = inputs
        self._outputs = outputs or [_Arg("scores", ["R", 6]), _Arg("deltas", ["R", 24])]

    def get_modelmeta(self):
        class _M:
            custom_metadata_map = untrained_meta().to_props()

        return _M()

    def get_inputs(self) -> list[_Arg]:
        return self._inputs

    def get_outputs(self) -> list[_Arg]:
        return self._outputs


def test_wrong_input_rank_or_dtype_is_refused() -> None:
    image = _Arg("image", [1, 3, 270, 480])
    assert ModelMeta.from_session(_FakeSession([image, _Arg("rois", ["R", 5])]))
    with pytest.raises(ModelError, match="'rois' has rank 3"):
        ModelMeta.from_session(_FakeSession([image, _Arg("rois", ["R", 5, 1])]))
    with pytest.raises(ModelError, match="'image' has rank 3"):
        ModelMeta.from_session(_FakeSession([_Arg("image", [3, 270, 480]), _Arg("rois", ["R", 5])]))
    with pytest.raises(ModelError, match="'rois' has type tensor\\(double\\)"):
        ModelMeta.from_session(_FakeSession([image, _Arg("rois", ["R", 5], "tensor(double)")]))
    with pytest.raises(ModelError, match="output 'scores' has dim 1 = 5"):
        ModelMeta.from_session(
            _FakeSession(
                [image, _Arg("rois", ["R", 5])],
                [_Arg("scores", ["R", 5]), _Arg("deltas", ["R", 24])],
            )
        )


def test_unloadable_model_is_refused(tmp_path: Path) -> None:
    bad = tmp_path / "junk.onnx"
    bad.write_bytes(b"not a model")
    with pytest.raises(ModelError, match="cannot load"):
        Detector(DetectorConfig(bad))


def test_input_size_disagreeing_with_metadata_is_refused(tmp_path: Path) -> None:
    good = build_untrained_model(tmp_path / "g.onnx", input_size=(64, 96), width=16)
    bad = _edit_model(good, tmp_path / "bad.onnx", lambda m: _set_prop(m, "input_width", "128"))
    with pytest.raises(ModelError, match="'image' has dim 3 = 96, expected 128"):
        Detector(DetectorConfig(bad))


def test_encoding_disagreeing_with_config_is_refused(model_path: Path) -> None:
    with pytest.raises(ModelError, match=r"encoding 'jet-fixed'.*expects 'jet-minmax'"):
        Detector(DetectorConfig(model_path, expected_encoding="jet-minmax"))
    with pytest.raises(ModelError, match="encoding range"):
        Detector(DetectorConfig(model_path, expected_encoding_range_m=(0.5, 4.5)))
    Detector(DetectorConfig(model_path, expected_encoding="jet-fixed"))  # agrees


def test_classes_disagreeing_with_config_are_refused(model_path: Path) -> None:
    with pytest.raises(ModelError, match="config"):
        Detector(DetectorConfig(model_path, expected_classes=(*CLASSES, "dog")))


def test_config_refuses_tuple_threshold(model_path: Path) -> None:
    with pytest.raises(ValueError, match="score_threshold"):
        DetectorConfig(model_path, score_threshold=(0.9,))  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="threads"):
        DetectorConfig(model_path, threads=0)


def test_thread_count_reaches_session_options(model_path: Path) -> None:
    det = Detector(DetectorConfig(model_path, threads=3))
    assert det.session_options.intra_op_num_threads == 3
    assert det.session.get_session_options().intra_op_num_threads == 3
    assert (
        det.session.get_session_options().graph_optimization_level
        == ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    )


# -- scoring -------------------------------------------------------------------------
@pytest.mark.parametrize("n", [1, 450])
def test_score_shapes(detector: Detector, n: int) -> None:
    scores, boxes = detector.score(_image(), _rois(n))
    assert scores.shape == (n, 6) and scores.dtype == np.float32
    assert boxes.shape == (n, 6, 4) and boxes.dtype == np.float32
    np.testing.assert_allclose(scores.sum(1), 1.0, atol=1e-5)
    assert (boxes[..., 0::2] >= 0).all() and (boxes[..., 0::2] <= W).all()
    assert (boxes[..., 1::2] >= 0).all() and (boxes[..., 1::2] <= H).all()


def test_score_dsw_size_is_chunked(model_path: Path) -> None:
    det = Detector(DetectorConfig(model_path, max_rois_per_batch=8192))
    scores, boxes = det.score(_image(), _rois(29_000))
    assert scores.shape == (29_000, 6)
    assert boxes.shape == (29_000, 6, 4)
    assert np.isfinite(scores).all() and np.isfinite(boxes).all()


def test_chunking_gives_the_same_result(model_path: Path, detector: Detector) -> None:
    chunked = Detector(DetectorConfig(model_path, max_rois_per_batch=3))
    rois = _rois(10, seed=4)
    s1, b1 = detector.score(_image(1), rois)
    s2, b2 = chunked.score(_image(1), rois)
    np.testing.assert_allclose(s1, s2, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(b1, b2, rtol=1e-5, atol=1e-3)


def test_score_with_no_rois(detector: Detector) -> None:
    s, b = detector.score(_image(), _rois(0))
    assert s.shape == (0, 6) and b.shape == (0, 6, 4)


def test_resize_nearest() -> None:
    img = np.arange(4 * 6).reshape(4, 6)
    np.testing.assert_array_equal(resize_nearest(img, 2, 3), img[1::2, 1::2])
    assert resize_nearest(img, 4, 6) is img
    assert resize_nearest(np.zeros((540, 960, 3), np.uint8), 270, 480).shape == (270, 480, 3)


# -- box decoding --------------------------------------------------------------------
def test_decode_deltas_by_hand() -> None:
    roi = np.array([[10.0, 20.0, 50.0, 100.0]])  # w 40, h 80, centre (30, 60)
    d = np.zeros((1, 24))
    d[0, 4:8] = [1.0, -0.5, np.log(2.0) / 0.2, 0.0]  # class 1, normalised
    out = decode_deltas(roi, d, means=(0, 0, 0, 0), stds=(0.1, 0.1, 0.2, 0.2))
    # raw deltas: dx 0.1, dy -0.05, dw log 2, dh 0
    # x = 0.1*40 + 30 = 34, y = -0.05*80 + 60 = 56, w' = 80, h' = 80
    np.testing.assert_allclose(out[0, 1], [34 - 40, 56 - 40, 34 + 40, 56 + 40])
    np.testing.assert_allclose(out[0, 0], roi[0])  # zero deltas: the ROI itself
    means = decode_deltas(roi, np.zeros((1, 24)), means=(0.25, 0, 0, 0), stds=(1, 1, 1, 1))
    np.testing.assert_allclose(means[0, 3], [20.0, 20.0, 60.0, 100.0])  # shifted by w/4


def test_decode_deltas_clips_huge_scale() -> None:
    out = decode_deltas(np.array([[0.0, 0.0, 10.0, 10.0]]), np.full((1, 24), 1e4))
    assert np.isfinite(out).all()


# -- decision ------------------------------------------------------------------------
def _onehot(labels: list[int], score: float) -> np.ndarray:
    s = np.full((len(labels), 6), (1 - score) / 5)
    s[np.arange(len(labels)), labels] = score
    return s


def _boxes_for(rois: RoiSet) -> np.ndarray:
    return np.repeat(rois.boxes[:, None, :].astype(np.float64), 6, axis=1)


def test_voting_picks_majority_class_and_best_proposal() -> None:
    # segment 0: 3 votes wheelchair (2), 2 votes pedestrian (1) with higher scores
    labels = [2, 2, 1, 1, 2]
    scores = _onehot(labels, 0.95)
    scores[2, 1] = scores[3, 1] = 0.99
    scores[4, 2] = 0.97  # best wheelchair proposal
    boxes = np.tile([100.0, 100.0, 200.0, 400.0], (5, 1)) + np.arange(5)[:, None]
    rois = RoiSet(boxes.astype(np.float32), np.zeros(5, np.int32), np.ones(5, np.int8))
    out = decide(scores, _boxes_for(rois), rois, threshold=0.9, nms_iou=0.3)
    assert len(out) == 1
    assert (out[0].roi, out[0].label, out[0].votes) == (4, 2, 3)


def test_background_majority_is_no_person_only_when_background_votes() -> None:
    scores = _onehot([0, 0, 0, 1, 1], 0.95)
    rois = RoiSet(
        np.tile([10.0, 10.0, 50.0, 100.0], (5, 1)).astype(np.float32),
        np.zeros(5, np.int32),
        np.ones(5, np.int8),
    )
    assert decide(scores, _boxes_for(rois), rois, 0.9, 0.3, background_votes=True) == []
    # the paper's eq. 3: every proposal votes its best person class (here all class 1)
    out = decide(scores, _boxes_for(rois), rois, 0.9, 0.3)
    assert [(d.label, d.votes) for d in out] == [(1, 5)]


def test_threshold_is_respected() -> None:
    rois = RoiSet(
        np.array([[10, 10, 50, 100], [300, 10, 340, 100]], np.float32),
        np.array([0, 1], np.int32),
        np.ones(2, np.int8),
    )
    scores = _onehot([1, 1], 0.95)
    scores[1] = _onehot([1], 0.89)[0]
    out = decide(scores, _boxes_for(rois), rois, 0.9, 0.3)
    assert [d.roi for d in out] == [0]
    exact = _onehot([1, 1], 0.9)
    assert len(decide(exact, _boxes_for(rois), rois, 0.9, 0.3)) == 2  # >= threshold


def test_nms_across_segments_and_dsw() -> None:
    # segments 0 and 1 overlap heavily, segment 2 is apart; two DSW ROIs overlap.
    boxes = np.array(
        [
            [100, 100, 200, 400],
            [105, 100, 205, 400],
            [500, 100, 600, 400],
            [700, 100, 800, 400],
            [702, 100, 802, 400],
            [0, 0, 30, 30],
        ],
        np.float32,
    )
    rois = RoiSet(boxes, np.array([0, 1, 2, -1, -1, -1], np.int32), np.ones(6, np.int8))
    scores = _onehot([1, 3, 5, 2, 2, 0], 0.95)
    scores[1, 3] = 0.97
    scores[3, 2] = 0.92
    out = decide(scores, _boxes_for(rois), rois, 0.9, 0.3)
    assert sorted((d.roi, d.label) for d in out) == [(1, 3), (2, 5), (4, 2)]
    assert out[0].roi == 1  # highest score first


def test_place_positions() -> None:
    intr = Intrinsics(width=W, height=H, fx=500.0, fy=500.0, cx=480.0, cy=270.0)
    seg = Segment(7, (0.0, 0.0, 4.0), (4.0, 0.0, 1.0), (4.0, 0.0), 1.7, (0, 0, 1, 1), 100)
    rois = RoiSet(
        np.array([[530, 100, 630, 440], [0, 0, 50, 50]], np.float32),
        np.array([7, -1], np.int32),
        np.ones(2, np.int8),
    )
    scores = _onehot([1, 1], 0.95)
    boxes = _boxes_for(rois)

    def to_world(p: np.ndarray) -> np.ndarray:
        return np.stack([p[:, 2] + 1.0, -p[:, 0]], axis=1)

    dets = place(decide(scores, boxes, rois, 0.9, 0.3), scores, boxes, rois, [seg], to_world, intr)
    assert len(dets) == 2
    d = next(x for x in dets if x.segment == 7)
    assert d.distance_m == 4.0 and d.label == 1 and d.score == pytest.approx(0.95)
    np.testing.assert_allclose(d.position_optical, [(580 - 480) * 4 / 500, 0.0, 4.0])
    np.testing.assert_allclose(d.position_world, [5.0, -0.8])
    dsw = next(x for x in dets if x.segment == -1)
    assert np.isnan(dsw.distance_m) and np.isnan(dsw.position_world).all()
    with_dist = place(
        decide(scores, boxes, rois, 0.9, 0.3),
        scores,
        boxes,
        rois,
        [seg],
        to_world,
        intr,
        distance_for_box=lambda box: 2.0,
    )
    assert next(x for x in with_dist if x.segment == -1).distance_m == 2.0


def test_detect_end_to_end_untrained(detector: Detector) -> None:
    intr = Intrinsics.kinect2_qhd()
    rois = _rois(50, segment=0)
    seg = Segment(0, (0.0, 0.0, 3.0), (3.0, 0.0, 1.0), (3.0, 0.0), 1.7, (0, 0, 1, 1), 100)
    # untrained scores are ~1/6: nothing passes 0.9
    assert detector.detect(_image(), rois, [seg], lambda p: p[:, :2], intr) == []


# -- NMS -----------------------------------------------------------------------------
def _nms_brute(boxes: np.ndarray, scores: np.ndarray, thr: float) -> list[int]:
    order = sorted(range(len(scores)), key=lambda i: (-scores[i], i))
    keep: list[int] = []
    for i in order:
        if all(box_iou(boxes[i], boxes[k])[0, 0] <= thr for k in keep):
            keep.append(i)
    return keep


_box = st.tuples(
    st.integers(0, 50), st.integers(0, 50), st.integers(1, 40), st.integers(1, 40)
).map(lambda t: [t[0], t[1], t[0] + t[2], t[1] + t[3]])


@settings(max_examples=200, deadline=None)
@given(
    st.lists(st.tuples(_box, st.integers(0, 5)), min_size=0, max_size=25),
    st.sampled_from([0.0, 0.1, 0.3, 0.5, 0.7, 1.0]),
)
def test_nms_matches_brute_force(items: list, thr: float) -> None:
    boxes = np.array([b for b, _ in items], np.float64).reshape(-1, 4)
    scores = np.array([s / 5 for _, s in items], np.float64)
    assert nms(boxes, scores, thr).tolist() == _nms_brute(boxes, scores, thr)


def test_box_iou_simple() -> None:
    a = np.array([[0, 0, 10, 10]])
    b = np.array([[5, 0, 15, 10], [20, 20, 30, 30]])
    np.testing.assert_allclose(box_iou(a, b), [[50 / 150, 0.0]])
