"""The class estimator of one track: a hidden Markov model over the classes (paper III-C).

Hidden state x_t in K = 6 classes (:data:`~robotapp.perception.types.CLASSES`,
background first); observation c_t = the class the detector gave the track's
detection this frame, or background (0) when the track is in view and nothing
was detected for it. The filtered belief b_t(x) = p(x_t = x | c_1:t) follows the
paper's recursion

    b_t(x) = eta * p(c_t | x_t = x) * sum_x' p(x_t = x | x_t-1 = x') b_t-1(x')

i.e. b_t = eta * M[:, c_t] * (T^T b_t-1) with the measurement model
M[x, c] = p(c | x) (rows: true class, columns: observed class, background
included; the detector's confusion matrix) and the transition model
T[x', x] = p(x_t = x | x_t-1 = x'). A track starts with b_1 = eta * prior * M[:, c_1].
Without an observation (the track is out of view or hidden) only the transition
applies: b_t = T^T b_t-1.

Tempered observations: M is estimated from frames 1/f0 apart; at a higher frame
rate consecutive observations of the same scene are strongly correlated (a person
missed in one frame is likely missed in the next), so counting each as independent
evidence would overstate it. :meth:`ClassModel.correct` takes a weight w in [0, 1]
and uses the likelihood M[:, c]^w (w = dt f0: the same evidence per second whatever
the rate; w = 1 is the paper's recursion).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

#: rows of a stochastic matrix must sum to 1 within this
ROW_TOLERANCE = 1e-6


def _stochastic(name: str, value: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
    a = np.asarray(value, dtype=np.float64)
    if a.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got {a.shape}")
    if not np.all(np.isfinite(a)) or np.any(a < 0):
        raise ValueError(f"{name} must be finite and non-negative")
    sums = a.sum(axis=-1)
    if np.any(np.abs(sums - 1.0) > ROW_TOLERANCE):
        raise ValueError(f"{name}: each row must sum to 1, got sums {np.round(sums, 6).tolist()}")
    return a


@dataclass(frozen=True)
class ClassModel:
    """prior p(x_1) (K,), measurement M[x, c] = p(c | x) (K, K), transition
    T[x', x] = p(x_t = x | x_t-1 = x') (K, K); validated on construction."""

    prior: np.ndarray
    measurement: np.ndarray
    transition: np.ndarray

    def __post_init__(self) -> None:
        k = np.asarray(self.prior).shape[0] if np.ndim(self.prior) == 1 else -1
        if k < 2:
            raise ValueError(f"prior must be a vector of >= 2 classes, got {np.shape(self.prior)}")
        object.__setattr__(self, "prior", _stochastic("prior", self.prior, (k,)))
        object.__setattr__(
            self, "measurement", _stochastic("measurement", self.measurement, (k, k))
        )
        object.__setattr__(self, "transition", _stochastic("transition", self.transition, (k, k)))

    @property
    def n_classes(self) -> int:
        return int(self.prior.shape[0])

    def start(self, observed: int) -> np.ndarray:
        """b_1 = eta * prior * M[:, c_1]."""
        return _normalise(self.prior * self.measurement[:, observed], self.prior)

    def predict(self, belief: np.ndarray) -> np.ndarray:
        """T^T b: one time step without an observation."""
        return belief @ self.transition

    def correct(self, predicted: np.ndarray, observed: int, weight: float = 1.0) -> np.ndarray:
        """eta * M[:, c]^w * predicted (w = ``weight``; module docstring)."""
        return _normalise(predicted * self.tempered(weight)[:, observed], predicted)

    def tempered(self, weight: float) -> np.ndarray:
        """M^w elementwise (w clipped to [0, 1]), cached per w: the tracker asks for the
        same w every frame."""
        w = max(0.0, min(1.0, float(weight)))
        if w == 1.0:
            return self.measurement
        cache = self.__dict__.setdefault("_tempered", {})
        m = cache.get(w)
        if m is None:
            if len(cache) > 32:
                cache.clear()
            m = cache[w] = self.measurement**w
        return m

    def step(self, belief: np.ndarray, observed: int | None) -> np.ndarray:
        """One frame: predict, then correct with ``observed`` (None: predict only)."""
        predicted = self.predict(belief)
        return predicted if observed is None else self.correct(predicted, observed)

    def forward(self, observations: Sequence[int | None]) -> np.ndarray:
        """b_t after ``observations`` c_1..c_t (c_1 must be an observation)."""
        if not observations or observations[0] is None:
            raise ValueError("the first observation of a track is its starting detection")
        belief = self.start(int(observations[0]))
        for c in observations[1:]:
            belief = self.step(belief, c)
        return belief


def _normalise(unnormalised: np.ndarray, fallback: np.ndarray) -> np.ndarray:
    """eta * v; an observation impossible under every class (all zero) leaves the
    belief as it was (``fallback``) instead of dividing by zero."""
    total = unnormalised.sum()
    if total > 0.0 and total < np.inf:
        return unnormalised / total
    return np.asarray(fallback, dtype=np.float64) / float(np.sum(fallback))
