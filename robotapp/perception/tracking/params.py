"""The tracker's estimated parameters: a TOML file (``config/params/<name>.toml``).

Written by ``robotapp estimate-params`` (:mod:`robotapp.tools.evaluation.estimate_params`),
read by the tracker (``[tracking] params``). Keys:

- ``classes``: the class order (must equal :data:`~robotapp.perception.types.CLASSES`);
- ``prior`` (K,): p(x_1), the label frequencies of the validation proposals;
- ``measurement`` (K, K): M[x, c] = p(detected c | true x), background row and column
  included (the detector's confusion matrix on validation proposals);
- ``transition`` (K, K): T[x', x] = p(x_t = x | x_t-1 = x') per frame at
  ``frame_rate_hz`` (the tracker rescales it to its own frame interval);
- ``acceleration_var``: q in (m/s^2)^2 of the constant-velocity model's white-noise
  acceleration (per axis): Q(dt) = q [[dt^4/4, dt^3/2], [dt^3/2, dt^2]] per axis;
- ``observation_cov``: R (2, 2) in m^2 of a detection's floor position in the
  camera's ground frame (radial = along the line of sight, lateral); the tracker
  rotates it into the world frame by the detection's bearing;
- ``frame_rate_hz``: the frame rate of the data the model was estimated on;
- ``source``: how it was made (command, data, model), free text.

:class:`ParamsError` names the file and key of anything missing or wrong.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from robotapp.common.classes import CLASSES
from robotapp.perception.tracking.hmm import ClassModel


class ParamsError(ValueError):
    """A tracking-parameter file that cannot be used (says which file and key)."""


@dataclass(frozen=True)
class TrackingParams:
    """See the module docstring; ``hmm`` validates the three distributions."""

    hmm: ClassModel
    acceleration_var: float
    observation_cov: np.ndarray
    frame_rate_hz: float
    source: str = ""
    extra: dict[str, Any] = field(default_factory=dict)  # counts etc., kept on save

    def __post_init__(self) -> None:
        r = np.asarray(self.observation_cov, dtype=np.float64)
        if r.shape != (2, 2) or not np.allclose(r, r.T) or np.any(np.linalg.eigvalsh(r) <= 0):
            raise ValueError(f"observation_cov must be a symmetric positive 2x2, got {r.tolist()}")
        object.__setattr__(self, "observation_cov", r)
        if not (math.isfinite(self.acceleration_var) and self.acceleration_var > 0):
            raise ValueError(f"acceleration_var must be > 0, got {self.acceleration_var}")
        if not (math.isfinite(self.frame_rate_hz) and self.frame_rate_hz > 0):
            raise ValueError(f"frame_rate_hz must be > 0, got {self.frame_rate_hz}")
        if self.hmm.n_classes != len(CLASSES):
            raise ValueError(
                f"the class model has {self.hmm.n_classes} classes, not {len(CLASSES)}"
            )

    # -- files ------------------------------------------------------------------------------
    @classmethod
    def load(cls, path: str | Path) -> TrackingParams:
        """Read and validate the file at ``path``; :class:`ParamsError` names the file and
        the key (or the line of a byte that is not UTF-8)."""
        path = Path(path)
        try:
            raw = path.read_bytes()
        except OSError as exc:
            raise ParamsError(
                f"{path}: cannot read tracking parameters: {exc.strerror or exc}"
            ) from None
        try:
            text = raw.decode("utf-8")
        except UnicodeDecodeError as exc:
            line = raw.count(b"\n", 0, exc.start) + 1
            raise ParamsError(
                f"{path}: not UTF-8 text: byte 0x{raw[exc.start]:02x} on line {line} "
                "(a TOML file must be UTF-8)"
            ) from None
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise ParamsError(f"{path}: not valid TOML: {exc}") from None
        return cls.from_dict(data, str(path))

    @classmethod
    def from_dict(cls, data: dict[str, Any], where: str = "tracking parameters") -> TrackingParams:
        """Validate parsed TOML ``data``; every :class:`ParamsError` names ``where`` and the
        key: missing, not numbers, a ragged or wrongly shaped matrix, not finite, rows not
        summing to 1, a covariance that is not positive definite."""
        k = len(CLASSES)

        def need(key: str) -> Any:
            if key not in data:
                raise ParamsError(f"{where}: key '{key}' is missing")
            return data[key]

        classes = need("classes")
        if not isinstance(classes, list) or list(classes) != list(CLASSES):
            raise ParamsError(f"{where}: 'classes' must be {list(CLASSES)}, got {classes}")
        try:
            prior = _array("prior", need("prior"), (k,))
            measurement = _array("measurement", need("measurement"), (k, k))
            transition = _array("transition", need("transition"), (k, k))
            observation_cov = _array("observation_cov", need("observation_cov"), (2, 2))
            acceleration_var = _number("acceleration_var", need("acceleration_var"))
            frame_rate_hz = _number("frame_rate_hz", need("frame_rate_hz"))
            extra = data.get("extra", {})
            if not isinstance(extra, dict):
                raise ValueError(f"'extra' must be a table [extra], got {extra!r}")
            source = data.get("source", "")
            if not isinstance(source, str):
                raise ValueError(f"'source' must be a string, got {source!r}")
            return cls(
                ClassModel(prior, measurement, transition),
                acceleration_var,
                observation_cov,
                frame_rate_hz,
                source,
                dict(extra),
            )
        except ParamsError:
            raise
        except (ValueError, TypeError, np.linalg.LinAlgError) as exc:
            raise ParamsError(f"{where}: {exc}") from None

    def to_toml(self) -> str:
        def vec(v: np.ndarray) -> str:
            return "[" + ", ".join(f"{float(x):.10g}" for x in v) + "]"

        def mat(m: np.ndarray) -> str:
            return "[\n" + "".join(f"    {vec(row)},\n" for row in m) + "]"

        lines = [
            "# Tracking parameters (robotapp/perception/tracking/params.py); rows of the",
            "# matrices: true class (measurement) / previous class (transition), `classes` order.",
            f"source = {_toml_str(self.source)}",
            "classes = [" + ", ".join(_toml_str(c) for c in CLASSES) + "]",
            f"frame_rate_hz = {self.frame_rate_hz:.6g}",
            f"acceleration_var = {self.acceleration_var:.6g}",
            f"observation_cov = {mat(self.observation_cov)}",
            f"prior = {vec(self.hmm.prior)}",
            f"measurement = {mat(self.hmm.measurement)}",
            f"transition = {mat(self.hmm.transition)}",
        ]
        if self.extra:
            lines.append("")
            lines.append("[extra]")
            for key, value in self.extra.items():
                lines.append(f"{key} = {_toml_value(value)}")
        return "\n".join(lines) + "\n"

    def save(self, path: str | Path) -> None:
        """Write atomically (a temporary file renamed over ``path``)."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(path.name + ".tmp")
        tmp.write_text(self.to_toml())
        tmp.replace(path)


def params_file_problem(path: str) -> str | None:
    """What is wrong with the tracking-parameter file at ``path`` (see
    :meth:`TrackingParams.load`), as a phrase for the configuration's error line; None when
    it can be used. The check of ``[tracking] params`` (``option(check=...)``)."""
    try:
        TrackingParams.load(path)
    except ParamsError as exc:
        return f"is not a usable tracking-parameter file: {' '.join(str(exc).split())}"
    return None


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _number(key: str, value: Any) -> float:
    """A finite number, else ValueError naming ``key``."""
    if not _is_number(value) or not math.isfinite(value):
        raise ValueError(f"'{key}' must be a finite number, got {value!r}")
    return float(value)


def _array(key: str, value: Any, shape: tuple[int, ...]) -> np.ndarray:
    """``value`` (TOML lists) as a float array of ``shape``: a vector of ``n`` numbers or
    a matrix of rows of equal length, every element a finite number; else a ValueError
    naming ``key`` (and the row) - never numpy's own message about a ragged sequence."""
    what = (
        f"a list of {shape[0]} numbers"
        if len(shape) == 1
        else f"a {shape[0]} x {shape[1]} matrix ({shape[0]} rows of {shape[1]} numbers)"
    )
    if not isinstance(value, list):
        raise ValueError(f"'{key}' must be {what}, got {value!r}")
    rows = [value] if len(shape) == 1 else value
    if len(shape) == 2 and len(rows) != shape[0]:
        raise ValueError(f"'{key}' must be {what}, got {len(rows)} rows")
    for i, row in enumerate(rows):
        name = f"'{key}'" if len(shape) == 1 else f"'{key}' row {i + 1}"
        if not isinstance(row, list):
            raise ValueError(f"{name} must be a list of {shape[-1]} numbers, got {row!r}")
        if len(row) != shape[-1]:
            raise ValueError(
                f"{name} has {len(row)} values, expected {shape[-1]} ('{key}' must be {what})"
            )
        bad = [v for v in row if not _is_number(v) or not math.isfinite(v)]
        if bad:
            raise ValueError(f"{name} holds {bad[0]!r}: every value must be a finite number")
    return np.asarray(value, dtype=np.float64)


def _toml_str(s: str) -> str:
    return '"' + s.replace("\\", "\\\\").replace('"', '\\"').replace("\n", " ") + '"'


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int | float):
        return f"{value:.6g}" if isinstance(value, float) else str(value)
    if isinstance(value, str):
        return _toml_str(value)
    if isinstance(value, list | tuple | np.ndarray):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{k} = {_toml_value(v)}" for k, v in value.items()) + "}"
    raise TypeError(f"cannot write {type(value).__name__} to TOML")


def generic_params() -> TrackingParams:
    """Parameters for when ``[tracking] params`` is empty: the authors' published prior
    and transition (perception spec: off-diagonal 2e-4, background absorbing, 15
    frames/s) and a generic measurement model (diagonal 0.6, background 0.3 for a
    person, 0.02 per other class; a background proposal is called a person 1 % of
    the time). Estimate your own with ``robotapp estimate-params``."""
    k = len(CLASSES)
    prior = np.array([0.769, 0.106, 0.047, 0.013, 0.030, 0.035])
    prior = prior / prior.sum()
    m = np.full((k, k), 0.02)
    m[:, 0] = 0.3
    np.fill_diagonal(m, 0.6)
    m[0] = [0.95, 0.01, 0.01, 0.01, 0.01, 0.01]
    m = m / m.sum(axis=1, keepdims=True)
    t = np.full((k, k), 2e-4)
    np.fill_diagonal(t, 0.0)
    t[0] = 0.0
    np.fill_diagonal(t, 1.0 - t.sum(axis=1))
    return TrackingParams(
        ClassModel(prior, m, t),
        acceleration_var=1.0,
        observation_cov=np.diag([0.04, 0.01]),
        frame_rate_hz=15.0,
        source="generic defaults (robotapp.perception.tracking.params.generic_params)",
    )
