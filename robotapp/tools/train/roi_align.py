"""RoI Align in plain torch, with exactly the semantics of ONNX ``RoiAlign`` (opset 16+).

ONNX ``RoiAlign`` with ``mode="avg"``, ``coordinate_transformation_mode="half_pixel"``,
``sampling_ratio`` g > 0, output P_h x P_w and ``spatial_scale`` s, as ONNX Runtime
computes it. For a ROI (x1, y1, x2, y2) in input pixels:

    x_0 = s x1 - 1/2,  y_0 = s y1 - 1/2,  w = s (x2 - x1),  h = s (y2 - y1)
    (no clamp of w, h to >= 1: half_pixel mode)
    bin (i, j), sample (a, b), a, b in 0..g-1:
        y = y_0 + i h / P_h + (a + 1/2) h / (g P_h)
        x = x_0 + j w / P_w + (b + 1/2) w / (g P_w)
    value(y, x) = 0 if y < -1 or y > H or x < -1 or x > W, else bilinear
        interpolation of the feature map at (max(y, 0), max(x, 0)), where a
        coordinate at or beyond the last row/column takes that row/column
    out[r, c, i, j] = (1 / g^2) sum_{a, b} value(y, x)

:func:`roi_align` is differentiable with respect to the features (not the boxes, as
in Fast R-CNN). :class:`RoIAlign` is the module the network uses; the ONNX export
(:mod:`robotapp.tools.train.export`) maps it to the native ``RoiAlign`` node, and a test
checks the two agree.

Why our own and not torchvision's ``roi_align``: the issue asks for plain torch, and
torchvision's ``aligned=True`` differs from ONNX Runtime in the bounds test, so the
exported model would not reproduce training to 1e-4.
"""

from __future__ import annotations

import torch
from torch import nn


def roi_align(
    features: torch.Tensor,
    rois: torch.Tensor,
    output_size: tuple[int, int],
    spatial_scale: float,
    sampling_ratio: int = 2,
) -> torch.Tensor:
    """``features`` (N, C, H, W), ``rois`` (R, 5) rows (batch index, x1, y1, x2, y2) ->
    pooled (R, C, P_h, P_w) (module docstring)."""
    n, c, height, width = features.shape
    ph, pw = output_size
    g = int(sampling_ratio)
    r = rois.shape[0]
    if r == 0:
        return features.new_zeros((0, c, ph, pw))
    rois = rois.to(features.dtype)
    batch = rois[:, 0].long()
    x0 = rois[:, 1] * spatial_scale - 0.5
    y0 = rois[:, 2] * spatial_scale - 0.5
    w = (rois[:, 3] - rois[:, 1]) * spatial_scale
    h = (rois[:, 4] - rois[:, 2]) * spatial_scale
    # sample offsets within the ROI, in units of the ROI size: (i + (a + 1/2)/g) / P
    fy = (torch.arange(ph * g, dtype=features.dtype, device=features.device) + 0.5) / (g * ph)
    fx = (torch.arange(pw * g, dtype=features.dtype, device=features.device) + 0.5) / (g * pw)
    ys = y0[:, None] + h[:, None] * fy[None, :]  # (R, Sy)
    xs = x0[:, None] + w[:, None] * fx[None, :]  # (R, Sx)
    valid_y = (ys >= -1.0) & (ys <= height)
    valid_x = (xs >= -1.0) & (xs <= width)

    def axis(v: torch.Tensor, size: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        v = v.clamp(min=0.0)
        low = v.floor().long()
        at_end = low >= size - 1
        low = low.clamp(max=size - 1)
        high = torch.where(at_end, low, low + 1)
        v = torch.where(at_end, low.to(v.dtype), v)
        frac = v - low.to(v.dtype)
        return low, high, frac

    y_lo, y_hi, ly = axis(ys, height)
    x_lo, x_hi, lx = axis(xs, width)
    hy, hx = 1.0 - ly, 1.0 - lx
    # (N*H*W, C) rows: one index_select per bilinear tap (its backward an index_add),
    # instead of a per-ROI copy of the feature map
    flat = features.permute(0, 2, 3, 1).reshape(n * height * width, c)
    base = (batch * (height * width))[:, None, None]

    def tap(yi: torch.Tensor, xi: torch.Tensor) -> torch.Tensor:
        index = base + yi[:, :, None] * width + xi[:, None, :]  # (R, Sy, Sx)
        return flat.index_select(0, index.reshape(-1)).reshape(*index.shape, c)

    wy_lo, wy_hi = hy[:, :, None, None], ly[:, :, None, None]
    wx_lo, wx_hi = hx[:, None, :, None], lx[:, None, :, None]
    mask = (valid_y[:, :, None] & valid_x[:, None, :]).to(features.dtype)[..., None]
    value = (
        wy_lo * wx_lo * tap(y_lo, x_lo)
        + wy_lo * wx_hi * tap(y_lo, x_hi)
        + wy_hi * wx_lo * tap(y_hi, x_lo)
        + wy_hi * wx_hi * tap(y_hi, x_hi)
    ) * mask  # (R, Sy, Sx, C)
    value = value.permute(0, 3, 1, 2)
    return value.reshape(r, c, ph, g, pw, g).mean(dim=(3, 5))


class RoIAlign(nn.Module):
    """RoI Align layer (see :func:`roi_align`); exported as ONNX ``RoiAlign``."""

    def __init__(self, output_size: tuple[int, int], spatial_scale: float, sampling_ratio: int):
        super().__init__()
        self.output_size = (int(output_size[0]), int(output_size[1]))
        self.spatial_scale = float(spatial_scale)
        self.sampling_ratio = int(sampling_ratio)

    def forward(self, features: torch.Tensor, rois: torch.Tensor) -> torch.Tensor:
        return roi_align(features, rois, self.output_size, self.spatial_scale, self.sampling_ratio)
