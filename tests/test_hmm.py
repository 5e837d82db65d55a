"""The class HMM (robotapp/perception/tracking/hmm.py): the forward recursion against a brute-force
sum over every hidden path, and what it does with a flickering detector."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from robotapp.perception.tracking.hmm import ClassModel


def _stochastic(rng: np.random.Generator, shape: tuple[int, ...]) -> np.ndarray:
    a = rng.random(shape) + 1e-3
    return a / a.sum(axis=-1, keepdims=True)


def _brute_force(model: ClassModel, obs: list[int | None]) -> np.ndarray:
    """p(x_t | c_1:t) by summing p(x_1:t, c_1:t) over all K^t hidden paths."""
    k = model.n_classes
    post = np.zeros(k)
    for path in itertools.product(range(k), repeat=len(obs)):
        p = model.prior[path[0]] * model.measurement[path[0], obs[0]]
        for t in range(1, len(obs)):
            p *= model.transition[path[t - 1], path[t]]
            if obs[t] is not None:
                p *= model.measurement[path[t], obs[t]]
        post[path[-1]] += p
    return post / post.sum()


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    k=st.integers(2, 4),
    length=st.integers(1, 5),
    data=st.data(),
)
def test_forward_equals_brute_force_over_all_paths(
    seed: int, k: int, length: int, data: st.DataObject
) -> None:
    rng = np.random.default_rng(seed)
    model = ClassModel(_stochastic(rng, (k,)), _stochastic(rng, (k, k)), _stochastic(rng, (k, k)))
    first = data.draw(st.integers(0, k - 1))
    rest = data.draw(st.lists(st.one_of(st.none(), st.integers(0, k - 1)), max_size=length - 1))
    obs = [first, *rest]
    np.testing.assert_allclose(model.forward(obs), _brute_force(model, obs), atol=1e-10)


def _six_class_model() -> ClassModel:
    # detector confusion: right 45 %, missed (background) 25 %, each other class 6 %
    m = np.full((6, 6), 0.06)
    m[:, 0] = 0.25
    np.fill_diagonal(m, 0.45)
    m[0] = [0.95, 0.01, 0.01, 0.01, 0.01, 0.01]
    m /= m.sum(axis=1, keepdims=True)
    t = np.full((6, 6), 1e-3)
    t[0] = 0.0
    np.fill_diagonal(t, 0.0)
    np.fill_diagonal(t, 1.0 - t.sum(axis=1))
    prior = np.array([0.5, 0.1, 0.1, 0.1, 0.1, 0.1])
    return ClassModel(prior, m, t)


def test_a_flickering_detector_gives_a_steady_belief() -> None:
    """Detections of a walker user drawn from the confusion matrix flicker between
    classes and misses; the HMM's most likely class settles on walker and stays."""
    model = _six_class_model()
    rng = np.random.default_rng(3)
    true = 5
    obs = [int(rng.choice(6, p=model.measurement[true])) for _ in range(200)]
    while obs[0] == 0:  # a track starts with a detection
        obs.pop(0)
    belief = model.start(obs[0])
    labels = []
    for c in obs[1:]:
        belief = model.step(belief, c)
        labels.append(int(np.argmax(belief)))
    raw = [c for c in obs if c != 0]
    raw_right = np.mean([c == true for c in raw])
    assert raw_right < 0.8  # the detector alone flickers
    settled = labels[10:]
    assert np.mean([lab == true for lab in settled]) > 0.97
    changes = sum(a != b for a, b in itertools.pairwise(labels[10:]))
    assert changes <= 2


def test_no_observation_is_the_transition_only() -> None:
    model = _six_class_model()
    b = model.start(2)
    np.testing.assert_allclose(model.step(b, None), b @ model.transition)
    assert model.step(b, None).sum() == pytest.approx(1.0)


def test_bad_models_are_refused_with_the_reason() -> None:
    m = _six_class_model()
    with pytest.raises(ValueError, match="measurement: each row must sum to 1"):
        ClassModel(m.prior, m.measurement * 2, m.transition)
    with pytest.raises(ValueError, match="transition must have shape"):
        ClassModel(m.prior, m.measurement, m.transition[:5])
    with pytest.raises(ValueError, match="non-negative"):
        bad = m.transition.copy()
        bad[1] = [0.0, 1.5, -0.5, 0.0, 0.0, 0.0]  # sums to 1, one entry negative
        ClassModel(m.prior, m.measurement, bad)


def test_tempered_observations() -> None:
    """weight 0: no evidence; 1: the paper's update; w: likelihood M[:, c]^w."""
    model = _six_class_model()
    b = model.start(3)
    np.testing.assert_allclose(model.correct(b, 0, 0.0), b)
    np.testing.assert_allclose(model.correct(b, 0, 1.0), model.correct(b, 0))
    w = 1 / 3
    expected = b * model.measurement[:, 0] ** w
    np.testing.assert_allclose(model.correct(b, 0, w), expected / expected.sum())
    three = model.correct(model.correct(model.correct(b, 0, w), 0, w), 0, w)
    np.testing.assert_allclose(three, model.correct(b, 0))  # three thirds = one full frame
