"""CLEAR MOT (robotapp.tools.evaluation.mot): closed-form oracles, and agreement with py-motmetrics
on synthetic people-tracking sequences (noise, drops, false positives, identity swaps,
tracks that come back with a new id)."""

from __future__ import annotations

import math

import motmetrics as mm  # the dev extra installs it: a missing reference is a failure
import numpy as np
import pytest
from scipy.spatial.distance import cdist

from robotapp.tools.evaluation.mot import MotFrame, clear_mot

RADIUS = 0.5


def frame(gt: dict[int, tuple[float, float]], hyp: dict[int, tuple[float, float]]) -> MotFrame:
    return MotFrame(
        gt_ids=tuple(gt),
        gt_xy=np.array(list(gt.values()), dtype=float).reshape(-1, 2),
        hyp_ids=tuple(hyp),
        hyp_xy=np.array(list(hyp.values()), dtype=float).reshape(-1, 2),
    )


# --------------------------------------------------------------------- synthetic sequences


def make_sequence(seed: int, people: int = 6, length: int = 80) -> list[MotFrame]:
    """People walking straight lines (with jitter) through a 6 m x 6 m area, so that paths
    cross; hypotheses = ground truth + Gaussian noise (sometimes beyond the radius), with
    random drops, random false positives (some with recurring ids), identity swaps between
    two tracks, and tracks that vanish for a few frames and come back with a new id."""
    rng = np.random.default_rng(seed)
    dt = 0.1
    start = rng.uniform(0.0, 6.0, size=(people, 2))
    heading = rng.uniform(0.0, 2 * np.pi, size=people)
    speed = rng.uniform(0.5, 1.5, size=people)
    vel = np.stack([np.cos(heading), np.sin(heading)], axis=1) * speed[:, None]
    enter = rng.integers(0, length // 4, size=people)
    leave = rng.integers(3 * length // 4, length + 1, size=people)
    sigma = rng.uniform(0.05, 0.25)
    p_drop = rng.uniform(0.0, 0.2)
    fp_rate = rng.uniform(0.0, 1.5)

    track_of = {k: 100 + k for k in range(people)}  # person -> current hypothesis id
    next_id = 100 + people
    swaps = {int(t): rng.choice(people, size=2, replace=False) for t in rng.integers(5, length, 3)}
    gaps = {}  # person -> (first missing frame, first frame back with a new id)
    for k in rng.choice(people, size=min(2, people), replace=False):
        a = int(rng.integers(enter[k] + 2, max(enter[k] + 3, leave[k] - 8)))
        gaps[int(k)] = (a, a + int(rng.integers(1, 6)))

    frames = []
    for t in range(length):
        if t in swaps:
            a, b = (int(x) for x in swaps[t])
            track_of[a], track_of[b] = track_of[b], track_of[a]
        gt, hyp = {}, {}
        for k in range(people):
            if not enter[k] <= t < leave[k]:
                continue
            pos = start[k] + vel[k] * dt * t + rng.normal(0.0, 0.02, 2)
            gt[k] = tuple(pos)
            if k in gaps and t == gaps[k][1]:
                track_of[k] = next_id
                next_id += 1
            if k in gaps and gaps[k][0] <= t < gaps[k][1]:
                continue
            if rng.random() < p_drop:
                continue
            hyp[track_of[k]] = tuple(pos + rng.normal(0.0, sigma, 2))
        for _ in range(rng.poisson(fp_rate)):
            fid = int(rng.integers(900, 905)) if rng.random() < 0.5 else next_id
            if fid == next_id:
                next_id += 1
            if fid not in hyp:
                # half of them near a real person (competing with the true hypothesis)
                if gt and rng.random() < 0.5:
                    anchor = np.array(gt[int(rng.choice(list(gt)))])
                    hyp[fid] = tuple(anchor + rng.normal(0.0, 0.3, 2))
                else:
                    hyp[fid] = tuple(rng.uniform(0.0, 6.0, 2))
        # shuffle the hypothesis order: the metric must not depend on it beyond motmetrics'
        # own (identical) handling
        items = list(hyp.items())
        order = rng.permutation(len(items))
        frames.append(frame(gt, dict(items[i] for i in order)))
    # a few empty frames, and frames with only ground truth / only hypotheses
    frames.insert(length // 2, frame({}, {}))
    frames.insert(length // 3, frame({}, {950: (1.0, 1.0)}))
    frames.insert(length // 5, frame({0: (3.0, 3.0)}, {}))
    return frames


def motmetrics_summary(frames: list[MotFrame], radius: float) -> dict[str, float]:
    """py-motmetrics on the same input: the Euclidean distance matrix, np.nan beyond the
    radius (motmetrics.distances.norm2squared_matrix would give squared distances, and
    iou_matrix does not apply; so we give it the matrix ourselves)."""
    acc = mm.MOTAccumulator(auto_id=True)
    for f in frames:
        d = cdist(f.gt_xy, f.hyp_xy) if len(f.gt_ids) and len(f.hyp_ids) else None
        if d is None:
            d = np.empty((len(f.gt_ids), len(f.hyp_ids)))
        else:
            d[d > radius] = np.nan
        acc.update(list(f.gt_ids), list(f.hyp_ids), d)
    names = [
        "mota",
        "motp",
        "num_switches",
        "num_false_positives",
        "num_misses",
        "num_matches",
        "num_detections",
        "num_objects",
        "num_frames",
    ]
    df = mm.metrics.create().compute(acc, metrics=names, name="seq")
    return {n: float(df.loc["seq", n]) for n in names}


def assert_same_as_motmetrics(frames: list[MotFrame], radius: float) -> None:
    ours = clear_mot(frames, radius_m=radius)
    ref = motmetrics_summary(frames, radius)
    assert ours.id_switches == ref["num_switches"]
    assert ours.false_positives == ref["num_false_positives"]
    assert ours.misses == ref["num_misses"]
    assert ours.matches == ref["num_detections"]  # motmetrics: MATCH + SWITCH events
    assert ours.matches - ours.id_switches == ref["num_matches"]
    assert ours.n_gt == ref["num_objects"]
    assert ours.frames == ref["num_frames"]
    assert ours.mota == pytest.approx(ref["mota"], abs=1e-9)
    assert ours.motp == pytest.approx(ref["motp"], abs=1e-9)


@pytest.mark.parametrize("seed", range(12))
def test_matches_motmetrics_on_synthetic_sequences(seed: int) -> None:
    frames = make_sequence(seed)
    result = clear_mot(frames, radius_m=RADIUS)
    # the sequences exercise every kind of error
    assert result.id_switches > 0 and result.false_positives > 0 and result.misses > 0
    assert_same_as_motmetrics(frames, RADIUS)


@pytest.mark.parametrize("radius", [0.2, 0.35, 1.0, 2.5])
def test_matches_motmetrics_for_other_radii(radius: float) -> None:
    assert_same_as_motmetrics(make_sequence(100 + int(radius * 10), people=8), radius)


def test_matches_motmetrics_in_crowds() -> None:
    """Many people in a small area: many competing pairs inside the radius."""
    rng = np.random.default_rng(7)
    frames = []
    ids = list(range(12))
    for _ in range(60):
        pos = rng.uniform(0.0, 2.0, size=(12, 2))
        keep = rng.random(12) > 0.2
        hyp_ids = rng.permutation(20)[:12] if rng.random() < 0.3 else np.arange(12)
        hyp = pos + rng.normal(0.0, 0.2, size=pos.shape)
        frames.append(
            MotFrame(
                tuple(ids),
                pos,
                tuple(int(h) for h in hyp_ids[keep]),
                hyp[keep],
            )
        )
    assert_same_as_motmetrics(frames, RADIUS)


def test_matches_motmetrics_on_hand_made_cases() -> None:
    for frames in (
        swap_sequence(),
        comeback_sequence(),
        [frame({1: (0, 0)}, {5: (0, 0)}), frame({1: (0, 0)}, {5: (0.4, 0), 6: (0.01, 0)})],
        [frame({1: (0, 0), 2: (0.3, 0)}, {5: (0.1, 0), 6: (0.75, 0)})],
    ):
        assert_same_as_motmetrics(frames, RADIUS)
    assert_same_as_motmetrics([chain_frame()], 1.0)


# -------------------------------------------------------------------------- closed form


def walkers(length: int = 10) -> list[dict[int, tuple[float, float]]]:
    """Three people 2 m apart walking along x."""
    return [{k: (0.1 * t, 2.0 * k) for k in range(3)} for t in range(length)]


def swap_sequence(at: int = 5) -> list[MotFrame]:
    """Tracker follows every person exactly, but swaps the ids of people 0 and 1 at `at`."""
    out = []
    for t, gt in enumerate(walkers()):
        ids = {0: 10, 1: 11, 2: 12} if t < at else {0: 11, 1: 10, 2: 12}
        out.append(frame(gt, {ids[k]: xy for k, xy in gt.items()}))
    return out


def comeback_sequence() -> list[MotFrame]:
    """Person 0 lost for frames 3-4, then found again under a new id."""
    out = []
    for t, gt in enumerate(walkers()):
        hyp = {10 + k: xy for k, xy in gt.items()}
        if t in (3, 4):
            del hyp[10]
        elif t > 4:
            hyp[20] = hyp.pop(10)
        out.append(frame(gt, hyp))
    return out


def test_perfect_hypotheses() -> None:
    frames = [frame(gt, {10 + k: xy for k, xy in gt.items()}) for gt in walkers()]
    r = clear_mot(frames)
    assert (r.mota, r.motp, r.id_switches, r.false_positives, r.misses) == (1.0, 0.0, 0, 0, 0)
    assert (r.matches, r.n_gt, r.frames) == (30, 30, 10)


def test_all_hypotheses_missing() -> None:
    r = clear_mot([frame(gt, {}) for gt in walkers()])
    assert r.mota == 0.0 and r.misses == r.n_gt == 30
    assert r.matches == 0 and math.isnan(r.motp)


def test_one_swap_is_two_switches() -> None:
    r = clear_mot(swap_sequence(at=5))
    assert r.id_switches == 2 and r.false_positives == r.misses == 0
    assert r.mota == pytest.approx(1.0 - 2 / 30)
    assert r.motp == 0.0 and r.matches == 30


@pytest.mark.parametrize("d", [0.0, 0.1, 0.25, 0.49])
def test_constant_shift_gives_motp_d(d: float) -> None:
    rng = np.random.default_rng(3)
    direction = rng.normal(size=(10, 3, 2))
    direction /= np.linalg.norm(direction, axis=2, keepdims=True)
    frames = []
    for t, gt in enumerate(walkers()):
        xy = np.array(list(gt.values()))
        frames.append(MotFrame(tuple(gt), xy, (10, 11, 12), xy + d * direction[t]))
    r = clear_mot(frames)
    assert r.motp == pytest.approx(d, abs=1e-12)
    assert r.mota == 1.0 and r.id_switches == 0


def test_shift_beyond_radius_is_miss_and_false_positive() -> None:
    frames = [frame(gt, {10 + k: (x + 0.6, y) for k, (x, y) in gt.items()}) for gt in walkers()]
    r = clear_mot(frames)
    assert (r.matches, r.misses, r.false_positives) == (0, 30, 30)
    assert r.mota == -1.0


def test_distance_equal_to_radius_matches() -> None:
    r = clear_mot([frame({1: (0.0, 0.0)}, {2: (0.5, 0.0)})], radius_m=0.5)
    assert r.matches == 1 and r.motp == 0.5


def test_comeback_with_new_id_is_one_switch() -> None:
    r = clear_mot(comeback_sequence())
    assert (r.id_switches, r.misses, r.false_positives) == (1, 2, 0)
    assert r.mota == pytest.approx(1.0 - 3 / 30)


def test_switch_rule_uses_last_match_ever() -> None:
    """A -> h1, missed (h1 gone) for two frames, h1 again: no switch (the last match is
    remembered through the gap). A -> h1, h2, h1: two switches."""
    back = [frame({1: (0, 0)}, {5: (0, 0)}), frame({1: (0, 0)}, {}), frame({1: (0, 0)}, {})]
    back.append(frame({1: (0, 0)}, {5: (0, 0)}))
    assert clear_mot(back).id_switches == 0
    # absent ground truth (not only missed) keeps its last match too
    absent = [frame({1: (0, 0)}, {5: (0, 0)}), frame({}, {}), frame({1: (0, 0)}, {6: (0, 0)})]
    assert clear_mot(absent).id_switches == 1
    flip = [frame({1: (0, 0)}, {h: (0, 0)}) for h in (5, 6, 6, 5)]
    assert clear_mot(flip).id_switches == 2


def test_previous_correspondence_is_kept_within_radius() -> None:
    """Frame 2: the old partner (0.4 m away) is kept although a closer one is there."""
    frames = [frame({1: (0, 0)}, {5: (0, 0)}), frame({1: (0, 0)}, {5: (0.4, 0), 6: (0.01, 0)})]
    r = clear_mot(frames)
    assert (r.id_switches, r.false_positives, r.matches) == (0, 1, 2)
    assert r.motp == pytest.approx(0.2)
    # once the old partner leaves the radius, the closer one takes over: one switch
    frames.append(frame({1: (0, 0)}, {5: (0.6, 0), 6: (0.01, 0)}))
    r = clear_mot(frames)
    assert (r.id_switches, r.false_positives, r.matches) == (1, 2, 3)


def test_hungarian_matches_the_most_pairs_first() -> None:
    """Greedy nearest (1-5, 0.1 m) would leave 2 unmatched; the assignment matches both."""
    r = clear_mot([frame({1: (0, 0), 2: (0.3, 0)}, {5: (0.1, 0), 6: (0.75, 0)})])
    assert (r.matches, r.misses, r.false_positives) == (2, 0, 0)
    assert r.motp == pytest.approx((0.1 + 0.45) / 2)
    # a chain A .. x=B .. y=C .. z, 0.9 m apart, radius 1 m: three pairs of 0.9 m (2.7 m in
    # all) beat two pairs of 0 m; a solver that only prices forbidden pairs slightly above
    # the largest allowed distance would take the two.
    r = clear_mot([chain_frame()], radius_m=1.0)
    assert (r.matches, r.misses, r.false_positives) == (3, 0, 0)
    assert r.motp == pytest.approx(0.9)


def chain_frame() -> MotFrame:
    return frame(
        {1: (0.0, 0), 2: (0.9, 0), 3: (1.8, 0)},
        {7: (0.9, 0), 8: (1.8, 0), 9: (2.7, 0)},
    )


def test_no_ground_truth_gives_nan_mota() -> None:
    r = clear_mot([frame({}, {1: (0, 0)}), frame({}, {})])
    assert math.isnan(r.mota) and math.isnan(r.motp)
    assert (r.false_positives, r.n_gt, r.frames) == (1, 0, 2)
    empty = clear_mot([])
    assert math.isnan(empty.mota) and empty.frames == 0


def test_frame_validation() -> None:
    with pytest.raises(ValueError, match="rows"):
        MotFrame((1, 2), np.zeros((1, 2)), (), np.zeros((0, 2)))
    with pytest.raises(ValueError, match="shape"):
        MotFrame((1,), np.zeros((1, 3)), (), np.zeros((0, 2)))
    with pytest.raises(ValueError, match="unique"):
        MotFrame((1, 1), np.zeros((2, 2)), (), np.zeros((0, 2)))
    with pytest.raises(ValueError, match="radius"):
        clear_mot([], radius_m=0.0)
    f = MotFrame([3], [[1.0, 2.0]], [], [])  # lists are accepted and normalised
    assert f.gt_ids == (3,) and f.hyp_xy.shape == (0, 2)
