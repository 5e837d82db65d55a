"""The guidance state machine on its own: scripted tracks, a fake clock, a fake navigator."""

from __future__ import annotations

import ast
import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest

from robotapp.behaviors.behavior import Decision
from robotapp.behaviors.guidance import GuidanceBehavior, GuidanceConfig
from robotapp.behaviors.navigation import NavigationConfig, Navigator
from robotapp.behaviors.registry import BEHAVIORS
from robotapp.common.classes import CLASSES
from robotapp.common.geometry import relative_to
from robotapp.common.types import ZERO_VELOCITY, BaseState, Pose2D, Velocity
from robotapp.perception.types import PeopleEstimate, TrackedPerson

ROOT = Path(__file__).resolve().parents[1]
DT = 1 / 15  # the paper's frame rate


@dataclass(frozen=True)
class Estimate(PeopleEstimate):
    """A people estimate with the free distance ahead (``clearance_m``)."""

    clearance_m: float | None = None


@dataclass
class FakeStep:
    velocity: Velocity
    status: str
    remaining_m: float = 0.0


class FakeNavigator:
    """Drives at its speed limit while ``status`` is "driving" (the test sets "arrived"),
    "blocked" while the clearance is at most ``stop_m`` (like the real one)."""

    def __init__(self) -> None:
        self.goal: str | None = None
        self.speed = 0.0
        self.status = "idle"
        self.stop_m = 0.55
        self.starts: list[tuple[str, float]] = []
        self.stops = 0
        self.steps: list[tuple[float, float | None]] = []

    def start(self, goal: str, speed_limit_mps: float) -> None:
        self.goal, self.speed, self.status = goal, speed_limit_mps, "driving"
        self.starts.append((goal, speed_limit_mps))

    def step(self, base: BaseState, now: float, clearance_m: float | None) -> FakeStep:
        self.steps.append((now, clearance_m))
        if self.status == "driving" and clearance_m is not None and clearance_m <= self.stop_m:
            return FakeStep(ZERO_VELOCITY, "blocked")
        moving = self.status == "driving"
        return FakeStep(Velocity(self.speed, 0.0, 0.0) if moving else ZERO_VELOCITY, self.status)

    def stop(self) -> None:
        self.goal, self.status = None, "idle"
        self.stops += 1


def person(
    track_id: int, x: float, y: float, cls: str = "pedestrian", p: float = 0.95
) -> TrackedPerson:
    """A track at world (x, y) whose most likely class is ``cls`` with probability ``p``."""
    probs = np.full(len(CLASSES), (1.0 - p) / (len(CLASSES) - 1))
    probs[CLASSES.index(cls)] = p
    return TrackedPerson(
        track_id=track_id,
        position=(x, y),
        position_cov=np.eye(2) * 0.01,
        velocity=(0.0, 0.0),
        velocity_cov=np.eye(2) * 0.01,
        class_probs=probs,
        age_frames=10,
        is_matched=True,
        is_occluded=False,
    )


def at(track_id: int, distance: float, bearing_deg: float, **kw: object) -> TrackedPerson:
    """A track ``distance`` m from the origin at ``bearing_deg`` (0 = ahead, + = left)."""
    b = math.radians(bearing_deg)
    return person(track_id, distance * math.cos(b), distance * math.sin(b), **kw)  # type: ignore[arg-type]


People = Iterable[TrackedPerson] | Callable[[float], Iterable[TrackedPerson]]


@dataclass
class Run:
    """Feeds the behaviour estimates at 15 Hz on a fake clock and keeps what it decided."""

    config: GuidanceConfig = field(default_factory=GuidanceConfig)
    nav: FakeNavigator = field(default_factory=FakeNavigator)
    t: float = 0.0
    pose: Pose2D = field(default_factory=Pose2D)
    bumper: bool = False
    clearance: float | None = None
    base_stamp: float | None = None  # None: a fresh reading every update
    with_base: bool = True
    decisions: list[tuple[float, Decision]] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.behavior = GuidanceBehavior(self.config, self.nav)

    async def step(self, people: Iterable[TrackedPerson] = ()) -> Decision:
        self.t = round(self.t + DT, 9)
        estimate = Estimate(
            seq=len(self.decisions),
            stamp=self.t,
            odom=self.pose,
            people=tuple(people),
            clearance_m=self.clearance,
        )
        stamp = self.t if self.base_stamp is None else self.base_stamp
        base = BaseState(stamp=stamp, pose=self.pose, velocity=ZERO_VELOCITY, bumper=self.bumper)
        decision = await self.behavior.update(estimate, base if self.with_base else None, self.t)
        assert isinstance(decision, Decision)
        assert decision.velocity is not None  # the governor streams what we ask: never silent
        self.decisions.append((self.t, decision))
        return decision

    async def run(self, seconds: float, people: People = ()) -> Decision:
        """Steps for ``seconds``; ``people`` is a fixed list or a function of the time."""
        end = self.t + seconds - 1e-9
        decision = None
        while self.t < end:
            now = self.t + DT
            decision = await self.step(people(now) if callable(people) else people)
        assert decision is not None
        return decision

    async def until(self, state: str, people: People = (), limit_s: float = 60.0) -> Decision:
        end = self.t + limit_s
        while self.t < end:
            now = self.t + DT
            decision = await self.step(people(now) if callable(people) else people)
            if decision.state == state:
                return decision
        raise AssertionError(f"not {state!r} within {limit_s} s (now {self.state})")

    @property
    def state(self) -> str:
        return self.behavior.state

    def events(self, kind: str | None = None) -> list[tuple[float, str, dict[str, object]]]:
        return [
            (t, k, f) for t, d in self.decisions for k, f in d.events if kind is None or k == kind
        ]

    def said(self) -> list[tuple[float, str]]:
        return [(t, text) for t, d in self.decisions for text in d.say]

    def states(self) -> list[str]:
        return [f"{f['from']}->{f['to']}" for _, _, f in self.events("state")]


WAITING = ("waiting", "observing", "deciding")
VISITOR = [at(7, 2.0, 0.0)]  # a confident pedestrian 2 m straight ahead


async def decided(run: Run, people: People = VISITOR) -> dict[str, object]:
    await run.until("announcing", people, limit_s=30)
    return run.events("decision")[-1][2]


async def guided(run: Run, people: People = VISITOR) -> None:
    """Decides the visitor and waits for the announcement: the robot is guiding."""
    await decided(run, people)
    await run.until("guiding", people)


# -- geometry ------------------------------------------------------------------------


def test_relative_to_the_robot_pose() -> None:
    d, b = relative_to(Pose2D(1.0, 1.0, math.pi / 2), (1.0, 3.0))
    assert d == pytest.approx(2.0) and b == pytest.approx(0.0, abs=1e-9)
    d, b = relative_to(Pose2D(0.0, 0.0, 0.0), (1.0, 1.0))
    assert d == pytest.approx(math.sqrt(2)) and b == pytest.approx(45.0)


# -- the decision's guards -----------------------------------------------------------


async def test_decides_only_after_wait_s_in_the_area() -> None:
    run = Run()
    first = await run.step(VISITOR)
    assert first.state == "observing"
    assert first.events == (
        ("state", {"from": "waiting", "to": "observing"}),
        ("candidate", {"track_id": 7, "class": "pedestrian", "probability": 0.95}),
    )
    start = run.t
    await run.run(4.0 - 2 * DT, VISITOR)
    assert run.events("decision") == [] and run.state == "observing"
    decision = await decided(run)
    t_decision = run.events("decision")[0][0]
    assert 4.0 <= t_decision - start < 4.0 + 1.5 * DT
    assert decision == {
        "track_id": 7,
        "class": "pedestrian",
        "probability": 0.95,
        "goal": "stairs",
        "speed_mps": 0.6,
        "waited_s": pytest.approx(t_decision - start, abs=1e-3),
    }
    assert run.states() == [
        "waiting->observing",
        "observing->deciding",
        "deciding->announcing",
    ]
    assert run.said()[-1] == (t_decision, "Please follow me to the stairs.")
    # nothing moves before the announcement is over
    assert all(d.velocity == ZERO_VELOCITY for _, d in run.decisions)
    assert run.nav.starts == []


async def test_no_decision_below_the_confidence() -> None:
    run = Run()
    unsure = [at(3, 2.0, 5.0, cls="walker", p=0.85)]
    await run.run(10.0, unsure)
    assert run.state == "deciding"  # waited long enough, the class is not sure yet
    assert run.events("decision") == []
    sure = [at(3, 2.0, 5.0, cls="walker", p=0.92)]
    decision = await decided(run, sure)
    assert decision["class"] == "walker" and decision["goal"] == "elevator"
    assert decision["waited_s"] == pytest.approx(10.0, abs=1e-3)  # first seen at DT


async def test_background_is_never_decided() -> None:
    run = Run()
    await run.run(8.0, [at(3, 2.0, 0.0, cls="background", p=0.99)])
    assert run.state == "deciding" and run.events("decision") == []


@pytest.mark.parametrize(
    ("where", "inside"),
    [
        ((2.9, 0.0), True),
        ((3.1, 0.0), False),  # too far
        ((2.0, 19.0), True),
        ((2.0, -19.0), True),
        ((2.0, 21.0), False),  # off the axis, left
        ((2.0, -21.0), False),  # off the axis, right
        ((2.0, 180.0), False),  # behind
    ],
)
async def test_the_area_of_interest(where: tuple[float, float], inside: bool) -> None:
    run = Run()
    decision = await run.step([at(1, *where)])
    assert (decision.state == "observing") is inside
    assert bool(run.events("candidate")) is inside


async def test_the_area_follows_the_robot_pose_and_odometry_without_a_base() -> None:
    turned = Pose2D(5.0, -1.0, math.pi / 2)  # at (5, -1) facing +y
    for with_base in (True, False):
        run = Run(pose=turned, with_base=with_base)
        assert (await run.step([person(1, 5.0, -1.0 + 2.5)])).state == "observing"
        run = Run(pose=turned, with_base=with_base)
        assert (await run.step([person(1, 7.5, -1.0)])).state == "waiting"  # to its right


async def test_the_nearest_in_the_area_is_the_candidate() -> None:
    run = Run()
    await run.step([at(1, 2.8, 10.0), at(2, 1.5, -5.0), at(3, 1.0, 60.0)])
    assert run.events("candidate")[0][2]["track_id"] == 2


async def test_leaving_the_area_resets_the_timer() -> None:
    run = Run()
    await run.run(3.0, VISITOR)
    left = await run.step([at(7, 2.0, 30.0)])  # steps aside before the decision
    assert left.state == "waiting"
    assert ("state", {"from": "observing", "to": "waiting"}) in left.events
    await run.run(1.0, [at(7, 2.0, 30.0)])
    back = await run.step(VISITOR)
    assert back.state == "observing" and back.events[-1][0] == "candidate"
    back_at = run.t
    await run.run(4.0 - 2 * DT, VISITOR)
    assert run.events("decision") == []  # a new timer: 3 s before do not count
    await decided(run)
    assert run.events("decision")[0][0] - back_at == pytest.approx(4.0, abs=1.5 * DT)


async def test_disappearing_resets_the_timer() -> None:
    run = Run()
    await run.run(3.5, VISITOR)
    gone = await run.step([])
    assert gone.state == "waiting"
    await run.run(1.0, VISITOR)  # seen again (a new observation)
    assert [f["track_id"] for _, _, f in run.events("candidate")] == [7, 7]
    assert run.events("decision") == []


async def test_losing_the_candidate_observes_whoever_is_now_in_the_area() -> None:
    run = Run()
    other = at(8, 2.5, -10.0, cls="crutches", p=0.97)
    await run.run(5.0, [at(7, 2.0, 0.0, p=0.6), other])  # unsure: waits in deciding
    assert run.state == "deciding"
    switched = await run.step([other])  # the candidate is gone; the other one stays
    assert switched.state == "observing"
    assert switched.events[-1] == (
        "candidate",
        {"track_id": 8, "class": "crutches", "probability": 0.97},
    )
    switched_at = run.t
    decision = await decided(run, [other])
    assert decision["track_id"] == 8 and decision["goal"] == "elevator"
    assert decision["waited_s"] == pytest.approx(4.0, abs=1.5 * DT)
    assert run.events("decision")[0][0] - switched_at == pytest.approx(4.0, abs=1.5 * DT)
    # while observing, the same happens without leaving the state
    run = Run()
    await run.run(2.0, [at(1, 1.5, 0.0), at(2, 2.5, 0.0)])
    step = await run.step([at(2, 2.5, 0.0)])
    assert step.state == "observing"
    assert [k for k, _ in step.events] == ["candidate"]


# -- goals and speeds --------------------------------------------------------------


@pytest.mark.parametrize(
    ("cls", "goal", "speed"),
    [
        ("pedestrian", "stairs", 0.6),
        ("wheelchair", "elevator", 0.5),
        ("push_wheelchair", "elevator", 0.5),
        ("crutches", "elevator", 0.3),
        ("walker", "elevator", 0.3),
    ],
)
async def test_each_class_gets_its_goal_and_speed_limit(cls: str, goal: str, speed: float) -> None:
    run = Run()
    visitor = [at(4, 2.2, 3.0, cls=cls, p=0.93)]
    decision = await decided(run, visitor)
    assert (decision["class"], decision["goal"], decision["speed_mps"]) == (cls, goal, speed)
    assert run.said()[-1][1] == f"Please follow me to the {goal}."
    announced_at = run.t
    driving = await run.until("guiding", visitor)
    assert run.t - announced_at == pytest.approx(3.0, abs=1.5 * DT)  # announce_s
    assert run.nav.starts == [(goal, speed)]
    assert driving.velocity == ZERO_VELOCITY  # started; the first step comes next
    moving = await run.step(visitor)
    assert moving.velocity == Velocity(speed, 0.0, 0.0)  # the navigator's velocity


async def test_goal_and_speed_tables_are_options() -> None:
    config = GuidanceConfig(goal_crutches="stairs", speed_crutches_mps=0.2)
    assert config.goals["crutches"] == "stairs" and config.speed_mps["crutches"] == 0.2
    run = Run(config=config)
    await guided(run, [at(4, 2.0, 0.0, cls="crutches")])
    assert run.nav.starts == [("stairs", 0.2)]


# -- the whole run, twice ------------------------------------------------------------


async def test_two_visitors_one_after_the_other() -> None:
    run = Run()
    await guided(run)
    await run.run(2.0)  # the visitor follows behind (out of view)
    run.nav.status = "arrived"
    at_goal = await run.step()
    assert at_goal.state == "arrived"
    assert ("arrived", {"goal": "stairs"}) in at_goal.events
    assert at_goal.say == ("Here are the stairs. Please go up to the first floor.",)
    assert at_goal.velocity == ZERO_VELOCITY
    arrived_at = run.t
    await run.until("returning")
    assert run.t - arrived_at == pytest.approx(5.0, abs=1.5 * DT)  # arrived_wait_s
    assert run.nav.starts[-1] == ("home", 0.6)
    assert (await run.step()).velocity == Velocity(0.6, 0.0, 0.0)
    run.nav.status = "arrived"
    home = await run.step()
    assert home.state == "waiting" and ("home", {}) in home.events
    second = [at(9, 1.8, -8.0, cls="wheelchair", p=0.96)]
    decision = await decided(run, second)
    assert decision["track_id"] == 9 and decision["goal"] == "elevator"
    kinds = [k for _, k, _ in run.events() if k != "state"]
    assert kinds == ["candidate", "decision", "arrived", "home", "candidate", "decision"]
    assert run.states() == [
        "waiting->observing",
        "observing->deciding",
        "deciding->announcing",
        "announcing->guiding",
        "guiding->arrived",
        "arrived->returning",
        "returning->waiting",
        "waiting->observing",
        "observing->deciding",
        "deciding->announcing",
    ]
    # velocity: the navigator's while driving, zero in every other state
    for _, d in run.decisions:
        if d.state not in ("guiding", "returning"):
            assert d.velocity == ZERO_VELOCITY, d.state


async def test_the_decided_visitor_may_leave_the_area() -> None:
    run = Run()
    await decided(run)
    await run.until("guiding", [])  # they follow: nobody in the area any more
    assert run.nav.starts == [("stairs", 0.6)]


# -- blocked -------------------------------------------------------------------------


async def test_blocked_by_an_obstacle_says_excuse_me_once() -> None:
    run = Run()
    await guided(run)
    await run.step()
    run.clearance = 0.3  # someone stands in the way
    blocked = await run.step()
    assert blocked.state == "blocked" and blocked.velocity == ZERO_VELOCITY
    assert blocked.say == ("Excuse me, please let me pass.",)
    assert run.nav.steps[-1][1] == 0.3  # the navigator sees the clearance
    await run.run(5.0)
    assert run.state == "blocked"
    # meanwhile the navigator is stepped with no clearance: it holds still
    assert {c for _, c in run.nav.steps[-70:]} == {0.0}
    run.clearance = 2.0
    clear_at = run.t + DT
    resumed = await run.until("guiding")
    assert run.t - clear_at == pytest.approx(1.0, abs=1.5 * DT)  # resume_after_s
    assert resumed.velocity == ZERO_VELOCITY  # the next step drives
    assert run.nav.starts == [("stairs", 0.6)]  # not restarted: it keeps its goal
    assert (await run.step()).velocity == Velocity(0.6, 0.0, 0.0)
    excuses = [s for _, s in run.said() if s.startswith("Excuse me")]
    assert excuses == ["Excuse me, please let me pass."]
    assert run.states()[-2:] == ["guiding->blocked", "blocked->guiding"]
    blocked_decisions = [d for _, d in run.decisions if d.state == "blocked"]
    assert blocked_decisions and all(d.velocity == ZERO_VELOCITY for d in blocked_decisions)


async def test_blocked_by_the_bumper_and_a_short_clearance_does_not_resume() -> None:
    run = Run()
    await guided(run)
    run.bumper = True
    assert (await run.step()).state == "blocked"
    await run.run(3.0)
    run.bumper = False
    await run.run(0.5)
    run.clearance = 0.2  # clear of the bumper, but something is ahead now
    await run.run(3.0)
    assert run.state == "blocked"
    run.clearance = None
    await run.until("guiding", limit_s=2.0)
    assert len([s for _, s in run.said() if s.startswith("Excuse me")]) == 1


async def test_the_navigator_reporting_blocked_blocks_too() -> None:
    run = Run()
    await guided(run)
    await run.step()
    run.clearance = 0.52  # above obstacle_m, but the navigator holds the robot
    assert (await run.step()).state == "blocked"
    run.clearance = 0.7  # below clear_m: not clear yet
    await run.run(3.0)
    assert run.state == "blocked"
    run.clearance = 0.9
    await run.until("guiding", limit_s=1.5)
    assert (await run.step()).velocity == Velocity(0.6, 0.0, 0.0)


async def test_blocked_at_the_goal_has_arrived() -> None:
    run = Run()
    await guided(run)
    run.bumper = True  # the visitor stepped ahead and touches the robot at the goal
    assert (await run.step()).state == "blocked"
    run.nav.status = "arrived"
    at_goal = await run.step()
    assert at_goal.state == "arrived" and ("arrived", {"goal": "stairs"}) in at_goal.events


def test_clear_m_is_at_least_obstacle_m() -> None:
    with pytest.raises(ValueError, match=r"^clear_m = 0\.3 must be at least obstacle_m = 0\.5"):
        GuidanceConfig(clear_m=0.3)


async def test_blocked_on_the_way_home_returns_to_returning() -> None:
    run = Run()
    await guided(run)
    run.nav.status = "arrived"
    await run.until("returning")
    run.clearance = 0.1
    assert (await run.step()).state == "blocked"
    run.clearance = 3.0
    await run.until("returning", limit_s=2.0)
    assert run.nav.starts == [("stairs", 0.6), ("home", 0.6)]
    run.nav.status = "arrived"
    assert (await run.step()).events[-1] == ("home", {})


# -- fault ---------------------------------------------------------------------------


async def test_a_base_that_stops_answering_is_a_fault_until_it_answers_again() -> None:
    run = Run()
    await guided(run)
    await run.step()
    run.base_stamp = run.t  # the base's readings stop here
    await run.run(0.9)
    assert run.state == "guiding"  # within base_timeout_s
    faulted = await run.until("fault", limit_s=0.5)
    assert faulted.velocity == ZERO_VELOCITY
    assert faulted.say == ("Sorry, I have a technical problem and have to stop.",)
    assert run.nav.stops >= 1 and run.nav.goal is None
    assert run.behavior.fault_reason == "base_stale"
    await run.run(5.0, VISITOR)
    assert run.state == "fault"  # a clear state; nobody is observed meanwhile
    run.base_stamp = None
    back = await run.step(VISITOR)
    assert back.state == "returning" and run.nav.starts[-1] == ("home", 0.6)
    assert run.states()[-2:] == ["guiding->fault", "fault->returning"]
    run.nav.status = "arrived"
    assert (await run.step()).state == "waiting"
    assert all(d.velocity == ZERO_VELOCITY for _, d in run.decisions if d.state == "fault")


async def test_a_reported_fault_stops_any_state() -> None:
    run = Run()
    await run.run(1.0, VISITOR)
    run.behavior.set_fault("driver_error")
    faulted = await run.step(VISITOR)
    assert faulted.state == "fault" and faulted.velocity == ZERO_VELOCITY
    assert ("state", {"from": "observing", "to": "fault"}) in faulted.events
    await run.run(2.0, VISITOR)
    run.behavior.set_fault(None)
    assert (await run.step(VISITOR)).state == "returning"
    run.nav.status = "arrived"
    home = await run.step(VISITOR)
    assert home.state == "waiting" and ("home", {}) in home.events


# -- prompts -------------------------------------------------------------------------


async def test_prompt_someone_close_but_outside_the_area() -> None:
    run = Run()
    beside = [at(5, 1.5, 40.0)]  # close, but off the camera axis
    await run.run(10.0 - DT, beside)  # first seen at DT: 10 s - 2 DT so far
    assert run.said() == []
    await run.run(2 * DT, beside)
    assert run.said() == [
        (pytest.approx(DT + 10.0, abs=0.6 * DT), GuidanceConfig().say_step_in_front)
    ]
    assert GuidanceConfig().say_step_in_front == (
        "Please step in front of me, about two metres away, so that I can see you."
    )
    assert run.state == "waiting" and run.events("candidate") == []
    await run.run(14.8, beside)
    assert len(run.said()) == 1  # not repeated within prompt_repeat_s
    await run.run(0.2, beside)
    assert len(run.said()) == 2
    # who steps in is observed (and no more prompted meanwhile)
    await run.step([at(5, 2.0, 0.0)])
    assert run.state == "observing" and len(run.said()) == 2


async def test_no_prompt_for_someone_far_away_before_prompt_after_s() -> None:
    run = Run()
    await run.run(19.9, [at(5, 5.0, 10.0)])  # around, but not close
    assert run.said() == []
    await run.run(0.2, [at(5, 5.0, 10.0)])
    assert len(run.said()) == 1  # nobody decided within prompt_after_s


async def test_prompt_when_nobody_is_decided_in_time() -> None:
    run = Run()
    unsure = [at(3, 2.0, 0.0, p=0.5)]
    await run.run(20.0 - DT, unsure)  # first seen at DT: 20 s - 2 DT so far
    assert run.said() == [] and run.state == "deciding"
    await run.run(2 * DT, unsure)
    ((first, text),) = run.said()
    assert first == pytest.approx(DT + 20.0, abs=0.6 * DT)
    assert text == GuidanceConfig().say_step_in_front
    await run.run(first + 15.0 - DT - run.t, unsure)
    assert len(run.said()) == 1
    await run.run(2 * DT, unsure)
    assert len(run.said()) == 2  # again after prompt_repeat_s
    # nobody around resets the wait
    await run.run(1.0)
    await run.run(19.0, unsure)
    assert len(run.said()) == 2


async def test_empty_texts_are_silent() -> None:
    config = GuidanceConfig(say_announce_stairs="", say_step_in_front="")
    run = Run(config=config)
    await run.run(25.0, [at(5, 1.5, 40.0)])
    await decided(run)
    assert run.said() == []


# -- wiring --------------------------------------------------------------------------


def test_registered_as_kind_guidance_with_its_options(tmp_path: Path) -> None:
    from robotapp.runtime.config import ConfigError, config_from_dict, render_config

    entry = BEHAVIORS["guidance"]
    assert entry.config is GuidanceConfig
    navigation = NavigationConfig()
    built = entry.build(GuidanceConfig(), navigation)
    assert isinstance(built, GuidanceBehavior)
    assert isinstance(built.machine.nav, Navigator) and built.machine.nav.config is navigation
    data = {"guidance": {"kind": "guidance", "speed_walker_mps": 0.25, "wait_s": 3}}
    config = config_from_dict(data, tmp_path / "robot.toml")
    assert config.guidance.kind == "guidance"
    assert config.guidance.options.speed_mps["walker"] == 0.25
    assert config.guidance.options.wait_s == 3.0
    assert 'goal_walker = "elevator"' in render_config(config)
    bad = {"guidance": {"kind": "guidance", "clear_m": 0.2}}
    with pytest.raises(ConfigError, match=r"\[guidance\] clear_m = 0\.2 must be at least"):
        config_from_dict(bad, tmp_path / "robot.toml")


async def test_every_kind_builds_an_async_behavior() -> None:
    from robotapp.behaviors.behavior import Behavior

    for kind, entry in BEHAVIORS.items():
        behavior = entry.build(entry.config(), NavigationConfig())
        assert isinstance(behavior, Behavior), kind
        behavior.set_fault(None)  # every behaviour takes the app's fault report
        decision = await behavior.update(Estimate(seq=0, stamp=0.0, odom=Pose2D()), None, 0.0)
        assert isinstance(decision, Decision) and decision.velocity is not None, kind


def test_the_navigator_is_built_only_when_needed() -> None:
    behavior = GuidanceBehavior(GuidanceConfig())  # behaviors/navigation.py may not exist yet
    assert behavior.config.area_distance_m == 3.0


def test_now_is_the_only_time_source() -> None:
    for path in sorted((ROOT / "behaviors" / "guidance").glob("*.py")):
        tree = ast.parse(path.read_text())
        imported = {
            alias.name
            for node in ast.walk(tree)
            if isinstance(node, ast.Import | ast.ImportFrom)
            for alias in node.names
        } | {node.module for node in ast.walk(tree) if isinstance(node, ast.ImportFrom)}
        assert not imported & {"time", "datetime", "asyncio"}, path


async def test_a_whole_guidance_with_the_real_navigator() -> None:
    from robotapp.behaviors import navigation

    nav = navigation.Navigator(navigation.NavigationConfig())
    run = Run(nav=nav)  # type: ignore[arg-type]
    for kind in ("walker", "pedestrian"):
        visitor = [person(1, 1.5, 0.0, cls=kind, p=0.97)]
        start = len(run.decisions)
        for _ in range(int(90 / DT)):
            # the visitor stands 1.5 m ahead of home, then follows (out of view)
            decision = await run.step(visitor if run.state in WAITING else [])
            v = decision.velocity
            assert v is not None
            p = run.pose  # the base does what it is asked (body frame)
            c, s = math.cos(p.yaw), math.sin(p.yaw)
            run.pose = Pose2D(
                p.x + (c * v.vx - s * v.vy) * DT,
                p.y + (s * v.vx + c * v.vy) * DT,
                p.yaw + v.omega * DT,
            )
            if decision.events and decision.events[-1][0] == "home":
                break
        kinds = [k for t, d in run.decisions[start:] for k, _ in d.events if k != "state"]
        assert kinds == ["candidate", "decision", "arrived", "home"], kinds
        goal = "elevator" if kind == "walker" else "stairs"
        assert run.events("arrived")[-1][2] == {"goal": goal}
        assert math.hypot(run.pose.x, run.pose.y) < 0.2  # back home
        speeds = [d.velocity.vx for _, d in run.decisions[start:] if d.state == "guiding"]
        assert 0.0 < max(speeds) <= (0.3 if kind == "walker" else 0.6) + 1e-9
