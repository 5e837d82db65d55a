"""What one estimate shows the guidance: :class:`Observation`."""

from __future__ import annotations

from dataclasses import dataclass

from robotapp.behaviors.guidance.config import GuidanceConfig
from robotapp.common.geometry import relative_to
from robotapp.common.types import ZERO_VELOCITY, BaseState
from robotapp.perception.types import PeopleEstimate, TrackedPerson


@dataclass(frozen=True)
class Observation:
    """One update's inputs as the machine's guards and the prompt read them."""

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
    ) -> Observation:
        """Reads ``estimate`` from the robot's pose (``base.pose``, or ``estimate.odom``
        when ``base`` is None): each track's distance, and who is in the area of interest
        (at most ``area_distance_m`` away, within +- ``area_half_angle_deg``).
        ``clearance_m`` is the estimate's attribute of that name, None without one."""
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

    def base_stale(self, timeout_s: float) -> bool:
        """The base was given and its reading is older than ``timeout_s``: its driver
        stopped answering."""
        return self.base_reported and self.now - self.base.stamp > timeout_s
