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
        path = Path(path)
        try:
            data = tomllib.loads(path.read_text())
        except OSError as exc:
            raise ParamsError(f"{path}: cannot read tracking parameters: {exc}") from exc
        except tomllib.TOMLDecodeError as exc:
            raise ParamsError(f"{path}: not valid TOML: {exc}") from exc
        return cls.from_dict(data, str(path))

    @classmethod
    def from_dict(cls, data: dict[str, Any], where: str = "tracking parameters") -> TrackingParams:
        def need(key: str) -> Any:
            if key not in data:
                raise ParamsError(f"{where}: key '{key}' is missing")
            return data[key]

        classes = need("classes")
        if not isinstance(classes, list) or list(classes) != list(CLASSES):
            raise ParamsError(f"{where}: 'classes' must be {list(CLASSES)}, got {classes}")
        try:
            hmm = ClassModel(
                np.asarray(need("prior"), float),
                np.asarray(need("measurement"), float),
                np.asarray(need("transition"), float),
            )
        except (ValueError, TypeError) as exc:
            raise ParamsError(f"{where}: {exc}") from exc
        try:
            return cls(
                hmm,
                float(need("acceleration_var")),
                np.asarray(need("observation_cov"), float),
                float(need("frame_rate_hz")),
                str(data.get("source", "")),
                dict(data.get("extra", {})),
            )
        except (ValueError, TypeError) as exc:
            raise ParamsError(f"{where}: {exc}") from exc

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
