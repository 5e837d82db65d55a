"""Training images: our recordings and the MobilityAids layout, as the network sees them.

A data path (``robotapp train --data PATH``) is

- a recording with ground truth (a folder with ``recording.json``);
- a MobilityAids layout (a folder with ``Images_Depth/``), read through an
  ``ImageSets/`` list when ``image_set`` is given and exists (camera 1.0 m above the
  floor, level, as in the paper);
- any folder above recordings, e.g. one split of ``robotapp dataset synth --format
  recording`` (``out/train/``): every recording under it, in name order.

Each frame becomes a :class:`TrainImage` exactly as inference prepares it
(:meth:`robotapp.perception.detection.detector.Detector.encode`): "fixed" encoding = the
depth nearest-resized to the network input, then jet over [lo, hi] m; "minmax" = jet
of the full image with per-frame min-max scaling, then nearest-resized. Ground-truth
boxes and the dense sliding-template candidates
(:func:`~robotapp.perception.detection.templates.dsw_rois`, from the frame's intrinsics and
camera mount) are scaled to input pixels by (W_in / W, H_in / H).

A frame of another camera than the model's canonical camera (``Encoding.camera``, the
Kinect v2 qHD the export writes by default) is first re-projected into it, as inference
does (:class:`~robotapp.perception.detection.canonical.CanonicalMap`): the image is
``resample_to_input`` of the depth (jet-encoded as above), and boxes and candidates go to
input pixels by the map's :class:`~robotapp.perception.detection.canonical.InputGeometry`,
u_in = a_u u + b_u, v_in = a_v v + b_v, instead of the plain scaling. A person whose box
keeps less than :data:`MIN_VISIBLE` of its area inside the input (the rest outside the
canonical camera's view) is left out; the others' boxes are clipped to the input. The
canonical camera's own frames take the plain path unchanged.

Memory: one image at 270 x 480 is 389 kB (uint8 RGB), so the 17,000 MobilityAids
images take 6.6 GB, our 6,400 synthetic training frames 2.5 GB.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from robotapp.common.classes import CLASSES
from robotapp.common.types import CameraMount, Intrinsics
from robotapp.perception.detection.canonical import CanonicalMap, InputGeometry, same_camera
from robotapp.perception.detection.detector import resize_nearest
from robotapp.perception.detection.encoding import jet_encode
from robotapp.perception.detection.model_meta import DEFAULT_CAMERA
from robotapp.perception.detection.templates import dsw_rois

log = logging.getLogger(__name__)

#: A person is labelled in a re-projected frame when at least this fraction of its box's
#: area lies inside the network input (the canonical camera's view).
MIN_VISIBLE = 0.5


class TrainDataError(ValueError):
    """A data path that holds no usable labelled frames."""


@dataclass(frozen=True)
class Encoding:
    """How depth becomes the network's image (recorded in the model's metadata)."""

    mode: str = "fixed"  # "fixed" | "minmax"
    range_m: tuple[float, float] = (0.5, 8.0)
    input_size: tuple[int, int] = (270, 480)  # (H, W)
    camera: Intrinsics = DEFAULT_CAMERA  # the canonical camera (module docstring)

    def __post_init__(self) -> None:
        if self.mode not in ("fixed", "minmax"):
            raise ValueError(f"encoding mode must be 'fixed' or 'minmax', got {self.mode!r}")
        if not 0.0 <= self.range_m[0] < self.range_m[1]:
            raise ValueError(f"encoding range must be 0 <= min < max, got {self.range_m}")

    def image(self, depth_m: np.ndarray) -> np.ndarray:
        """(H, W) depth in metres -> (H_in, W_in, 3) uint8 jet image."""
        h, w = self.input_size
        if self.mode == "minmax":
            return resize_nearest(jet_encode(depth_m, mode="minmax"), h, w)
        small = resize_nearest(depth_m, h, w)
        return jet_encode(small, mode="fixed", min_m=self.range_m[0], max_m=self.range_m[1])

    def canonical_map(self, intrinsics: Intrinsics) -> CanonicalMap | None:
        """The re-projection of a frame of ``intrinsics`` into :attr:`camera`; None for
        the canonical camera itself (nothing to resample)."""
        if same_camera(intrinsics, self.camera):
            return None
        return CanonicalMap(intrinsics, self.camera)

    def canonical_image(self, depth_m: np.ndarray, mapping: CanonicalMap) -> np.ndarray:
        """(H, W) depth of ``mapping.source`` -> (H_in, W_in, 3) uint8 jet image of its
        re-projection into the canonical camera, the pixels
        :meth:`~robotapp.perception.detection.detector.Detector.encode` gives the network."""
        h, w = self.input_size
        if self.mode == "minmax":
            return resize_nearest(jet_encode(mapping.resample(depth_m), mode="minmax"), h, w)
        small = mapping.resample_to_input(depth_m, h, w)
        return jet_encode(small, mode="fixed", min_m=self.range_m[0], max_m=self.range_m[1])


@dataclass(frozen=True)
class TrainImage:
    """One frame: ``image`` (H_in, W_in, 3) uint8; ``boxes`` (G, 4) float32 and
    ``labels`` (G,) int64 in 1..5 of its people; ``candidates`` (M, 4) float32 dense
    template boxes (shared, read-only), all in input pixels; ``name`` for messages."""

    image: np.ndarray
    boxes: np.ndarray
    labels: np.ndarray
    candidates: np.ndarray
    name: str


@dataclass(frozen=True)
class Source:
    """One readable data source: a dataset reader, its camera mount, a description."""

    reader: Any
    mount: CameraMount
    description: str


def find_sources(path: str | Path, image_set: str | None = None) -> list[Source]:
    """The sources of one data path (module docstring); raises :class:`TrainDataError`."""
    from robotapp.tools.datasets.mobilityaids import MobilityAidsReader
    from robotapp.tools.datasets.recording_dataset import RecordingDataset
    from robotapp.tools.evaluation.run import expand_input

    root = Path(path)
    if not root.is_dir():
        raise TrainDataError(f"{root}: not a folder (a recording, a MobilityAids layout or above)")
    if (root / "recording.json").exists():
        ds = RecordingDataset(root)
        return [Source(ds, ds.reader.meta.mount, f"recording {root}")]
    if (root / "Images_Depth").is_dir():
        use = (
            image_set if image_set and (root / "ImageSets" / f"{image_set}.txt").exists() else None
        )
        reader = MobilityAidsReader(root, image_set=use)
        return [Source(reader, CameraMount(z=1.0), f"MobilityAids {use or 'all'} {root}")]
    found = [p for p in expand_input(root) if p != root]
    if not found:
        raise TrainDataError(
            f"{root}: no recording.json below it and no Images_Depth/ in it: nothing to train on"
        )
    out = []
    for folder in found:
        ds = RecordingDataset(folder)
        out.append(Source(ds, ds.reader.meta.mount, f"recording {folder}"))
    return out


def _geometry(intrinsics: Intrinsics, enc: Encoding) -> tuple[CanonicalMap | None, InputGeometry]:
    """The canonical map of a frame of ``intrinsics`` (None: the canonical camera) and how
    its pixels lie in the network input (a plain resize for the canonical camera)."""
    h, w = enc.input_size
    mapping = enc.canonical_map(intrinsics)
    if mapping is None:
        return None, InputGeometry.resize(intrinsics.height, intrinsics.width, h, w)
    return mapping, mapping.input_geometry(h, w)


def _candidates(intrinsics: Intrinsics, mount: CameraMount, enc: Encoding) -> np.ndarray:
    h, w = enc.input_size
    boxes = np.asarray(dsw_rois(intrinsics, mount).boxes, np.float32)
    mapping, geometry = _geometry(intrinsics, enc)
    if mapping is None:  # the canonical camera: the plain scaling, as before
        boxes = boxes * np.array([w / intrinsics.width, h / intrinsics.height] * 2, np.float32)
    else:  # re-projected: those mostly inside the canonical view, unclipped
        boxes = geometry.to_input(boxes)
        boxes = boxes[inside_fraction(boxes, h, w) >= MIN_VISIBLE]
    boxes.setflags(write=False)
    return boxes


def inside_fraction(boxes: np.ndarray, height: int, width: int) -> np.ndarray:
    """(N,) fraction of each (N, 4) box's area inside [0, width] x [0, height] (0 for
    an empty box)."""
    clipped = np.clip(boxes, 0.0, np.array([width, height] * 2, np.float32))
    area = (boxes[:, 2] - boxes[:, 0]) * (boxes[:, 3] - boxes[:, 1])
    inside = (clipped[:, 2] - clipped[:, 0]) * (clipped[:, 3] - clipped[:, 1])
    return np.where(area > 0, inside / np.maximum(area, 1e-12), 0.0)


def visible_boxes(
    boxes: np.ndarray, labels: np.ndarray, height: int, width: int
) -> tuple[np.ndarray, np.ndarray]:
    """(boxes, labels) of the people whose input-pixel box keeps at least
    :data:`MIN_VISIBLE` of its area inside [0, width] x [0, height], clipped to it."""
    keep = inside_fraction(boxes, height, width) >= MIN_VISIBLE
    clipped = np.clip(boxes, 0.0, np.array([width, height] * 2, np.float32))
    return clipped[keep].astype(np.float32), labels[keep]


def frame_image(
    depth: np.ndarray, intrinsics: Intrinsics, annotations: list[Any], encoding: Encoding
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(image, boxes, labels) of one frame in input pixels (module docstring): the plain
    resize for the canonical camera, the re-projection into it for any other."""
    h_in, w_in = encoding.input_size
    labels = np.array([CLASSES.index(a.cls) for a in annotations], np.int64)
    mapping, geometry = _geometry(intrinsics, encoding)
    if mapping is None:
        sx, sy = w_in / intrinsics.width, h_in / intrinsics.height
        boxes = np.array(
            [[a.box[0] * sx, a.box[1] * sy, a.box[2] * sx, a.box[3] * sy] for a in annotations],
            np.float32,
        ).reshape(-1, 4)
        return encoding.image(depth), boxes, labels
    source = np.array([a.box for a in annotations], np.float32).reshape(-1, 4)
    boxes, labels = visible_boxes(geometry.to_input(source), labels, h_in, w_in)
    return encoding.canonical_image(depth, mapping), boxes, labels


def iter_images(
    sources: list[Source],
    encoding: Encoding,
    select: Callable[[int], bool] | None = None,
    limit: int | None = None,
) -> Iterator[TrainImage]:
    """The frames of ``sources`` as :class:`TrainImage` (:func:`frame_image`);
    ``select(k)`` picks frame k of all (e.g. a rank's shard), ``limit`` stops after that
    many. Unreadable frames are logged and skipped."""
    cache: dict[tuple[Intrinsics, CameraMount], np.ndarray] = {}
    k = -1
    yielded = 0
    for source in sources:
        for frame in source.reader:
            k += 1
            if select is not None and not select(k):
                continue
            if limit is not None and yielded >= limit:
                return
            try:
                depth = frame.load_depth()
            except ValueError as exc:
                log.warning("%s: frame %s skipped: %s", source.description, frame.name, exc)
                continue
            intr = frame.intrinsics
            key = (intr, source.mount)
            if key not in cache:
                cache[key] = _candidates(intr, source.mount, encoding)
            image, boxes, labels = frame_image(depth, intr, list(frame.annotations), encoding)
            yield TrainImage(image, boxes, labels, cache[key], frame.name)
            yielded += 1


def load_images(
    sources: list[Source],
    encoding: Encoding,
    select: Callable[[int], bool] | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> list[TrainImage]:
    """All frames of ``sources`` (:func:`find_sources`) in memory (``select`` as
    :func:`iter_images`); raises :class:`TrainDataError` when none is readable."""
    total = sum(len(s.reader) for s in sources)
    out: list[TrainImage] = []
    for image in iter_images(sources, encoding, select):
        out.append(image)
        if progress is not None:
            progress(len(out), total)
    if not out:
        names = ", ".join(s.description for s in sources) or "no sources"
        raise TrainDataError(f"no readable frames in {names}")
    return out


def class_counts(images: list[TrainImage]) -> dict[str, int]:
    """Labelled people per class."""
    counts = np.bincount(
        np.concatenate([im.labels for im in images] or [np.zeros(0, int)]), minlength=len(CLASSES)
    )
    return {cls: int(counts[i]) for i, cls in enumerate(CLASSES) if i > 0}
