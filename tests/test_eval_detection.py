"""Detection metrics: worked AP example, oracle cases with closed-form results, the
framework evaluation, distance bins, the confusion matrix and the IoU matrix."""

from __future__ import annotations

import math

import numpy as np
import pytest

from robotapp.common.classes import PERSON_CLASSES
from robotapp.tools.evaluation.detection import (
    average_precision,
    by_distance,
    confusion_matrix,
    framework_eval,
    iou_matrix,
    mean_ap,
    within_distance,
)
from robotapp.tools.evaluation.types import GtBox, Hypothesis

H = 40.0  # box height, above MIN_HEIGHT_PX


def box(x: float, w: float = 10.0, y: float = 0.0, h: float = H) -> tuple[float, ...]:
    return (x, y, x + w, y + h)


def hyp_of(gt: GtBox, score: float = 1.0, cls: str | None = None, **kw) -> Hypothesis:
    return Hypothesis(gt.frame, cls or gt.cls, gt.box, score, distance_m=gt.distance_m, **kw)


def scene(n_frames: int = 20, seed: int = 0) -> list[GtBox]:
    """Every class in every frame, side by side (no overlap), 20 px wide, 60 px high."""
    rng = np.random.default_rng(seed)
    out = []
    for f in range(n_frames):
        for k, c in enumerate(PERSON_CLASSES):
            x = 100.0 * k + float(rng.uniform(0, 50))
            out.append(GtBox(f, c, box(x, 20.0, 10.0, 60.0), distance_m=1.0 + k))
    return out


# --------------------------------------------------------------------------- worked example


def worked_example() -> tuple[list[GtBox], list[Hypothesis]]:
    gts = [
        GtBox(0, "pedestrian", box(0)),  # G1
        GtBox(0, "pedestrian", box(50), difficult=True),  # G2 (difficult)
        GtBox(1, "pedestrian", box(0)),  # G3
    ]
    hyps = [
        Hypothesis(0, "pedestrian", box(0), 0.9),  # h1 on G1
        Hypothesis(1, "pedestrian", box(100), 0.8),  # h2 on nothing, ties with h3
        Hypothesis(1, "pedestrian", box(0), 0.8),  # h3 on G3
        Hypothesis(0, "pedestrian", box(50), 0.7),  # h4 on the difficult G2
        Hypothesis(0, "pedestrian", box(0.5), 0.6),  # h5 duplicate on G1
    ]
    return gts, hyps


def test_worked_example_with_ties_and_difficult() -> None:
    # n_gt = 2 (G1, G3; G2 is difficult).
    # Rank (score desc, ties in input order): h1 0.9, h2 0.8, h3 0.8, h4 0.7, h5 0.6.
    #   h1 -> G1 TP; h2 -> FP; h3 -> G3 TP; h4 -> difficult G2: ignored (dropped);
    #   h5 -> G1 already used, no other candidate: FP.
    # Counted:    h1  h2   h3   h5
    #   TP cum:    1   1    2    2
    #   precision  1  1/2  2/3  1/2
    #   recall    .5  .5    1    1
    #   envelope   1  2/3  2/3  1/2
    # AP = 0.5 * 1 + 0 * 2/3 + 0.5 * 2/3 + 0 * 1/2 = 1/2 + 1/3 = 5/6.
    gts, hyps = worked_example()
    r = average_precision(gts, hyps, "pedestrian")
    assert r.n_gt == 2
    assert r.ap == pytest.approx(5.0 / 6.0, abs=1e-12)
    np.testing.assert_allclose(r.precision, [1.0, 0.5, 2.0 / 3.0, 0.5])
    np.testing.assert_allclose(r.recall, [0.5, 0.5, 1.0, 1.0])
    np.testing.assert_allclose(r.scores, [0.9, 0.8, 0.8, 0.6])
    # The tie is broken by input order: h3 before h2 gives TP, TP, FP, FP -> AP 1.
    swapped = [hyps[0], hyps[2], hyps[1], hyps[3], hyps[4]]
    assert average_precision(gts, swapped, "pedestrian").ap == pytest.approx(1.0)
    # A lower-scored extra false positive does not lower the AP.
    extra = [*hyps, Hypothesis(1, "pedestrian", box(300), 0.1)]
    assert average_precision(gts, extra, "pedestrian").ap == pytest.approx(5.0 / 6.0)


def test_no_ground_truth_is_nan_and_left_out_of_map() -> None:
    gts, hyps = worked_example()
    r = average_precision(gts, hyps, "walker")
    assert math.isnan(r.ap) and r.n_gt == 0
    m = mean_ap(gts, hyps)
    assert m.map == pytest.approx(5.0 / 6.0)
    assert all(math.isnan(m.ap[c]) for c in PERSON_CLASSES if c != "pedestrian")
    assert math.isnan(mean_ap([], hyps).map)


def test_no_hypotheses_is_zero() -> None:
    gts, _ = worked_example()
    r = average_precision(gts, [], "pedestrian")
    assert r.ap == 0.0 and r.precision.size == 0


# --------------------------------------------------------------------------- oracles


def test_oracle_exact_boxes() -> None:
    gts = scene()
    hyps = [hyp_of(g, score=0.5) for g in gts]
    m = mean_ap(gts, hyps)
    assert m.map == pytest.approx(1.0)
    assert all(v == pytest.approx(1.0) for v in m.ap.values())
    fw = framework_eval(gts, hyps)
    assert fw.map == pytest.approx(1.0) and fw.recall == pytest.approx(1.0)
    cm = confusion_matrix(gts, hyps)
    assert cm.shape == (6, 6)
    np.testing.assert_array_equal(cm, np.diag([0] + [20] * 5))


@pytest.mark.parametrize(("frac", "expected"), [(0.2, 1.0), (0.3, 1.0), (0.34, 0.0), (0.4, 0.0)])
def test_oracle_jitter(frac: float, expected: float) -> None:
    # A horizontal shift of frac * width: IoU = (1 - frac) / (1 + frac), >= 0.5 iff frac <= 1/3.
    gts = scene()
    hyps = []
    for g in gts:
        x1, y1, x2, y2 = g.box
        d = frac * (x2 - x1)
        hyps.append(Hypothesis(g.frame, g.cls, (x1 + d, y1, x2 + d, y2), 0.7))
    assert mean_ap(gts, hyps).map == pytest.approx(expected)
    assert framework_eval(gts, hyps).recall == pytest.approx(expected)


@pytest.mark.parametrize("p", [0.1, 0.25, 0.5])
def test_oracle_dropped_with_equal_scores(p: float) -> None:
    # All kept hypotheses are true positives, so precision is 1 at every rank and
    # AP = sum of recall steps = final recall = (N - dropped) / N exactly.
    rng = np.random.default_rng(1)
    gts = [g for g in scene(40) if g.cls == "crutches"]
    n = len(gts)
    n_drop = round(p * n)
    keep = np.sort(rng.permutation(n)[n_drop:])
    hyps = [hyp_of(gts[i], score=0.5) for i in keep]
    r = average_precision(gts, hyps, "crutches")
    assert r.ap == pytest.approx((n - n_drop) / n, abs=1e-12)
    assert r.recall[-1] == pytest.approx(1 - n_drop / n, abs=1e-12)
    # Equal-score false positives after the true positives in input order: unchanged.
    fps = [Hypothesis(g.frame, "crutches", box(900), 0.5) for g in gts[:5]]
    assert average_precision(gts, hyps + fps, "crutches").ap == pytest.approx(r.ap, abs=1e-12)
    # ... and before them: TP i (1-based) of K comes after m FPs, precision i / (m + i),
    # increasing in i, so the envelope is the last one, K / (m + K), at every step:
    # AP = (K / n) * K / (m + K). (p = 0.5: n = 40, K = 20, m = 5 -> 0.5 * 0.8 = 0.4.)
    m, k = len(fps), len(hyps)
    expected = (k / n) * k / (m + k)
    assert average_precision(gts, fps + hyps, "crutches").ap == pytest.approx(expected)


def test_oracle_relabelled_walker_as_crutches() -> None:
    gts = scene()
    hyps = [hyp_of(g, cls="crutches" if g.cls == "walker" else None) for g in gts]
    m = mean_ap(gts, hyps)
    assert m.ap["walker"] == 0.0
    assert m.ap["pedestrian"] == pytest.approx(1.0)
    cm = confusion_matrix(gts, hyps)
    w, c = 1 + PERSON_CLASSES.index("walker"), 1 + PERSON_CLASSES.index("crutches")
    assert cm[w].sum() == 20 and cm[w, c] == 20
    assert cm[c, c] == 20 and cm[0].sum() == 0 and cm[:, 0].sum() == 0
    fw = framework_eval(gts, hyps)
    assert fw.ap["walker"] == 0.0 and fw.class_recall["walker"] == 0.0
    assert fw.recall == pytest.approx(0.8)


def test_extra_lower_scored_hypotheses_do_not_lower_ap() -> None:
    gts = scene()
    hyps = [hyp_of(g, score=0.9) for g in gts]
    extra = [Hypothesis(g.frame, g.cls, box(g.box[0] + 55, 20.0), 0.1) for g in gts]
    assert mean_ap(gts, hyps + extra).map == pytest.approx(1.0)
    assert framework_eval(gts, extra + hyps).map == pytest.approx(1.0)
    # The false positives are background in the confusion matrix.
    assert confusion_matrix(gts, hyps + extra)[0, 1:].tolist() == [20] * 5


def test_difficult_ignored_both_ways() -> None:
    easy = GtBox(0, "wheelchair", box(0))
    hard = GtBox(0, "wheelchair", box(100), difficult=True)
    small = GtBox(0, "wheelchair", box(200, h=10.0))  # under MIN_HEIGHT_PX: difficult
    gts = [easy, hard, small]
    # Missed difficult ground truth is no miss.
    r = average_precision(gts, [hyp_of(easy)], "wheelchair")
    assert r.n_gt == 1 and r.ap == pytest.approx(1.0)
    # Hypotheses on difficult ground truth (even several, even scored highest) are no FPs.
    hyps = [hyp_of(hard, 0.99), hyp_of(hard, 0.98), hyp_of(small, 0.97), hyp_of(easy, 0.5)]
    r = average_precision(gts, hyps, "wheelchair")
    assert r.ap == pytest.approx(1.0) and r.scores.tolist() == [0.5]
    # In the confusion matrix one hypothesis pairs with `hard`; the duplicate, unpaired
    # but on difficult ground truth, is not background either.
    cm = confusion_matrix(gts, hyps)
    assert cm.sum() == 1 and cm[2, 2] == 1
    assert confusion_matrix(gts, [])[2, 0] == 1  # only the easy one is missed


def test_unmatched_ground_truth_preferred_over_used_one() -> None:
    # Two overlapping GT; the second hypothesis's best IoU is the used G1, but it also
    # overlaps the unmatched G2 with IoU >= 0.5: it takes G2 (TP).
    g1, g2 = GtBox(0, "walker", box(0)), GtBox(0, "walker", box(2))
    hyps = [Hypothesis(0, "walker", box(0), 0.9), Hypothesis(0, "walker", box(1), 0.8)]
    assert average_precision([g1, g2], hyps, "walker").ap == pytest.approx(1.0)


# --------------------------------------------------------------------------- framework


def test_framework_ignores_out_of_fov() -> None:
    gts = [GtBox(0, "pedestrian", box(0)), GtBox(0, "pedestrian", box(500), in_fov=False)]
    hyps = [
        Hypothesis(0, "pedestrian", box(0), 0.5),
        Hypothesis(0, "pedestrian", box(300), 0.9, in_fov=False),  # FP outside: not counted
    ]
    fw = framework_eval(gts, hyps)
    assert fw.n_gt["pedestrian"] == 1
    assert fw.recall == pytest.approx(1.0) and fw.map == pytest.approx(1.0)
    inside = [Hypothesis(0, "pedestrian", box(300), 0.9), hyps[0]]
    assert framework_eval(gts, inside).map == pytest.approx(0.5)


def test_framework_counts_occluded_amodal_ground_truth() -> None:
    # The occluded person (difficult by visibility) has its amodal box and counts.
    gts = [GtBox(0, "walker", box(0)), GtBox(0, "walker", box(100), difficult=True)]
    fw = framework_eval(gts, [Hypothesis(0, "walker", box(0), 0.5)])
    assert fw.n_gt["walker"] == 2 and fw.recall == pytest.approx(0.5)
    fw = framework_eval(gts, [Hypothesis(0, "walker", g.box, 0.5) for g in gts])
    assert fw.recall == pytest.approx(1.0)
    # Optionally ignored like the detector AP.
    fw = framework_eval(gts, [Hypothesis(0, "walker", box(0), 0.5)], ignore_difficult=True)
    assert fw.n_gt["walker"] == 1 and fw.recall == pytest.approx(1.0)
    dupes = [Hypothesis(0, "walker", g.box, 0.9) for g in (gts[1], gts[1], gts[0])]
    fw = framework_eval(gts, dupes, ignore_difficult=True)
    assert fw.map == pytest.approx(1.0) and fw.curves["walker"].scores.size == 1


def test_framework_hungarian_one_hypothesis_one_ground_truth() -> None:
    # One hypothesis overlapping two ground truth (IoU 2/3 each) pairs with one only.
    gts = [GtBox(0, "crutches", box(0)), GtBox(0, "crutches", box(4))]
    fw = framework_eval(gts, [Hypothesis(0, "crutches", box(2), 0.5)])
    assert fw.n_tp["crutches"] == 1 and fw.recall == pytest.approx(0.5)
    cm = confusion_matrix(gts, [Hypothesis(0, "crutches", box(2), 0.5)])
    c = 1 + PERSON_CLASSES.index("crutches")
    assert cm[c, c] == 1 and cm[c, 0] == 1


def test_framework_hungarian_beats_greedy() -> None:
    # A=[0,10], B=[3,13]; h1=[0.5,10.5]: IoU(A)=0.905, IoU(B)=0.6; h2=[-2,8]: IoU(A)=0.667,
    # IoU(B)=0.333. Greedy by IoU takes h1-A and leaves B unmatched; Hungarian pairs
    # h1-B, h2-A: two true positives.
    gts = [GtBox(0, "pedestrian", box(0)), GtBox(0, "pedestrian", box(3))]
    hyps = [Hypothesis(0, "pedestrian", box(0.5), 0.9), Hypothesis(0, "pedestrian", box(-2), 0.8)]
    fw = framework_eval(gts, hyps)
    assert fw.recall == pytest.approx(1.0) and fw.map == pytest.approx(1.0)
    assert confusion_matrix(gts, hyps)[1, 1] == 2


def test_framework_wrong_class_is_fp_of_its_class() -> None:
    gts = [GtBox(0, "pedestrian", box(0)), GtBox(0, "wheelchair", box(100))]
    hyps = [Hypothesis(0, "wheelchair", box(0), 0.9), Hypothesis(0, "wheelchair", box(100), 0.5)]
    fw = framework_eval(gts, hyps)
    assert fw.ap["pedestrian"] == 0.0
    assert fw.ap["wheelchair"] == pytest.approx(0.5)  # FP at 0.9, then TP: 1 * 1/2
    assert fw.recall == pytest.approx(0.5)
    assert math.isnan(fw.ap["walker"]) and fw.map == pytest.approx(0.25)


# --------------------------------------------------------------------------- distance


def test_within_distance_and_bins() -> None:
    gts = [
        GtBox(0, "pedestrian", box(0), distance_m=2.0),
        GtBox(0, "pedestrian", box(100), distance_m=3.5),  # missed
        GtBox(0, "pedestrian", box(200), distance_m=8.0),
        GtBox(0, "pedestrian", box(300), distance_m=None),  # only in "all"
    ]
    hyps = [hyp_of(gts[0]), hyp_of(gts[2]), Hypothesis(0, "pedestrian", box(300), 1.0)]
    g, h = within_distance(gts, hyps, 3.0)
    assert g == [gts[0]] and h == [hyps[0]]
    g, h = within_distance(gts, hyps, 8.0)  # inclusive; no distance -> dropped
    assert len(g) == 3 and len(h) == 2
    res = by_distance(gts, hyps, bins=(1, 3, 4, 10))
    assert list(res) == ["<1", "<3", "<4", "<10", "all"]
    assert math.isnan(res["<1"])
    assert res["<3"] == pytest.approx(1.0)
    assert res["<4"] == pytest.approx(0.5)
    assert res["<10"] == pytest.approx(2.0 / 3.0)
    assert res["all"] == pytest.approx(3.0 / 4.0)
    fw = by_distance(gts, hyps, bins=(3, 4, 10), framework=True)
    assert fw["<4"] == pytest.approx(0.5) and fw["all"] == pytest.approx(0.75)


# --------------------------------------------------------------------------- IoU


def test_iou_matrix_against_brute_force() -> None:
    rng = np.random.default_rng(3)
    xy = rng.uniform(0, 50, size=(30, 2))
    wh = rng.uniform(0, 30, size=(30, 2))
    wh[0] = 0.0  # an empty box
    boxes = np.hstack([xy, xy + wh])
    a, b = boxes[:12], boxes[12:]
    m = iou_matrix(a, b)
    assert m.shape == (12, 18)
    for i in range(12):
        for j in range(18):
            ax1, ay1, ax2, ay2 = a[i]
            bx1, by1, bx2, by2 = b[j]
            iw = max(0.0, min(ax2, bx2) - max(ax1, bx1))
            ih = max(0.0, min(ay2, by2) - max(ay1, by1))
            inter = iw * ih
            union = (ax2 - ax1) * (ay2 - ay1) + (bx2 - bx1) * (by2 - by1) - inter
            expected = inter / union if union > 0 else 0.0
            assert m[i, j] == pytest.approx(expected, abs=1e-12)
    np.testing.assert_allclose(iou_matrix(a, a).diagonal()[1:], 1.0)
    assert iou_matrix(a[:1], a[:1])[0, 0] == 0.0
    assert iou_matrix(np.zeros((0, 4)), b).shape == (0, 18)
    # Continuous boxes: [0,10] and [5,15] overlap by 5 of 15.
    assert iou_matrix([box(0)], [box(5)])[0, 0] == pytest.approx(1.0 / 3.0)
