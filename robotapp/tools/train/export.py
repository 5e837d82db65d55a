"""ONNX export of the trained :class:`~robotapp.tools.train.network.FastRCNN`.

The graph is written node by node from the module tree through a translation table
(torch module -> ONNX nodes), with the weights of the eval-mode model:

==================  ==========================================================
``ConvBN``          ``Conv`` (batch norm folded: W' = W g / sqrt(v + eps),
                    b' = beta - mu g / sqrt(v + eps)) + ``Relu``
``MaxPool2d``       ``MaxPool`` (3x3, same stride and padding)
``Inception``       its four branches + ``Concat`` (axis 1)
``RoIAlign``        rois [R,5] -> ``Split`` -> batch indices (``Cast`` int64) and
                    boxes -> native ``RoiAlign`` (avg, half_pixel, same output
                    size, spatial scale and sampling ratio)
``fc``              ``Flatten`` + ``Gemm`` + ``Relu``
``cls``             ``Gemm`` + ``Softmax`` (axis 1) = output ``scores``
``bbox``            ``Gemm`` = output ``deltas``
==================  ==========================================================

Why a table and not ``torch.onnx.export``: the exporter would have to trace our
pure-torch RoI Align (gathers and index arithmetic, several times slower in ONNX
Runtime than its native ``RoiAlign``) or be taught a custom symbolic, and its
behaviour changes between torch releases; the table is short, has no torch version
dependence, and a test checks the ONNX model against torch to 1e-4.

The model carries the metadata of :mod:`robotapp.perception.detection.model_meta` plus
``robotapp.training`` (JSON: how it was trained). Its ``camera`` (the canonical camera every
frame is re-projected into) is always written: the metadata's own, else the ``camera``
given to :func:`to_onnx`, else the simulated world's sensor
(:data:`~robotapp.perception.detection.model_meta.DEFAULT_CAMERA`, Kinect v2 qHD), which
the training renders use.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import onnx
import torch
from onnx import TensorProto, helper, numpy_helper
from torch import nn

from robotapp.common.types import Intrinsics
from robotapp.perception.detection.model_meta import DEFAULT_CAMERA, ModelMeta, camera_json
from robotapp.tools.onnx_model import save_detector
from robotapp.tools.train.network import ConvBN, FastRCNN, Inception
from robotapp.tools.train.roi_align import RoIAlign


class _Graph:
    def __init__(self) -> None:
        self.nodes: list[onnx.NodeProto] = []
        self.inits: list[TensorProto] = []
        self._n = 0

    def name(self, stem: str) -> str:
        self._n += 1
        return f"{stem}_{self._n}"

    def init(self, stem: str, array: np.ndarray) -> str:
        name = self.name(stem)
        self.inits.append(numpy_helper.from_array(np.ascontiguousarray(array), name))
        return name

    def node(self, op: str, inputs: list[str], output: str | None = None, **attrs: Any) -> str:
        out = output or self.name(op.lower())
        self.nodes.append(helper.make_node(op, inputs, [out], **attrs))
        return out


def _np(t: torch.Tensor) -> np.ndarray:
    return t.detach().cpu().numpy().astype(np.float32)


def _conv_bn(g: _Graph, m: ConvBN, x: str) -> str:
    conv, bn = m[0], m[1]
    assert isinstance(conv, nn.Conv2d) and isinstance(bn, nn.BatchNorm2d)
    gain = bn.weight / torch.sqrt(bn.running_var + bn.eps)
    weight = conv.weight * gain[:, None, None, None]
    bias = bn.bias - bn.running_mean * gain
    if conv.bias is not None:
        bias = bias + conv.bias * gain
    k = conv.kernel_size
    p = conv.padding
    y = g.node(
        "Conv",
        [x, g.init("conv.w", _np(weight)), g.init("conv.b", _np(bias))],
        kernel_shape=list(k),
        strides=list(conv.stride),
        pads=[p[0], p[1], p[0], p[1]],
    )
    return g.node("Relu", [y])


def _max_pool(g: _Graph, m: nn.MaxPool2d, x: str) -> str:
    k, s, p = (
        int(v) if not isinstance(v, tuple) else int(v[0])
        for v in (m.kernel_size, m.stride, m.padding)
    )
    if m.ceil_mode or m.dilation not in (1, (1, 1)):
        raise NotImplementedError("MaxPool2d with ceil_mode or dilation is not translated")
    return g.node("MaxPool", [x], kernel_shape=[k, k], strides=[s, s], pads=[p, p, p, p])


def _module(g: _Graph, m: nn.Module, x: str) -> str:
    """Translate one backbone module (the table in the module docstring)."""
    if isinstance(m, ConvBN):
        return _conv_bn(g, m, x)
    if isinstance(m, nn.MaxPool2d):
        return _max_pool(g, m, x)
    if isinstance(m, Inception):
        branches = [_sequence(g, b, x) for b in (m.b1, m.b2, m.b3, m.b4)]
        return g.node("Concat", branches, axis=1)
    if isinstance(m, nn.Sequential):
        return _sequence(g, m, x)
    raise NotImplementedError(f"no ONNX translation for {type(m).__name__}")


def _sequence(g: _Graph, m: nn.Module, x: str) -> str:
    if isinstance(m, ConvBN):
        return _conv_bn(g, m, x)
    if isinstance(m, nn.Sequential):
        for child in m:
            x = _module(g, child, x)
        return x
    return _module(g, m, x)


def _roi_align(g: _Graph, m: RoIAlign, features: str) -> str:
    batch, boxes = "roi_batch", "roi_boxes"
    g.nodes.append(
        helper.make_node(
            "Split", ["rois", g.init("split", np.array([1, 4], np.int64))], [batch, boxes], axis=1
        )
    )
    squeezed = g.node("Squeeze", [batch, g.init("axis", np.array([1], np.int64))])
    index = g.node("Cast", [squeezed], to=TensorProto.INT64)
    return g.node(
        "RoiAlign",
        [features, boxes, index],
        mode="avg",
        output_height=m.output_size[0],
        output_width=m.output_size[1],
        sampling_ratio=m.sampling_ratio,
        spatial_scale=m.spatial_scale,
        coordinate_transformation_mode="half_pixel",
    )


def _gemm(g: _Graph, m: nn.Linear, x: str, output: str | None = None) -> str:
    return g.node(
        "Gemm", [x, g.init("fc.w", _np(m.weight)), g.init("fc.b", _np(m.bias))], output, transB=1
    )


def to_onnx(
    model: FastRCNN,
    meta: ModelMeta,
    path: str | Path,
    training: dict[str, Any] | None = None,
    camera: Intrinsics | None = None,
) -> Path:
    """Write ``model`` (weights as they are, batch norm with its running statistics)
    as an ONNX detector with ``meta`` (its input size must be the one trained on) and
    return the path. ``camera``: the camera the training images were taken with, recorded
    as the model's ``camera`` when ``meta`` has none (module docstring). Checked with
    ``onnx.checker``; written atomically."""
    model = model.eval()
    h, w = meta.input_height, meta.input_width
    g = _Graph()
    with torch.no_grad():
        features = _sequence(g, model.backbone, "image")
        pooled = _roi_align(g, model.roi_align, features)
        flat = g.node("Flatten", [pooled], axis=1)
        hidden = g.node("Relu", [_gemm(g, model.fc, flat)])
        logits = _gemm(g, model.cls, hidden)
        g.node("Softmax", [logits], "scores", axis=1)
        _gemm(g, model.bbox, hidden, "deltas")
    props = meta.to_props()
    props.setdefault("camera", camera_json(camera or DEFAULT_CAMERA))
    if training is not None:
        props["robotapp.training"] = json.dumps(training, sort_keys=True)
    return save_detector(
        g.nodes, g.inits, "fast_rcnn_googlenet_xxs", (h, w), props, "robotapp.tools.train", path
    )
