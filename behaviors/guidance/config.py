"""The options of ``[guidance] kind = "guidance"``: :class:`GuidanceConfig`.

The area of interest and the decision, the goal and speed limit of each person class,
the timing of a guidance, blocked and fault, the step-in-front prompt, and the spoken
texts (``say_*``; an empty text is silent). Meanings: docs/guidance.md.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from robotapp.common.classes import PERSON_CLASSES
from robotapp.common.options import option

#: Where a visitor can be guided (the navigator's goals, less "home").
GOALS: tuple[str, ...] = ("stairs", "elevator")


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
