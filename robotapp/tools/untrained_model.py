"""An untrained but structurally real Fast R-CNN detector in ONNX, for tests and timing.

The graph follows the contract of :mod:`robotapp.perception.detection.model_meta`:

    image [1,3,H,W] -> 4 x (Conv 3x3 stride 2, pad 1 + Relu)      backbone, stride 16
                    -> RoiAlign(output 6x6, spatial_scale 1/16, avg, half_pixel)
    rois [R,5] -> Split -> batch_indices (int64 [R]), boxes [R,4]  -^
                    -> Flatten [R, C*36] -> Gemm(fc, hidden) + Relu
                    -> Gemm(cls, 6) -> Softmax(axis 1) = scores [R,6]
                    -> Gemm(bbox, 24)                 = deltas [R,24]

Channels 3 -> w/4 -> w/2 -> w -> w (``width`` = w, default 64), fc hidden 256.

FLOPs (multiply-add = 2) at the default input 270x480, w = 64:

- backbone (once per image / per chunk of ROIs):
  conv1 135x240x16x27x2 = 28 M, conv2 68x120x32x144x2 = 75 M,
  conv3 34x60x64x288x2 = 75 M, conv4 17x30x64x576x2 = 38 M; about 0.22 GFLOP.
- head per ROI: fc 2304x256x2 = 1.18 M, cls + bbox 256x30x2 = 0.015 M, RoiAlign
  sampling ~ 64x36x4 bilinear taps (small); about 1.2 MFLOP.

So 450 ROIs (segment proposals) cost ~0.53 GFLOP in the head (2.4x the backbone)
and 29,000 ROIs (dense sliding window) ~35 GFLOP (160x the backbone): the head
dominates as in the paper, where the DSW baseline is far slower than the local
proposals. The ratio head/backbone is higher than VGG16 Fast R-CNN's (whose
backbone is heavy) and of the same kind as a small backbone (GoogLeNet-xxs) with a
fully connected head.

Weights: He-normal (std sqrt(2/fan_in)) for conv and fc, N(0, 0.01) for the class
head and N(0, 0.001) for the box head (Fast R-CNN's init), biases 0, all from
``numpy.random.default_rng(seed)``: the same seed gives the same file. With random
weights the scores are close to uniform (~1/6), so nothing passes a 0.9 threshold.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import onnx
from onnx import TensorProto, helper, numpy_helper

from robotapp.common.classes import CLASSES
from robotapp.perception.detection.model_meta import BBOX_MEANS, BBOX_STDS, ModelMeta
from robotapp.tools.onnx_model import save_detector

STRIDE = 16
POOL = 6
HIDDEN = 256


def untrained_meta(input_size: tuple[int, int] = (270, 480)) -> ModelMeta:
    """Metadata of the untrained model: jet-fixed 0.5-8 m, ImageNet-like pixel norm."""
    return ModelMeta(
        input_height=int(input_size[0]),
        input_width=int(input_size[1]),
        encoding="jet-fixed",
        encoding_range_m=(0.5, 8.0),
        pixel_mean=(127.5, 127.5, 127.5),
        pixel_scale=(1 / 127.5, 1 / 127.5, 1 / 127.5),
        bbox_means=BBOX_MEANS,
        bbox_stds=BBOX_STDS,
        trained=False,
        description=(
            "UNTRAINED Fast R-CNN with random weights: for tests and timing only, "
            "not for detecting anything (until the trained model exists)."
        ),
    )


def build_untrained_model(
    path: str | Path,
    input_size: tuple[int, int] = (270, 480),
    seed: int = 0,
    width: int = 64,
) -> Path:
    """Write the untrained detector to ``path`` (ONNX, opset 17) and return the path.

    ``input_size`` = (H, W) of the network input; ``width`` = channels of the last
    backbone convolutions (multiple of 4). Checked with ``onnx.checker``.
    """
    h, w = int(input_size[0]), int(input_size[1])
    if h < STRIDE or w < STRIDE:
        raise ValueError(f"input_size {input_size} is smaller than the stride {STRIDE}")
    if width < 4 or width % 4:
        raise ValueError(f"width must be a positive multiple of 4, got {width}")
    rng = np.random.default_rng(seed)
    n_cls = len(CLASSES)
    inits: list[TensorProto] = []
    nodes: list[onnx.NodeProto] = []

    def init(name: str, array: np.ndarray) -> str:
        inits.append(numpy_helper.from_array(np.ascontiguousarray(array), name))
        return name

    def normal(shape: tuple[int, ...], std: float) -> np.ndarray:
        return (rng.standard_normal(shape) * std).astype(np.float32)

    # backbone
    chans = [3, width // 4, width // 2, width, width]
    x = "image"
    for i in range(4):
        cin, cout = chans[i], chans[i + 1]
        wt = init(f"conv{i + 1}.w", normal((cout, cin, 3, 3), np.sqrt(2.0 / (cin * 9))))
        b = init(f"conv{i + 1}.b", np.zeros(cout, np.float32))
        nodes.append(
            helper.make_node(
                "Conv",
                [x, wt, b],
                [f"conv{i + 1}"],
                kernel_shape=[3, 3],
                strides=[2, 2],
                pads=[1, 1, 1, 1],
            )
        )
        nodes.append(helper.make_node("Relu", [f"conv{i + 1}"], [f"relu{i + 1}"]))
        x = f"relu{i + 1}"

    # rois [R,5] -> batch_indices int64 [R], boxes [R,4]
    init("split_sizes", np.array([1, 4], np.int64))
    init("axis1", np.array([1], np.int64))
    nodes += [
        helper.make_node("Split", ["rois", "split_sizes"], ["roi_batch", "roi_boxes"], axis=1),
        helper.make_node("Squeeze", ["roi_batch", "axis1"], ["roi_batch_1d"]),
        helper.make_node("Cast", ["roi_batch_1d"], ["batch_indices"], to=TensorProto.INT64),
        helper.make_node(
            "RoiAlign",
            [x, "roi_boxes", "batch_indices"],
            ["pooled"],
            mode="avg",
            output_height=POOL,
            output_width=POOL,
            sampling_ratio=2,
            spatial_scale=1.0 / STRIDE,
            coordinate_transformation_mode="half_pixel",
        ),
        helper.make_node("Flatten", ["pooled"], ["flat"], axis=1),
    ]
    fan = width * POOL * POOL
    init("fc.w", normal((HIDDEN, fan), np.sqrt(2.0 / fan)))
    init("fc.b", np.zeros(HIDDEN, np.float32))
    init("cls.w", normal((n_cls, HIDDEN), 0.01))
    init("cls.b", np.zeros(n_cls, np.float32))
    init("bbox.w", normal((4 * n_cls, HIDDEN), 0.001))
    init("bbox.b", np.zeros(4 * n_cls, np.float32))
    nodes += [
        helper.make_node("Gemm", ["flat", "fc.w", "fc.b"], ["fc"], transB=1),
        helper.make_node("Relu", ["fc"], ["fc_relu"]),
        helper.make_node("Gemm", ["fc_relu", "cls.w", "cls.b"], ["logits"], transB=1),
        helper.make_node("Softmax", ["logits"], ["scores"], axis=1),
        helper.make_node("Gemm", ["fc_relu", "bbox.w", "bbox.b"], ["deltas"], transB=1),
    ]

    return save_detector(
        nodes,
        inits,
        "fast_rcnn_untrained",
        (h, w),
        untrained_meta((h, w)).to_props(),
        "robotapp.tools.untrained_model",
        path,
    )
