"""The metadata contract of a detector ONNX model (Fast R-CNN, paper III-B).

A detector model is one ONNX graph with

- input ``image``: float32 [1, 3, H, W], the colour-encoded depth image resized to
  H = ``input_height``, W = ``input_width``, channels R, G, B, normalised per channel
  as ``x = (rgb - pixel_mean) * pixel_scale`` with rgb in 0..255;
- input ``rois``: float32 [R, 5], rows (batch index, x1, y1, x2, y2) in pixels of
  that H x W input (batch index is always 0);
- output ``scores``: float32 [R, 6], softmax probabilities over :data:`CLASSES`
  (background first);
- output ``deltas``: float32 [R, 24], per class c the normalised Fast R-CNN box
  deltas (dx, dy, dw, dh) in columns 4c .. 4c+3. The raw delta is
  ``d = d_norm * bbox_stds + bbox_means``.

Its ``metadata_props`` (string key/values, JSON where structured) say how it was
trained:

====================  ==========================================================
``robotapp.format``   ``"fast-rcnn-v1"``
``classes``           JSON list, must equal :data:`CLASSES`
``input_height``      H (int)
``input_width``       W (int)
``encoding``          ``"jet-fixed"`` (with ``encoding_range_m`` = JSON [min, max]
                      in metres) or ``"jet-minmax"`` (per-frame min-max scaling)
``pixel_mean``        JSON list of 3 floats (R, G, B)
``pixel_scale``       JSON list of 3 floats (R, G, B), each > 0
``bbox_normalization`` JSON ``{"means": [4 floats], "stds": [4 floats]}``
``trained``           ``"true"`` or ``"false"``
``description``       free text
``camera``            optional: JSON ``{"width", "height", "fx", "fy", "cx", "cy"}``,
                      the canonical camera: the pinhole the training images were
                      rendered with, before their resize to the input. Every frame
                      is re-projected into it (:mod:`.canonical`). Absent (models
                      made before the key, such as the shipped one): the training
                      world's sensor, Kinect v2 registered qHD 960x540, fx = fy =
                      540.686, cx 479.75, cy 269.75 (:data:`DEFAULT_CAMERA`;
                      ``robotapp/world/spec.py`` ``SensorSpec``), which every model of
                      this project so far was trained on
====================  ==========================================================
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

from robotapp.common.classes import CLASSES
from robotapp.common.types import Intrinsics

FORMAT = "fast-rcnn-v1"
#: Fast R-CNN's box-delta normalisation (the defaults a trained model records).
BBOX_MEANS = (0.0, 0.0, 0.0, 0.0)
BBOX_STDS = (0.1, 0.1, 0.2, 0.2)
ENCODINGS = ("jet-fixed", "jet-minmax")
INPUT_NAMES = ("image", "rois")
OUTPUT_NAMES = ("scores", "deltas")
N_CLASSES = len(CLASSES)
#: The canonical camera of a model without the ``camera`` key: the simulated world's sensor
#: (Kinect v2 registered qHD), on which the training renders every image.
DEFAULT_CAMERA = Intrinsics.kinect2_qhd()
CAMERA_KEYS = ("width", "height", "fx", "fy", "cx", "cy")

_REQUIRED_KEYS = (
    "robotapp.format",
    "classes",
    "input_height",
    "input_width",
    "encoding",
    "pixel_mean",
    "pixel_scale",
    "bbox_normalization",
    "trained",
    "description",
)


class ModelError(ValueError):
    """A detector model that does not meet the contract, or disagrees with the config."""


class ModelExpectation(Protocol):
    """What a config expects of a model (see ``DetectorConfig``)."""

    @property
    def expected_encoding(self) -> str | None: ...

    @property
    def expected_encoding_range_m(self) -> tuple[float, float] | None: ...

    @property
    def expected_classes(self) -> tuple[str, ...]: ...


def _json(props: Mapping[str, str], key: str) -> Any:
    try:
        return json.loads(props[key])
    except (json.JSONDecodeError, TypeError) as exc:
        raise ModelError(f"model metadata {key!r} is not valid JSON: {props[key]!r}") from exc


def _floats(value: Any, n: int, key: str) -> tuple[float, ...]:
    if (
        not isinstance(value, list)
        or len(value) != n
        or not all(isinstance(v, int | float) and not isinstance(v, bool) for v in value)
        or not all(math.isfinite(v) for v in value)
    ):
        raise ModelError(f"model metadata {key!r} must be a list of {n} finite numbers: {value!r}")
    return tuple(float(v) for v in value)


def camera_json(camera: Intrinsics) -> str:
    """The ``camera`` metadata value of ``camera``."""
    return json.dumps({k: getattr(camera, k) for k in CAMERA_KEYS})


def _camera(raw: str) -> Intrinsics:
    """The ``camera`` metadata value: an object of the six keys, sizes positive integers,
    fx and fy > 0, all finite."""
    try:
        value = json.loads(raw)
    except (json.JSONDecodeError, TypeError) as exc:
        raise ModelError(f"model metadata 'camera' is not valid JSON: {raw!r}") from exc
    if not isinstance(value, dict) or set(value) != set(CAMERA_KEYS):
        raise ModelError(f"model metadata 'camera' must have exactly {list(CAMERA_KEYS)}: {raw!r}")
    w, h = value["width"], value["height"]
    if not all(isinstance(v, int) and not isinstance(v, bool) and v > 0 for v in (w, h)):
        raise ModelError(
            f"model metadata 'camera' width and height must be positive integers: {raw!r}"
        )
    k = _floats([value[n] for n in ("fx", "fy", "cx", "cy")], 4, "camera")
    if min(k[:2]) <= 0.0:
        raise ModelError(f"model metadata 'camera' fx and fy must be > 0: {raw!r}")
    return Intrinsics(w, h, *k)


def _positive_int(props: Mapping[str, str], key: str) -> int:
    raw = props[key]
    try:
        value = int(raw)
    except ValueError as exc:
        raise ModelError(f"model metadata {key!r} must be an integer: {raw!r}") from exc
    if value <= 0 or str(value) != raw.strip():
        raise ModelError(f"model metadata {key!r} must be a positive integer: {raw!r}")
    return value


@dataclass(frozen=True)
class ModelMeta:
    """Parsed, validated metadata of a detector model (see the module docstring)."""

    input_height: int
    input_width: int
    encoding: str
    encoding_range_m: tuple[float, float] | None
    pixel_mean: tuple[float, float, float]
    pixel_scale: tuple[float, float, float]
    bbox_means: tuple[float, float, float, float]
    bbox_stds: tuple[float, float, float, float]
    trained: bool
    description: str
    classes: tuple[str, ...] = CLASSES
    format: str = FORMAT
    #: the canonical camera (None: the key is absent; :attr:`canonical_camera` is then
    #: :data:`DEFAULT_CAMERA`)
    camera: Intrinsics | None = None

    @property
    def canonical_camera(self) -> Intrinsics:
        """The camera every frame is re-projected into: ``camera``, else
        :data:`DEFAULT_CAMERA`."""
        return self.camera if self.camera is not None else DEFAULT_CAMERA

    def __post_init__(self) -> None:
        # Round-trip through the string form so that a hand-built ModelMeta is checked
        # by exactly the rules that a loaded one is.
        ModelMeta._parse(self.to_props())

    # -- string form ---------------------------------------------------------------
    def to_props(self) -> dict[str, str]:
        """The ``metadata_props`` key/values of this metadata."""
        props = {
            "robotapp.format": self.format,
            "classes": json.dumps(list(self.classes)),
            "input_height": str(self.input_height),
            "input_width": str(self.input_width),
            "encoding": self.encoding,
            "pixel_mean": json.dumps(list(self.pixel_mean)),
            "pixel_scale": json.dumps(list(self.pixel_scale)),
            "bbox_normalization": json.dumps(
                {"means": list(self.bbox_means), "stds": list(self.bbox_stds)}
            ),
            "trained": "true" if self.trained else "false",
            "description": self.description,
        }
        if self.encoding_range_m is not None:
            props["encoding_range_m"] = json.dumps(list(self.encoding_range_m))
        if self.camera is not None:
            props["camera"] = camera_json(self.camera)
        return props

    @classmethod
    def from_props(cls, props: Mapping[str, str]) -> ModelMeta:
        """Parse and validate ``metadata_props``; raises :class:`ModelError`."""
        return cls(**cls._parse(props))

    @staticmethod
    def _parse(props: Mapping[str, str]) -> dict[str, Any]:
        missing = [k for k in _REQUIRED_KEYS if k not in props]
        if missing:
            raise ModelError(f"model metadata is missing {', '.join(map(repr, missing))}")
        fmt = props["robotapp.format"]
        if fmt != FORMAT:
            raise ModelError(f"model metadata 'robotapp.format' is {fmt!r}, expected {FORMAT!r}")
        classes = _json(props, "classes")
        if not isinstance(classes, list) or tuple(classes) != CLASSES:
            raise ModelError(
                f"model classes {classes!r} disagree with the project's {list(CLASSES)!r}"
            )
        encoding = props["encoding"]
        if encoding not in ENCODINGS:
            raise ModelError(f"model encoding {encoding!r} is not one of {list(ENCODINGS)!r}")
        rng: tuple[float, ...] | None = None
        if encoding == "jet-fixed":
            if "encoding_range_m" not in props:
                raise ModelError("model encoding 'jet-fixed' needs 'encoding_range_m' [min, max]")
            rng = _floats(_json(props, "encoding_range_m"), 2, "encoding_range_m")
            if not 0.0 <= rng[0] < rng[1]:
                raise ModelError(f"model 'encoding_range_m' must be 0 <= min < max: {list(rng)}")
        elif "encoding_range_m" in props:
            raise ModelError("model encoding 'jet-minmax' must not carry 'encoding_range_m'")
        mean = _floats(_json(props, "pixel_mean"), 3, "pixel_mean")
        scale = _floats(_json(props, "pixel_scale"), 3, "pixel_scale")
        if min(scale) <= 0.0:
            raise ModelError(f"model 'pixel_scale' must be > 0: {list(scale)}")
        norm = _json(props, "bbox_normalization")
        if not isinstance(norm, dict) or set(norm) != {"means", "stds"}:
            raise ModelError(
                f"model 'bbox_normalization' must be {{'means': [4], 'stds': [4]}}: {norm!r}"
            )
        means = _floats(norm["means"], 4, "bbox_normalization.means")
        stds = _floats(norm["stds"], 4, "bbox_normalization.stds")
        if min(stds) <= 0.0:
            raise ModelError(f"model 'bbox_normalization.stds' must be > 0: {list(stds)}")
        trained = props["trained"]
        if trained not in ("true", "false"):
            raise ModelError(f"model metadata 'trained' must be 'true' or 'false': {trained!r}")
        return {
            "input_height": _positive_int(props, "input_height"),
            "input_width": _positive_int(props, "input_width"),
            "encoding": encoding,
            "encoding_range_m": rng,
            "pixel_mean": mean,
            "pixel_scale": scale,
            "bbox_means": means,
            "bbox_stds": stds,
            "trained": trained == "true",
            "description": props["description"],
            "classes": tuple(classes),
            "format": fmt,
            "camera": _camera(props["camera"]) if "camera" in props else None,
        }

    # -- a loaded model ------------------------------------------------------------
    @classmethod
    def from_session(cls, session: Any) -> ModelMeta:
        """Metadata of an ``onnxruntime.InferenceSession``, after checking its inputs and
        outputs (names, ranks, dtypes, fixed dims) against the contract."""
        meta = cls.from_props(dict(session.get_modelmeta().custom_metadata_map))
        h, w = meta.input_height, meta.input_width
        _check_io(
            "input",
            session.get_inputs(),
            {"image": [1, 3, h, w], "rois": [None, 5]},
        )
        _check_io(
            "output",
            session.get_outputs(),
            {"scores": [None, N_CLASSES], "deltas": [None, 4 * N_CLASSES]},
        )
        return meta

    def check_against(self, config: ModelExpectation) -> None:
        """Refuse (:class:`ModelError`) a model whose classes or depth encoding disagree
        with what ``config`` expects (``expected_encoding`` None = any encoding;
        ``expected_encoding_range_m`` None = any range)."""
        if tuple(config.expected_classes) != self.classes:
            raise ModelError(
                f"model classes {list(self.classes)} disagree with the config's "
                f"{list(config.expected_classes)}"
            )
        if config.expected_encoding is not None and config.expected_encoding != self.encoding:
            raise ModelError(
                f"model was trained with encoding {self.encoding!r} but the config expects "
                f"{config.expected_encoding!r}"
            )
        want = config.expected_encoding_range_m
        if want is not None and (
            self.encoding_range_m is None
            or any(abs(a - b) > 1e-6 for a, b in zip(want, self.encoding_range_m, strict=True))
        ):
            raise ModelError(
                f"model encoding range {self.encoding_range_m} m disagrees with the config's "
                f"{tuple(want)} m"
            )


def _check_io(kind: str, args: Sequence[Any], expected: dict[str, list[int | None]]) -> None:
    """Check ONNX Runtime ``NodeArg``s: exact names, float32, rank and the fixed dims
    (None = any; a symbolic dim in the model is accepted where a number is expected
    only for the ROI count)."""
    names = [a.name for a in args]
    if names != list(expected):
        raise ModelError(f"model {kind}s are {names}, expected {list(expected)}")
    for arg in args:
        want = expected[arg.name]
        if arg.type != "tensor(float)":
            raise ModelError(f"model {kind} {arg.name!r} has type {arg.type}, expected float32")
        shape = list(arg.shape)
        if len(shape) != len(want):
            raise ModelError(
                f"model {kind} {arg.name!r} has rank {len(shape)} {shape}, expected "
                f"rank {len(want)} {want}"
            )
        for axis, (got, exp) in enumerate(zip(shape, want, strict=True)):
            if exp is not None and got != exp:
                raise ModelError(
                    f"model {kind} {arg.name!r} has dim {axis} = {got!r}, expected {exp} "
                    f"(shape {shape}, expected {want})"
                )


def read_model_meta(path: str | Path) -> ModelMeta:
    """Open the model at ``path`` as the detector will (an ONNX Runtime session on the CPU,
    one thread, quiet) and check it against the contract: its metadata, inputs and outputs
    (:meth:`ModelMeta.from_session`). Raises :class:`ModelError` saying what is wrong, in
    one line. About 15 ms for the shipped model (the configuration validator runs it)."""
    import onnxruntime as ort

    path = Path(path)
    try:
        size = path.stat().st_size
    except OSError as exc:
        raise ModelError(f"cannot read it: {exc.strerror or exc}") from None
    if size == 0:
        raise ModelError("the file is empty (0 bytes), not an ONNX model")
    options = ort.SessionOptions()
    options.intra_op_num_threads = 1
    options.inter_op_num_threads = 1
    options.log_severity_level = 3  # errors only: they come back in the exception
    try:
        session = ort.InferenceSession(
            str(path), sess_options=options, providers=["CPUExecutionProvider"]
        )
    except Exception as exc:  # ONNX Runtime raises its own (non-ValueError) types
        raise ModelError(
            f"ONNX Runtime cannot load it (a corrupt or truncated file?): {_ort_reason(exc)}"
        ) from None
    props = dict(session.get_modelmeta().custom_metadata_map)
    if "robotapp.format" not in props:
        inputs = [a.name for a in session.get_inputs()]
        outputs = [a.name for a in session.get_outputs()]
        raise ModelError(
            f"it is an ONNX model but not a detector of this project: no 'robotapp.format' in "
            f"its metadata, inputs {inputs} and outputs {outputs} (expected "
            f"{list(INPUT_NAMES)} and {list(OUTPUT_NAMES)}; models/README.md)"
        )
    return ModelMeta.from_session(session)


def model_file_problem(path: str) -> str | None:
    """What is wrong with the detector model at ``path`` (see :func:`read_model_meta`), as a
    phrase for the configuration's error line; None when it meets the contract. The check
    of ``[perception] model`` (``option(check=...)``)."""
    try:
        read_model_meta(path)
    except ModelError as exc:
        return f"is not a usable detector model ({path}): {' '.join(str(exc).split())}"
    return None


def _ort_reason(exc: Exception) -> str:
    """ONNX Runtime's message without its boilerplate and the path:
    ``[ONNXRuntimeError] : 7 : INVALID_PROTOBUF : Load model from X failed:Protobuf parsing
    failed.`` -> ``INVALID_PROTOBUF: Protobuf parsing failed.``"""
    text = " ".join(str(exc).split())
    match = re.match(r"\[ONNXRuntimeError\] : \d+ : (\w+) : (.*)$", text)
    if match is None:
        return text or type(exc).__name__
    code, rest = match.groups()
    rest = re.sub(r"^Load model from .* failed:\s*", "", rest)
    return f"{code}: {rest}"
