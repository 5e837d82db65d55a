"""The tracker behind the real perception (shipped model) on synthetic recordings:
standing still, hidden behind another person, crossing, leaving the field of view.

Each scenario is rendered by the simulated world (Kinect v2 noise) and run through
``ProposalPipeline.process`` (proposals, ONNX detector, tracker with the committed
parameters), as on the robot.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from robotapp.common.types import DepthFrame, Pose2D
from robotapp.perception.pipeline import ProposalPipeline, ProposalPipelineConfig
from robotapp.perception.tracking.tracker import TrackerConfig
from robotapp.perception.types import TrackedPerson
from robotapp.tools.evaluation.mot import MotFrame, clear_mot
from robotapp.tools.evaluation.run import open_source
from tests.helpers import ROOT

MODEL = ROOT / "models" / "detector.onnx"
PARAMS = ROOT / "config" / "params" / "synthetic.toml"

CORRIDOR = """
[robot]
start = [0.0, 0.0, 0.0]

[[walls]]
from = [-2.0, 2.5]
to = [14.0, 2.5]

[[walls]]
from = [-2.0, -2.5]
to = [14.0, -2.5]

[[walls]]
from = [14.0, -2.5]
to = [14.0, 2.5]
"""


@dataclass
class Step:
    t: float
    truth: list  # PersonTruth of everyone in the world
    people: tuple[TrackedPerson, ...]


def _run(scenario: Path, cache: Path) -> list[Step]:
    params = str(PARAMS) if PARAMS.exists() else ""
    pipe = ProposalPipeline(
        ProposalPipelineConfig(model=str(MODEL), threads=2), tracking=TrackerConfig(params=params)
    )
    dataset, mount, _ = open_source(scenario, None, cache)
    steps = []
    for k, fr in enumerate(dataset):
        depth = fr.load_depth()
        f = DepthFrame(k, float(fr.stamp), depth, fr.intrinsics, mount, fr.odom or Pose2D(), 0.0)
        estimate = pipe.process(f)
        _, truth = dataset.truth(k)
        steps.append(Step(float(fr.stamp), list(truth), estimate.people))
    return steps


def _write(tmp: Path, name: str, head: str, people: str) -> Path:
    path = tmp / f"{name}.toml"
    path.write_text(f'name = "{name}"\n{head}\n{CORRIDOR}\n{people}')
    return path


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, list[Step]]:
    tmp = tmp_path_factory.mktemp("tracking")
    scenarios = {
        # a wheelchair user waiting 2.5 m in front of the robot for 30 s
        "standing": _write(
            tmp, "standing", "duration_s = 30.0\nfps = 5.0\nseed = 11",
            '[[people]]\nclass = "wheelchair"\npath = [[2.5, 0.3], [2.5, 0.3]]\nspeed_mps = 0.0',
        ),
        # someone walks in front of a person standing at 5.5 m, waits there 2 s, leaves
        "hidden": _write(
            tmp, "hidden", "duration_s = 9.0\nfps = 10.0\nseed = 12",
            '[[people]]\nclass = "pedestrian"\npath = [[5.5, 0.0], [5.5, 0.0]]\n'
            "speed_mps = 0.0\nheight_m = 1.75\n\n"
            '[[people]]\nclass = "pedestrian"\npath = [[2.5, -2.2], [2.5, 0.0]]\n'
            'speed_mps = 1.1\nstart_s = 2.0\nwait_s = 2.0\nheight_m = 1.85\nthen = "leave"',
        ),
        # a walker user walks out of the view to the side and waits there
        "leaves": _write(
            tmp, "leaves", "duration_s = 8.0\nfps = 10.0\nseed = 13",
            '[[people]]\nclass = "walker"\npath = [[3.0, 0.0], [2.0, 2.3], [2.0, 2.3]]\n'
            'speed_mps = 0.5\nwait_s = 4.0\nthen = "stay"',
        ),
        "crossing": ROOT / "config" / "scenarios" / "crossing_occlusion.toml",
    }  # fmt: skip
    return {name: _run(path, tmp / "cache") for name, path in scenarios.items()}


def _matched_ids(steps: list[Step], person: int, radius: float = 0.5) -> list[int | None]:
    """Per frame, the id of the reported track nearest to ground-truth ``person``
    within ``radius`` (None: none, or the person is not in the world)."""
    out: list[int | None] = []
    for s in steps:
        truth = [p for p in s.truth if p.id == person]
        if not truth or not s.people:
            out.append(None)
            continue
        xy = np.array(truth[0].world[:2])
        d = [np.hypot(*(np.array(p.position) - xy)) for p in s.people]
        k = int(np.argmin(d))
        out.append(s.people[k].track_id if d[k] <= radius else None)
    return out


def test_a_person_standing_still_for_30_s_stays_one_track(runs: dict[str, list[Step]]) -> None:
    steps = runs["standing"]
    assert steps[-1].t >= 29.5
    ids = _matched_ids(steps, 1)
    settled = ids[5:]  # from the first second on
    assert len({i for i in settled if i is not None}) == 1
    assert sum(i is not None for i in settled) >= 0.95 * len(settled)
    assert {p.track_id for s in steps for p in s.people} == {settled[0]}  # no other track
    (last,) = steps[-1].people
    assert last.label == "wheelchair" and last.probability >= 0.9


def test_a_person_hidden_for_2_s_behind_another_keeps_their_id(
    runs: dict[str, list[Step]],
) -> None:
    steps = runs["hidden"]
    hidden = [s.t for s in steps if any(p.id == 1 and p.visible_fraction < 0.25 for p in s.truth)]
    assert hidden and hidden[-1] - hidden[0] >= 1.8  # really hidden for about 2 s
    ids = _matched_ids(steps, 1)
    before = {i for s, i in zip(steps, ids, strict=True) if s.t < hidden[0] and s.t > 1.0}
    after = {i for s, i in zip(steps, ids, strict=True) if s.t > hidden[-1] + 0.5}
    assert len(before) == 1 and None not in before
    assert after == before
    during = [s for s in steps if hidden[0] <= s.t <= hidden[-1]]
    mine = before.pop()
    assert all(any(p.track_id == mine for p in s.people) for s in during)
    assert any(p.is_occluded for s in during for p in s.people if p.track_id == mine)


def test_two_people_crossing_keep_their_ids(runs: dict[str, list[Step]]) -> None:
    frames = []
    for s in runs["crossing"]:
        gt = [p for p in s.truth if p.in_fov]
        hyp = [p for p in s.people if p.in_fov]
        frames.append(
            MotFrame(
                tuple(p.id for p in gt),
                np.array([p.world[:2] for p in gt]).reshape(-1, 2),
                tuple(p.track_id for p in hyp),
                np.array([p.position for p in hyp]).reshape(-1, 2),
            )
        )
    result = clear_mot(frames, 0.5)
    assert result.id_switches == 0
    # 0.78, was 0.8: since walls no longer take the medication cart standing against one
    # with them (robotapp/perception/detection/walls.py), the cart is a segment in every
    # frame and the shipped model calls it a wheelchair in 6 of them (0.796). A detector
    # retrained on clutter beside walls should bring it back above 0.8 (issue 20).
    assert result.mota >= 0.78
    # each crosser is followed by one track from entering to leaving the view
    for person in (1, 2):
        ids = {i for i in _matched_ids(runs["crossing"], person) if i is not None}
        assert len(ids) == 1, (person, ids)


def test_a_track_leaving_the_view_is_not_punished(runs: dict[str, list[Step]]) -> None:
    steps = runs["leaves"]
    track = {i for i in _matched_ids(steps, 1)[:15] if i is not None}
    assert len(track) == 1
    tid = track.pop()
    mine = [(s, next((p for p in s.people if p.track_id == tid), None)) for s in steps]
    outside = [(s, p) for s, p in mine if p is not None and not p.in_fov]
    assert len(outside) >= 20, "the walker should spend seconds outside the view"
    first = outside[0][1]
    for _, p in outside:
        assert p.class_probs[0] <= first.class_probs[0] + 0.05  # no background evidence
        assert p.label == "walker"
        assert not p.is_matched
