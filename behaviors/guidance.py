"""``[guidance] kind = "guidance"``: the person guidance state machine.

The paper's scenario (seed, "Person Guidance Scenario"): the robot waits at its
home pose, observes an area of interest 3 m in front of it within +-20 degrees of
its heading, and once a person has stood there for 4 s and one class is more than
90 % likely, it asks the visitor to follow and drives to the stairs (pedestrians)
or to the elevator (any mobility aid) at a speed that suits the class, says how to
go on, and returns home for the next visitor.

:class:`GuidanceMachine` is a python-statemachine ``StateMachine`` whose only
event is ``tick`` (one new perception estimate); its guarded transitions are the
rules, and its entry actions are ``async`` callbacks (``on_enter_guiding`` starts
the navigator, ``on_enter_announcing`` makes the decision, ...), so the machine
runs on the async engine and :meth:`GuidanceBehavior.update` is ``async``: the app
awaits its :class:`~behaviors.behavior.Decision`. The ``now`` argument of
``update`` is the only time source (the virtual clock in simulation).

States, transitions, rules, options and events: docs/guidance.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Protocol

from statemachine import State, StateMachine

from behaviors.behavior import Decision
from robotapp.common.classes import CLASSES
from robotapp.common.geometry import relative_to
from robotapp.common.options import option
from robotapp.common.types import ZERO_VELOCITY, BaseState, Velocity
from robotapp.perception.types import PeopleEstimate, TrackedPerson

#: The classes a visitor can be decided as (everything but background).
PERSON_CLASSES: tuple[str, ...] = tuple(c for c in CLASSES if c != "background")
GOALS: tuple[str, ...] = ("stairs", "elevator")
#: States in which nobody has been decided yet (the robot stands at home).
WAITING_STATES = frozenset({"waiting", "observing", "deciding"})
#: States in which the navigator drives.
DRIVING_STATES = frozenset({"guiding", "returning"})


def _goal(default: str, cls: str) -> Any:
    return option(default, f"where a visitor decided as {cls} is guided", choices=GOALS)


def _speed(default: float, cls: str) -> Any:
    return option(
        default,
        f"speed limit (m/s) while guiding a visitor decided as {cls}",
        min=0.0,
        min_exclusive=True,
        max=1.5,
    )


@dataclass
class GuidanceConfig:
    """``[guidance]`` options of kind ``"guidance"``."""

    # -- the area of interest and the decision ---------------------------------
    area_distance_m: float = option(
        3.0,
        "area of interest: a person at most this far from the robot (m) ...",
        min=0.0,
        min_exclusive=True,
        max=10.0,
    )
    area_half_angle_deg: float = option(
        20.0,
        "... and within +- this angle (degrees) of the camera axis (the robot's heading)",
        min=0.0,
        min_exclusive=True,
        max=90.0,
    )
    wait_s: float = option(
        4.0, "a candidate must stay in the area this long (s) before it is decided", min=0.0
    )
    confidence: float = option(
        0.9,
        "... and its most likely class must be at least this probable (0..1)",
        min=0.0,
        max=1.0,
    )
    goal_pedestrian: str = _goal("stairs", "pedestrian")
    goal_wheelchair: str = _goal("elevator", "wheelchair")
    goal_push_wheelchair: str = _goal("elevator", "push_wheelchair")
    goal_crutches: str = _goal("elevator", "crutches")
    goal_walker: str = _goal("elevator", "walker")
    speed_pedestrian_mps: float = _speed(0.6, "pedestrian")
    speed_wheelchair_mps: float = _speed(0.5, "wheelchair")
    speed_push_wheelchair_mps: float = _speed(0.5, "push_wheelchair")
    speed_crutches_mps: float = _speed(0.3, "crutches")
    speed_walker_mps: float = _speed(0.3, "walker")
    return_speed_mps: float = option(
        0.6, "speed limit (m/s) driving home alone", min=0.0, min_exclusive=True, max=1.5
    )
    # -- timing of the guidance -------------------------------------------------
    announce_s: float = option(
        3.0, "after the announcement, wait this long (s) before driving off", min=0.0
    )
    arrived_wait_s: float = option(
        5.0, "at the goal, wait this long (s) after the arrival text before returning", min=0.0
    )
    # -- blocked and fault -------------------------------------------------------
    obstacle_m: float = option(
        0.5,
        "driving: blocked when the free distance ahead (clearance_m, from the base's centre) "
        "is below this (m), on bumper contact, or when the navigator reports blocked",
        min=0.0,
        max=5.0,
    )
    clear_m: float = option(
        0.8,
        "blocked: the way is clear again with no bumper contact and at least this free "
        "distance ahead (m; >= obstacle_m, and above where the navigator holds the robot)",
        min=0.0,
        max=5.0,
    )
    resume_after_s: float = option(
        1.0, "blocked: drive on once the way has been clear this long (s)", min=0.0
    )
    excuse_repeat_s: float = option(
        10.0, "say 'excuse me' on being blocked, at most once in this long (s)", min=0.0
    )
    base_timeout_s: float = option(
        1.0,
        "fault while the base's latest reading is older than this (s): its driver stopped "
        "answering",
        min=0.0,
        min_exclusive=True,
    )
    # -- prompts -----------------------------------------------------------------
    prompt_after_s: float = option(
        20.0,
        "someone around this long (s) and nobody decided: prompt to step in front of the "
        "robot; someone within near_m but outside the area for half as long: the same",
        min=0.0,
        min_exclusive=True,
    )
    near_m: float = option(
        2.5, "a person this close (m) but outside the area is prompted to step in", min=0.0
    )
    prompt_repeat_s: float = option(
        15.0, "the step-in-front prompt is not repeated more often than this (s)", min=0.0
    )
    # -- speech ------------------------------------------------------------------
    language: str = option(
        "en", "language of the say_* texts (an IETF tag such as 'en' or 'de'; the voice)"
    )
    say_announce_stairs: str = option(
        "Please follow me to the stairs.", "said on deciding to guide to the stairs"
    )
    say_announce_elevator: str = option(
        "Please follow me to the elevator.", "said on deciding to guide to the elevator"
    )
    say_arrived_stairs: str = option(
        "Here are the stairs. Please go up to the first floor.", "said on arriving at the stairs"
    )
    say_arrived_elevator: str = option(
        "Here is the elevator. Please take it to the first floor.",
        "said on arriving at the elevator",
    )
    say_excuse_me: str = option(
        "Excuse me, please let me pass.", "said on being blocked (obstacle or bumper)"
    )
    say_step_in_front: str = option(
        "Please step in front of me, about two metres away, so that I can see you.",
        "the prompt to step into the area of interest",
    )
    say_fault: str = option(
        "Sorry, I have a technical problem and have to stop.", "said on a driver fault"
    )

    def __post_init__(self) -> None:
        # the message starts with the option's name (robotapp.runtime.config says where)
        if self.clear_m < self.obstacle_m:
            raise ValueError(
                f"clear_m = {self.clear_m!r} must be at least obstacle_m = {self.obstacle_m!r}"
            )

    @property
    def goals(self) -> dict[str, str]:
        """class -> "stairs" or "elevator" (the goal_* options)."""
        return {c: getattr(self, f"goal_{c}") for c in PERSON_CLASSES}

    @property
    def speed_mps(self) -> dict[str, float]:
        """class -> speed limit in m/s (the speed_*_mps options)."""
        return {c: getattr(self, f"speed_{c}_mps") for c in PERSON_CLASSES}


# -- the navigator's interface (behaviors/navigation.py) ----------------------------


class NavStepLike(Protocol):
    velocity: Velocity
    status: str  # "driving" | "arrived" | "blocked" | "idle"
    remaining_m: float


class NavigatorLike(Protocol):
    goal: str | None

    def start(self, goal: str, speed_limit_mps: float) -> None: ...

    def step(self, base: BaseState, now: float, clearance_m: float | None) -> NavStepLike: ...

    def stop(self) -> None: ...


def _default_navigator() -> NavigatorLike:
    from behaviors.navigation import NavigationConfig, Navigator

    return Navigator(NavigationConfig())


# -- what one estimate shows ----------------------------------------------------------


@dataclass(frozen=True)
class View:
    """One update's inputs as the machine's guards read them."""

    now: float
    base: BaseState  # the base's state, or one made from the estimate's odometry
    base_reported: bool  # base was given (not made from the odometry)
    clearance_m: float | None
    people: dict[int, TrackedPerson]
    distance: dict[int, float]  # track id -> distance from the robot (m)
    in_area: tuple[int, ...]  # ids of the tracks in the area of interest, nearest first

    @classmethod
    def of(
        cls,
        estimate: PeopleEstimate,
        base: BaseState | None,
        now: float,
        config: GuidanceConfig,
    ) -> View:
        state = base or BaseState(stamp=now, pose=estimate.odom, velocity=ZERO_VELOCITY)
        people = {p.track_id: p for p in estimate.people}
        distance: dict[int, float] = {}
        area: list[tuple[float, int]] = []
        for tid, person in people.items():
            d, bearing = relative_to(state.pose, person.position)
            distance[tid] = d
            if d <= config.area_distance_m and abs(bearing) <= config.area_half_angle_deg:
                area.append((d, tid))
        return cls(
            now=now,
            base=state,
            base_reported=base is not None,
            clearance_m=getattr(estimate, "clearance_m", None),
            people=people,
            distance=distance,
            in_area=tuple(tid for _, tid in sorted(area)),
        )


# -- the state machine --------------------------------------------------------------


class GuidanceMachine(StateMachine):
    """The guidance states; ``tick`` = one estimate, taken by the first transition of the
    current state whose guards hold (in the order written here)."""

    allow_event_without_transition = True  # a tick that changes nothing is normal

    waiting = State("waiting", initial=True)
    observing = State("observing")
    deciding = State("deciding")
    announcing = State("announcing")
    guiding = State("guiding")
    blocked = State("blocked")
    arrived = State("arrived")
    returning = State("returning")
    fault = State("fault")

    tick = (
        fault.from_(
            waiting,
            observing,
            deciding,
            announcing,
            guiding,
            blocked,
            arrived,
            returning,
            cond="is_faulted",
        )
        | fault.to(returning, unless="is_faulted")
        | waiting.to(observing, cond="someone_in_area")
        | observing.to(waiting, cond="candidate_lost", unless="someone_in_area")
        | observing.to.itself(cond="candidate_lost", internal=True, on="observe_nearest")
        | observing.to(deciding, cond="waited_long_enough")
        | deciding.to(waiting, cond="candidate_lost", unless="someone_in_area")
        | deciding.to(observing, cond="candidate_lost")
        | deciding.to(announcing, cond="class_confident")
        | announcing.to(guiding, cond="announcement_done")
        | guiding.to(arrived, cond="nav_arrived")
        | guiding.to(blocked, cond="obstructed")
        | returning.to(waiting, cond="nav_arrived")
        | returning.to(blocked, cond="obstructed")
        | blocked.to(arrived, cond=["nav_arrived", "was_guiding"])
        | blocked.to(waiting, cond="nav_arrived", unless="was_guiding")
        | blocked.to(guiding, cond=["clear_long_enough", "was_guiding"])
        | blocked.to(returning, cond="clear_long_enough", unless="was_guiding")
        | arrived.to(returning, cond="arrival_done")
    )

    def __init__(self, config: GuidanceConfig, navigator: NavigatorLike) -> None:
        self.config = config
        self.nav = navigator
        self.view: View | None = None  # set before every tick
        self.nav_step: NavStepLike | None = None  # this update's navigator step, if driving
        self.fault_reason: str | None = None  # set before every tick
        self.out_events: list[tuple[str, dict[str, Any]]] = []
        self.out_say: list[str] = []
        self.candidate: int | None = None
        self.candidate_since = 0.0
        self.goal: str | None = None
        self.speed = 0.0
        self.announced_at = 0.0
        self.arrived_at = 0.0
        self.clear_since: float | None = None
        self.last_excuse = -math.inf
        self.resume_to = "guiding"
        super().__init__()

    @property
    def state_id(self) -> str:
        """The current state's name ("" before the first tick activates the machine)."""
        value = self.current_state_value
        return "" if value is None else str(value)

    def _view(self) -> View:
        assert self.view is not None, "tick before a view was set"
        return self.view

    def _say(self, text: str) -> None:
        if text:
            self.out_say.append(text)

    # -- guards ------------------------------------------------------------------
    def is_faulted(self) -> bool:
        return self.fault_reason is not None

    def someone_in_area(self) -> bool:
        return bool(self._view().in_area)

    def candidate_lost(self) -> bool:
        return self.candidate not in self._view().in_area

    def waited_long_enough(self) -> bool:
        return self._view().now - self.candidate_since >= self.config.wait_s

    def class_confident(self) -> bool:
        person = self._view().people[self.candidate]  # type: ignore[index]
        return person.label in self.config.goals and person.probability >= self.config.confidence

    def announcement_done(self) -> bool:
        return self._view().now - self.announced_at >= self.config.announce_s

    def nav_arrived(self) -> bool:
        return self.nav_step is not None and self.nav_step.status == "arrived"

    def obstructed(self) -> bool:
        """Driving: bumper contact, an obstacle ahead, or the navigator holding the robot."""
        view = self._view()
        if view.base.bumper:
            return True
        if view.clearance_m is not None and view.clearance_m < self.config.obstacle_m:
            return True
        return self.nav_step is not None and self.nav_step.status == "blocked"

    def way_clear(self) -> bool:
        """Blocked: no bumper contact and at least ``clear_m`` free ahead."""
        view = self._view()
        clearance = view.clearance_m
        return not view.base.bumper and (clearance is None or clearance >= self.config.clear_m)

    def clear_long_enough(self) -> bool:
        since = self.clear_since
        return since is not None and self._view().now - since >= self.config.resume_after_s

    def was_guiding(self) -> bool:
        return self.resume_to == "guiding"

    def arrival_done(self) -> bool:
        return self._view().now - self.arrived_at >= self.config.arrived_wait_s

    # -- actions (async: the machine runs on python-statemachine's async engine) -----
    async def on_transition(self, source: State, target: State) -> None:
        if source.id != target.id:
            self.out_events.append(("state", {"from": source.id, "to": target.id}))

    async def on_enter_waiting(self, source: State) -> None:
        self.candidate = None
        if source.id in ("returning", "blocked"):  # the navigator brought the robot home
            self.nav.stop()
            self.out_events.append(("home", {}))

    async def on_enter_observing(self) -> None:
        await self.observe_nearest()

    async def observe_nearest(self) -> None:
        """A new candidate: the nearest track in the area, with a new timer."""
        view = self._view()
        self.candidate = view.in_area[0]
        self.candidate_since = view.now
        person = view.people[self.candidate]
        self.out_events.append(
            (
                "candidate",
                {
                    "track_id": person.track_id,
                    "class": person.label,
                    "probability": round(person.probability, 4),
                },
            )
        )

    async def on_enter_announcing(self) -> None:
        """The decision: goal and speed from the candidate's class; the announcement."""
        view = self._view()
        person = view.people[self.candidate]  # type: ignore[index]
        self.goal = self.config.goals[person.label]
        self.speed = self.config.speed_mps[person.label]
        self.announced_at = view.now
        self.out_events.append(
            (
                "decision",
                {
                    "track_id": person.track_id,
                    "class": person.label,
                    "probability": round(person.probability, 4),
                    "goal": self.goal,
                    "speed_mps": self.speed,
                    "waited_s": round(view.now - self.candidate_since, 3),
                },
            )
        )
        self._say(getattr(self.config, f"say_announce_{self.goal}"))

    async def on_enter_guiding(self, source: State) -> None:
        self.resume_to = "guiding"
        if source.id != "blocked":  # after a blockage the navigator still has its goal
            assert self.goal is not None
            self.nav.start(self.goal, self.speed)

    async def on_enter_blocked(self) -> None:
        now = self._view().now
        self.clear_since = None
        if now - self.last_excuse >= self.config.excuse_repeat_s:
            self.last_excuse = now
            self._say(self.config.say_excuse_me)

    async def on_enter_arrived(self) -> None:
        self.nav.stop()
        self.arrived_at = self._view().now
        self.out_events.append(("arrived", {"goal": self.goal}))
        self._say(getattr(self.config, f"say_arrived_{self.goal}"))

    async def on_enter_returning(self, source: State) -> None:
        self.resume_to = "returning"
        self.candidate = None
        if source.id != "blocked":
            self.nav.start("home", self.config.return_speed_mps)

    async def on_enter_fault(self) -> None:
        self.nav.stop()
        self.candidate = None
        self._say(self.config.say_fault)


# -- the behaviour ------------------------------------------------------------------


class GuidanceBehavior:
    """Runs :class:`GuidanceMachine` on each estimate; ``update`` is a coroutine.

    ``navigator`` drives to the goals ("stairs", "elevator", "home"); without one, a
    ``behaviors.navigation.Navigator`` with its default config is built on the first
    update. A driver fault is the base's latest reading older than ``base_timeout_s``,
    or one reported with :meth:`set_fault` until it is cleared with ``set_fault(None)``.
    """

    navigates = True  # takes a Navigator of [navigation] (robotapp.runtime.app.build_behavior)

    def __init__(self, config: GuidanceConfig, navigator: NavigatorLike | None = None) -> None:
        self.config = config
        self._navigator = navigator
        self._machine: GuidanceMachine | None = None
        self._started = False
        self._reported_fault: str | None = None
        self._someone_since: float | None = None  # someone around, nobody decided, since
        self._close_since: dict[int, float] = {}  # track close but outside the area, since
        self._last_prompt = -math.inf

    @property
    def machine(self) -> GuidanceMachine:
        if self._machine is None:
            navigator = self._navigator or _default_navigator()
            self._navigator = navigator
            self._machine = GuidanceMachine(self.config, navigator)
        return self._machine

    @property
    def state(self) -> str:
        return self.machine.state_id

    @property
    def fault_reason(self) -> str | None:
        return self.machine.fault_reason

    def set_fault(self, reason: str | None) -> None:
        """Report a driver fault (the app's view of a driver), or clear it with None."""
        self._reported_fault = reason

    def _fault(self, view: View) -> str | None:
        if self._reported_fault is not None:
            return self._reported_fault
        if view.base_reported and view.now - view.base.stamp > self.config.base_timeout_s:
            return "base_stale"
        return None

    async def update(
        self, estimate: PeopleEstimate, base: BaseState | None, now: float
    ) -> Decision:
        sm = self.machine
        if not self._started:
            self._started = True
            await sm.activate_initial_state()
        view = View.of(estimate, base, now, self.config)
        sm.view = view
        sm.fault_reason = self._fault(view)
        sm.out_events, sm.out_say = [], []
        state = sm.state_id
        sm.nav_step = None
        if state in DRIVING_STATES:
            sm.nav_step = sm.nav.step(view.base, now, view.clearance_m)
        elif state == "blocked":
            # stepped with no clearance: the navigator holds still with the robot (no speed
            # ramping up in it while we wait) and still tells when the robot is at the goal
            sm.nav_step = sm.nav.step(view.base, now, 0.0)
            if not sm.way_clear():
                sm.clear_since = None
            elif sm.clear_since is None:
                sm.clear_since = now
        before_tick = state
        await sm.send("tick")
        # before a decision, several steps may follow from one estimate (a candidate who
        # has waited long enough and is confident is decided at once)
        for _ in range(3):
            before, state = state, sm.state_id
            if state == before or state not in ("observing", "deciding"):
                break
            await sm.send("tick")
        state = sm.state_id
        self._prompt(view, state, sm)
        velocity = ZERO_VELOCITY
        if state in DRIVING_STATES and sm.nav_step is not None and before_tick == state:
            velocity = sm.nav_step.velocity  # a step taken in this state, this update
        return Decision(
            velocity=velocity, say=tuple(sm.out_say), state=state, events=tuple(sm.out_events)
        )

    def _prompt(self, view: View, state: str, sm: GuidanceMachine) -> None:
        """The step-in-front prompt: someone around for prompt_after_s with nobody decided,
        or (nobody in the area) someone within near_m outside it for half as long."""
        cfg = self.config
        if state not in WAITING_STATES:
            self._someone_since = None
            self._close_since = {}
            return
        now = view.now
        if view.people:
            self._someone_since = now if self._someone_since is None else self._someone_since
        else:
            self._someone_since = None
        close = [
            tid for tid, d in view.distance.items() if d <= cfg.near_m and tid not in view.in_area
        ]
        self._close_since = {tid: self._close_since.get(tid, now) for tid in close}
        due = self._someone_since is not None and now - self._someone_since >= cfg.prompt_after_s
        if state == "waiting" and any(
            now - since >= cfg.prompt_after_s / 2 for since in self._close_since.values()
        ):
            due = True
        if due and now - self._last_prompt >= cfg.prompt_repeat_s:
            self._last_prompt = now
            if cfg.say_step_in_front:
                sm.out_say.append(cfg.say_step_in_front)
