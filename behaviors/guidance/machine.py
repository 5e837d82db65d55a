"""The guidance state machine: :class:`GuidanceMachine`.

A python-statemachine ``StateMachine`` whose only event is ``tick`` (one new perception
estimate); its guarded transitions are the rules, and its entry actions are ``async``
callbacks, so it runs on the library's async engine. :meth:`GuidanceMachine.advance`
is one update: it steps the navigator, ticks (several times before a decision), asks
the step-in-front prompt and returns the :class:`~robotapp.behaviors.behavior.Decision`.
The observation's ``now`` is the only time source.

States, transitions, rules and events: docs/guidance.md.
"""

from __future__ import annotations

import math
from typing import Any

from statemachine import State, StateMachine

from robotapp.behaviors.behavior import Decision
from robotapp.behaviors.guidance.config import GuidanceConfig
from robotapp.behaviors.guidance.navigator import NavigatorLike, NavStepLike
from robotapp.behaviors.guidance.observation import Observation
from robotapp.behaviors.guidance.prompt import StepInFrontPrompt
from robotapp.behaviors.guidance.states import DRIVING_STATES, SETTLING_STATES
from robotapp.common.types import ZERO_VELOCITY, Velocity

#: Ticks after the first one that one estimate may take, while the machine is in
#: SETTLING_STATES (a candidate who has waited long enough and is confident is decided at
#: once).
EXTRA_TICKS = 3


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
        self.prompt = StepInFrontPrompt(config)
        # this update's inputs, set by advance() before its ticks
        self.observation: Observation | None = None
        self.reported_fault: str | None = None  # a driver fault the app reported
        self.nav_step: NavStepLike | None = None  # the navigator's step, if it was stepped
        # this update's outputs
        self.out_events: list[tuple[str, dict[str, Any]]] = []
        self.out_say: list[str] = []
        # what the states remember
        self.candidate: int | None = None
        self.candidate_since = 0.0
        self.goal: str | None = None
        self.speed = 0.0
        self.announced_at = 0.0
        self.arrived_at = 0.0
        self.clear_since: float | None = None
        self.last_excuse = -math.inf
        self.resume_to = "guiding"
        self._activated = False
        super().__init__()

    @property
    def state_id(self) -> str:
        """The current state's name ("" before the first update activates the machine)."""
        value = self.current_state_value
        return "" if value is None else str(value)

    @property
    def fault_reason(self) -> str | None:
        """The driver fault of the latest update: the reported one, else "base_stale" while
        the base's latest reading is older than ``base_timeout_s``; None = no fault."""
        if self.reported_fault is not None:
            return self.reported_fault
        obs = self.observation
        if obs is not None and obs.base_stale(self.config.base_timeout_s):
            return "base_stale"
        return None

    # -- one update ----------------------------------------------------------------
    async def advance(self, observation: Observation, reported_fault: str | None) -> Decision:
        """One estimate: step the navigator (driving or blocked), tick, tick again while
        the machine moves on within SETTLING_STATES (at most EXTRA_TICKS more), then the
        step-in-front prompt. The velocity is the navigator's step while driving in a
        state that was already current before this update's tick; zero otherwise."""
        if not self._activated:
            self._activated = True
            await self.activate_initial_state()
        self.observation = observation
        self.reported_fault = reported_fault
        self.out_events, self.out_say = [], []
        before_tick = self.state_id
        self._step_navigator(before_tick)
        await self.send("tick")
        await self._settle(before_tick)
        state = self.state_id
        if self.prompt.due(observation, state):
            self._say(self.config.say_step_in_front)
        velocity: Velocity = ZERO_VELOCITY
        if state in DRIVING_STATES and self.nav_step is not None and before_tick == state:
            velocity = self.nav_step.velocity  # a step taken in this state, this update
        return Decision(
            velocity=velocity,
            say=tuple(self.out_say),
            state=state,
            events=tuple(self.out_events),
        )

    def _step_navigator(self, state: str) -> None:
        """The navigator's step of this update, before the tick, for the guards: with the
        clearance while driving; while blocked with no clearance (the navigator holds
        still with the robot, no speed ramping up in it while we wait, and still tells
        when the robot is at the goal), and the timer of a clear way starts or resets."""
        obs = self._observation()
        self.nav_step = None
        if state in DRIVING_STATES:
            self.nav_step = self.nav.step(obs.base, obs.now, obs.clearance_m)
        elif state == "blocked":
            self.nav_step = self.nav.step(obs.base, obs.now, 0.0)
            if not self.way_clear():
                self.clear_since = None
            elif self.clear_since is None:
                self.clear_since = obs.now

    async def _settle(self, before_tick: str) -> None:
        """Before a decision, several steps may follow from one estimate: tick again while
        the last tick changed the state to one of SETTLING_STATES."""
        state = before_tick
        for _ in range(EXTRA_TICKS):
            before, state = state, self.state_id
            if state == before or state not in SETTLING_STATES:
                return
            await self.send("tick")

    def _observation(self) -> Observation:
        assert self.observation is not None, "tick before an observation was set"
        return self.observation

    def _say(self, text: str) -> None:
        if text:
            self.out_say.append(text)

    # -- guards ------------------------------------------------------------------
    def is_faulted(self) -> bool:
        return self.fault_reason is not None

    def someone_in_area(self) -> bool:
        return bool(self._observation().in_area)

    def candidate_lost(self) -> bool:
        return self.candidate not in self._observation().in_area

    def waited_long_enough(self) -> bool:
        return self._observation().now - self.candidate_since >= self.config.wait_s

    def class_confident(self) -> bool:
        person = self._observation().people[self.candidate]  # type: ignore[index]
        return person.label in self.config.goals and person.probability >= self.config.confidence

    def announcement_done(self) -> bool:
        return self._observation().now - self.announced_at >= self.config.announce_s

    def nav_arrived(self) -> bool:
        return self.nav_step is not None and self.nav_step.status == "arrived"

    def obstructed(self) -> bool:
        """Driving: bumper contact, an obstacle ahead, or the navigator holding the robot."""
        obs = self._observation()
        if obs.base.bumper:
            return True
        if obs.clearance_m is not None and obs.clearance_m < self.config.obstacle_m:
            return True
        return self.nav_step is not None and self.nav_step.status == "blocked"

    def way_clear(self) -> bool:
        """Blocked: no bumper contact and at least ``clear_m`` free ahead."""
        obs = self._observation()
        clearance = obs.clearance_m
        return not obs.base.bumper and (clearance is None or clearance >= self.config.clear_m)

    def clear_long_enough(self) -> bool:
        since = self.clear_since
        return since is not None and self._observation().now - since >= self.config.resume_after_s

    def was_guiding(self) -> bool:
        return self.resume_to == "guiding"

    def arrival_done(self) -> bool:
        return self._observation().now - self.arrived_at >= self.config.arrived_wait_s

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
        obs = self._observation()
        self.candidate = obs.in_area[0]
        self.candidate_since = obs.now
        person = obs.people[self.candidate]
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
        obs = self._observation()
        person = obs.people[self.candidate]  # type: ignore[index]
        self.goal = self.config.goals[person.label]
        self.speed = self.config.speed_mps[person.label]
        self.announced_at = obs.now
        self.out_events.append(
            (
                "decision",
                {
                    "track_id": person.track_id,
                    "class": person.label,
                    "probability": round(person.probability, 4),
                    "goal": self.goal,
                    "speed_mps": self.speed,
                    "waited_s": round(obs.now - self.candidate_since, 3),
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
        now = self._observation().now
        self.clear_since = None
        if now - self.last_excuse >= self.config.excuse_repeat_s:
            self.last_excuse = now
            self._say(self.config.say_excuse_me)

    async def on_enter_arrived(self) -> None:
        self.nav.stop()
        self.arrived_at = self._observation().now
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
