"""The class estimator of each track: a hidden Markov model over the classes (paper III-C).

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

One implementation of the step, vectorised over tracks: :meth:`ClassModel.step` takes
the (N, K) beliefs B_t-1 of N tracks (one row each) and their observations c (N,),
-1 where a track has none, and gives

    B_t[i] = eta_i * M^w[:, c_i] * (T^T B_t-1[i])    (c_i >= 0)
    B_t[i] = eta_i * (T^T B_t-1[i])                   (c_i = -1; eta_i = 1 but rounding)

for all rows at once (the tracker passes its T(dt) and w every frame); one belief (K,)
with one observation (an int, or None for none) works the same way.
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
        """b_1 = eta * prior * M[:, c_1]: the prior corrected by the first observation."""
        return self.correct(self.prior[None, :], np.array([observed]))[0]

    def predict(self, beliefs: np.ndarray, transition: np.ndarray | None = None) -> np.ndarray:
        """T^T b of every row b of ``beliefs`` (row form B T); ``transition`` replaces T
        (the tracker's T(dt))."""
        return np.asarray(beliefs) @ (self.transition if transition is None else transition)

    def correct(
        self, predicted: np.ndarray, observed: np.ndarray | int | None, weight: float = 1.0
    ) -> np.ndarray:
        """eta_i * M^w[:, c_i] * predicted[i] of each row i (module docstring), w =
        ``weight``; rows with c_i = -1 (or None for one belief) only normalised. An
        observation impossible under every class (eta undefined) leaves that row's
        prediction, normalised, instead of dividing by zero."""
        one = np.ndim(predicted) == 1
        pred = np.asarray(predicted, dtype=np.float64).reshape(-1, self.n_classes)
        obs = np.asarray(-1 if observed is None else observed).reshape(-1)
        seen = obs >= 0
        post = pred.copy()
        post[seen] *= self.tempered(weight)[:, obs[seen]].T
        totals = post.sum(axis=1)
        bad = ~((totals > 0) & (totals < np.inf))
        post[bad], totals[bad] = pred[bad], pred[bad].sum(axis=1)
        post /= totals[:, None]
        return post[0] if one else post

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

    def step(
        self,
        beliefs: np.ndarray,
        observed: np.ndarray | int | None,
        transition: np.ndarray | None = None,
        weight: float = 1.0,
    ) -> np.ndarray:
        """One frame of every track: :meth:`predict` with ``transition`` (None: T), then
        :meth:`correct` with ``observed`` (c_i = -1 / None: the prediction only) and
        ``weight`` w: B_t[i] = eta_i * M^w[:, c_i] * (T^T B_t-1[i])."""
        return self.correct(self.predict(beliefs, transition), observed, weight)

    def forward(self, observations: Sequence[int | None]) -> np.ndarray:
        """b_t after ``observations`` c_1..c_t (c_1 must be an observation)."""
        if not observations or observations[0] is None:
            raise ValueError("the first observation of a track is its starting detection")
        belief = self.start(int(observations[0]))
        for c in observations[1:]:
            belief = self.step(belief, c)
        return belief
