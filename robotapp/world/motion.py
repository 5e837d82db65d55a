"""People and open-loop robot motion over time (docs/scenario-format.md).

Everything here is deterministic: the only randomness is drawn from the
scenario's ``seed`` and the person's id (:func:`person_variant`).

Robot (:func:`robot_pose_open_loop`): at its start pose until ``start_s``; then it
drives from the start position through the ``path`` waypoints in order at
``speed_mps``, heading along the segment it drives (turning instantly at the
waypoints), and stops at the last waypoint, facing along the last segment. No
path, or a speed of 0, is a robot standing at its start pose.

People (:class:`PeopleMotion`), per person:

- absent before ``start_s``; appears at ``path[0]`` at ``start_s``;
- walks the waypoints in order at ``speed_mps`` (distance walked s = speed (t -
  start_s)), facing the direction of motion; at a corner the heading turns
  linearly over about 0.3 s (``CORNER_TURN_S``), centred on the waypoint;
- at the last waypoint stands still ``wait_s``, then does ``then``:
  ``"stay"`` stands there; ``"leave"`` is removed at that moment;
  ``"follow_robot"`` follows the robot (below);
- while standing (waiting, staying, or following a robot that has not driven yet)
  the person sways as people waiting do: heading = base + A sin(w (t - t_arrive)),
  A in [6, 10] deg, and a shift of at most 3 cm (x) and 2 cm (y), all slow
  sinusoids that are 0 on arrival; the base heading is the direction of the last
  segment walked, or, for a person who never walks (speed 0, equal points),
  towards the robot's start position;
- ``end_s`` always removes the person (present for start_s <= t < end_s).

``follow_robot``: the person starts a trail at their own position, extended with
the robot's positions as it moves (every 5 cm), and walks towards the point of
that trail ``FOLLOW_DISTANCE_M`` (1.2 m) behind the robot, measured along the
trail, at up to max(speed_mps, 0.4) m/s, facing the direction of motion; they
never step closer than 0.8 m to the robot. Following the trail rather than a
point behind the robot's heading means a robot turning in place never leads the
person around or through it. Several followers queue up: ranked each step by
their distance to the robot, the nearest keeps 1.2 m, the next 0.8 m more
(2.0 m, then 2.8 m, ...), so they neither overtake nor overlap. Robot motion is
judged from successive calls: it *drives* when it moved faster than 1 cm/s, it
*stands still* when it neither drove nor turned faster than 0.02 rad/s. Until the
robot drives (after this person started following) the person stands as in
"stay"; once it has driven and then stood still for ``FOLLOW_RELEASE_S`` (3 s),
the person is removed (they took the stairs or the elevator). Turning in place
alone is not driving (a robot turning to face the person does not release them).
If the robot never drives, follow_robot is "stay".
With ``open_loop=True`` (``robotapp synth``) follow_robot is always "stay", as the
format says, even when the scenario's robot drives its open-loop path.

``gait_phase`` = (distance walked / stride) mod 1, stride = 0.6 height_m (0.75 of
a leg length of 0.8 height); for wheelchairs it is the wheel-rotation phase by
the same formula. Swaying is not walking: the phase is constant while standing.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass
from itertools import pairwise

import numpy as np

from robotapp.common.types import Pose2D
from robotapp.world.spec import PersonSpec, PersonState, RobotSpec, Scenario

STRIDE_PER_HEIGHT = 0.75 * 0.8
CORNER_TURN_S = 0.3
SWAY_HEADING_DEG = (6.0, 10.0)
SWAY_SHIFT_M = (0.03, 0.02)
FOLLOW_DISTANCE_M = 1.2
FOLLOW_SPACING_M = 0.8
FOLLOW_MIN_SPEED_MPS = 0.4
FOLLOW_CLEARANCE_M = 0.8
FOLLOW_RELEASE_S = 3.0
TRAIL_STEP_M = 0.05
TRAIL_SPARE_M = 3.0  # trail kept beyond the follow distance, for re-queued followers
ROBOT_MOVING_MPS = 0.01
ROBOT_TURNING_RADPS = 0.02


def _wrap(angle: float) -> float:
    """``angle`` in (-pi, pi]."""
    return math.atan2(math.sin(angle), math.cos(angle))


def stride_length(height_m: float) -> float:
    """Stride length (m) of a person ``height_m`` tall: 0.75 x leg length (0.8 height)."""
    return STRIDE_PER_HEIGHT * height_m


def gait_phase(distance_m: float, height_m: float) -> float:
    """(distance walked / stride length) mod 1, always in [0, 1)."""
    phase = (distance_m / stride_length(height_m)) % 1.0
    return phase if 0.0 <= phase < 1.0 else 0.0


def person_variant(seed: int, person_id: int) -> int:
    """A deterministic 32-bit integer from (scenario seed, person id), for body proportions."""
    sequence = np.random.SeedSequence([seed % 2**64, person_id % 2**64])
    return int(sequence.generate_state(1, dtype=np.uint32)[0])


class Polyline:
    """Waypoints joined by straight segments; positions by arc length s from the first.

    Zero-length segments are dropped. ``headings[k]`` is the direction of segment k.
    """

    def __init__(self, points: tuple[tuple[float, float], ...] | list[tuple[float, float]]):
        if not points:
            raise ValueError("a polyline needs at least one point")
        kept = [points[0]]
        for p in points[1:]:
            if p != kept[-1]:
                kept.append(p)
        self.points = kept
        self.starts: list[float] = []  # arc length at the start of each segment
        self.lengths: list[float] = []
        self.headings: list[float] = []
        total = 0.0
        for (x0, y0), (x1, y1) in pairwise(kept):
            self.starts.append(total)
            seg = math.hypot(x1 - x0, y1 - y0)
            self.lengths.append(seg)
            self.headings.append(math.atan2(y1 - y0, x1 - x0))
            total += seg
        self.length = total

    def segment(self, s: float) -> int:
        """Index of the segment at arc length ``s`` (-1 for a single point)."""
        if not self.lengths:
            return -1
        return max(0, min(len(self.lengths) - 1, bisect.bisect_right(self.starts, s) - 1))

    def at(self, s: float) -> tuple[float, float]:
        """Position at arc length ``s``, clamped to the ends."""
        if s <= 0.0 or not self.lengths:
            return self.points[0]
        if s >= self.length:
            return self.points[-1]
        k = self.segment(s)
        f = (s - self.starts[k]) / self.lengths[k]
        (x0, y0), (x1, y1) = self.points[k], self.points[k + 1]
        return x0 + f * (x1 - x0), y0 + f * (y1 - y0)

    def heading_at(self, s: float, turn_m: float = 0.0) -> float | None:
        """Direction of motion at ``s`` (None for a single point). With ``turn_m`` > 0
        the heading turns linearly over ``turn_m`` of arc length centred on each inner
        waypoint (at most half of either adjacent segment)."""
        if not self.lengths:
            return None
        k = self.segment(s)
        heading = self.headings[k]
        if turn_m <= 0.0:
            return heading
        if k > 0:
            half = min(turn_m / 2, self.lengths[k - 1] / 2, self.lengths[k] / 2)
            into = s - self.starts[k]
            if half > 0 and into < half:
                f = 0.5 + 0.5 * into / half
                prev = self.headings[k - 1]
                return _wrap(prev + f * _wrap(heading - prev))
        if k + 1 < len(self.lengths):
            half = min(turn_m / 2, self.lengths[k] / 2, self.lengths[k + 1] / 2)
            left = self.starts[k + 1] - s
            if half > 0 and left < half:
                f = 0.5 - 0.5 * left / half
                return _wrap(heading + f * _wrap(self.headings[k + 1] - heading))
        return heading


def robot_pose_open_loop(robot: RobotSpec, t: float) -> Pose2D:
    """The robot's pose at time ``t`` when it drives its open-loop path (module docstring)."""
    x, y, yaw = robot.start
    if not robot.path or robot.speed_mps <= 0.0 or t <= robot.start_s:
        return Pose2D(x, y, yaw)
    line = Polyline([(x, y), *robot.path])
    s = robot.speed_mps * (t - robot.start_s)
    px, py = line.at(s)
    heading = line.heading_at(min(s, line.length))
    return Pose2D(px, py, yaw if heading is None else heading)


@dataclass
class _Follow:
    """A person following the robot: own pose, trail of robot positions, distance kept."""

    x: float
    y: float
    heading: float
    distance_m: float
    trail: list[tuple[float, float]]
    driven: bool = False
    walked_m: float = 0.0


@dataclass
class _Person:
    spec: PersonSpec
    variant: int
    line: Polyline
    t_arrive: float
    t_then: float
    rest_heading: float
    sway: tuple[float, float, float, float]  # heading amplitude, w_heading, w_x, w_y
    follow: _Follow | None = None
    gone: bool = False


def _sway_params(variant: int) -> tuple[float, float, float, float]:
    rng = np.random.default_rng(variant)
    lo, hi = SWAY_HEADING_DEG
    amplitude = math.radians(float(rng.uniform(lo, hi))) * float(rng.choice([-1.0, 1.0]))
    w_heading, w_x, w_y = (
        2 * math.pi / float(rng.uniform(a, b)) for a, b in ((7, 13), (5, 11), (6, 12))
    )
    return amplitude, w_heading, w_x, w_y


def _trail_point(trail: list[tuple[float, float]], distance: float) -> tuple[float, float]:
    """The point ``distance`` back from the end of the polyline ``trail`` (its first
    point if the trail is shorter)."""
    left = distance
    for (x1, y1), (x0, y0) in pairwise(reversed(trail)):
        seg = math.hypot(x1 - x0, y1 - y0)
        if seg >= left and seg > 0:
            f = left / seg
            return x1 + f * (x0 - x1), y1 + f * (y0 - y1)
        left -= seg
    return trail[0]


def _length(points: list[tuple[float, float]]) -> float:
    return sum(math.hypot(x1 - x0, y1 - y0) for (x0, y0), (x1, y1) in pairwise(points))


class PeopleMotion:
    """Where every person of a scenario is at each instant (rules: module docstring).

    Stateful: call :meth:`step` with non-decreasing times, passing the robot's pose
    at that time (the open-loop pose in ``synth``, the simulated base's in closed
    loop). ``open_loop=True`` makes ``follow_robot`` behave like ``stay``.
    """

    def __init__(self, scenario: Scenario, *, open_loop: bool = False) -> None:
        self.scenario = scenario
        self.open_loop = open_loop
        rx, ry, _ = scenario.robot.start
        self._people = [self._prepare(p, scenario.seed, (rx, ry)) for p in scenario.people]
        self._t: float | None = None
        self._robot: Pose2D | None = None
        self._robot_last_moving_t = -math.inf

    @staticmethod
    def _prepare(spec: PersonSpec, seed: int, robot_xy: tuple[float, float]) -> _Person:
        line = Polyline(spec.path)
        walk_s = line.length / spec.speed_mps if spec.speed_mps > 0 else 0.0
        t_arrive = spec.start_s + walk_s
        rest = line.heading_at(line.length)
        if rest is None:
            (x, y), (rx, ry) = line.points[-1], robot_xy
            rest = math.atan2(ry - y, rx - x) if (rx, ry) != (x, y) else 0.0
        variant = person_variant(seed, spec.id)
        return _Person(
            spec=spec,
            variant=variant,
            line=line,
            t_arrive=t_arrive,
            t_then=t_arrive + spec.wait_s,
            rest_heading=rest,
            sway=_sway_params(variant),
        )

    # -- the robot -----------------------------------------------------------------

    def _robot_drove(self, t: float, pose: Pose2D) -> bool:
        """Whether the robot drove since the previous call; remembers this pose and
        the last time the robot drove or turned."""
        previous, dt = self._robot, (t - self._t if self._t is not None else 0.0)
        if previous is not None and dt <= 0.0:
            return False
        self._robot = pose
        if previous is None:
            return False
        drove = math.hypot(pose.x - previous.x, pose.y - previous.y) / dt > ROBOT_MOVING_MPS
        turned = abs(_wrap(pose.yaw - previous.yaw)) / dt > ROBOT_TURNING_RADPS
        if drove or turned:
            self._robot_last_moving_t = t
        return drove

    # -- people --------------------------------------------------------------------

    def step(self, t: float, robot_pose: Pose2D) -> list[PersonState]:
        """The people present at time ``t`` (in scenario order)."""
        if self._t is not None and t < self._t:
            raise ValueError(f"time went backwards: {t} after {self._t}")
        dt = t - self._t if self._t is not None else 0.0
        drove = self._robot_drove(t, robot_pose)
        self._t = t
        self._queue_followers(robot_pose)
        states = []
        for person in self._people:
            state = self._state(person, t, dt, robot_pose, drove)
            if state is not None:
                states.append(state)
        return states

    def _followers(self) -> list[_Follow]:
        return [p.follow for p in self._people if p.follow is not None and not p.gone]

    def _queue_followers(self, robot: Pose2D) -> None:
        """Rank the followers by distance to the robot; each keeps 0.8 m more than the
        one before."""
        followers = sorted(
            self._followers(), key=lambda f: math.hypot(f.x - robot.x, f.y - robot.y)
        )
        for rank, f in enumerate(followers):
            f.distance_m = FOLLOW_DISTANCE_M + FOLLOW_SPACING_M * rank

    def _state(
        self, p: _Person, t: float, dt: float, robot: Pose2D, drove: bool
    ) -> PersonState | None:
        spec = p.spec
        if p.gone or t < spec.start_s:
            return None
        if spec.end_s is not None and t >= spec.end_s:
            p.gone = True
            return None
        if t < p.t_arrive:
            s = spec.speed_mps * (t - spec.start_s)
            x, y = p.line.at(s)
            heading = p.line.heading_at(s, spec.speed_mps * CORNER_TURN_S)
            assert heading is not None  # walking implies a path with length
            return self._make(p, x, y, heading, spec.speed_mps, s)
        if t >= p.t_then and spec.then == "leave":
            p.gone = True
            return None
        if t >= p.t_then and spec.then == "follow_robot" and not self.open_loop:
            return self._follow(p, t, dt, robot, drove)
        x, y, heading = self._standing(p, t)
        return self._make(p, x, y, heading, 0.0, p.line.length)

    def _standing(self, p: _Person, t: float) -> tuple[float, float, float]:
        """Pose of a person standing at the end of their path, swaying a little."""
        amplitude, w_heading, w_x, w_y = p.sway
        tau = t - p.t_arrive
        x, y = p.line.points[-1]
        return (
            x + SWAY_SHIFT_M[0] * math.sin(w_x * tau),
            y + SWAY_SHIFT_M[1] * math.sin(w_y * tau),
            _wrap(p.rest_heading + amplitude * math.sin(w_heading * tau)),
        )

    def _follow(
        self, p: _Person, t: float, dt: float, robot: Pose2D, drove: bool
    ) -> PersonState | None:
        f = p.follow
        if f is None:
            x, y, heading = self._standing(p, t)
            gap = math.hypot(x - robot.x, y - robot.y)
            rank = sum(
                1 for o in self._followers() if math.hypot(o.x - robot.x, o.y - robot.y) < gap
            )
            distance = FOLLOW_DISTANCE_M + FOLLOW_SPACING_M * rank
            f = p.follow = _Follow(x, y, heading, distance, [(x, y), (robot.x, robot.y)])
        elif math.hypot(robot.x - f.trail[-1][0], robot.y - f.trail[-1][1]) >= TRAIL_STEP_M:
            f.trail.append((robot.x, robot.y))
            keep = f.distance_m + TRAIL_SPARE_M
            while len(f.trail) > 2 and _length([*f.trail[1:], (robot.x, robot.y)]) >= keep:
                f.trail.pop(0)
        f.driven = f.driven or drove
        if f.driven and t - self._robot_last_moving_t >= FOLLOW_RELEASE_S:
            p.gone = True
            return None
        if not f.driven:
            f.x, f.y, f.heading = self._standing(p, t)
            return self._make(p, f.x, f.y, f.heading, 0.0, p.line.length)
        speed = self._walk_towards(p, f, dt, robot)
        return self._make(p, f.x, f.y, f.heading, speed, p.line.length + f.walked_m)

    @staticmethod
    def _walk_towards(p: _Person, f: _Follow, dt: float, robot: Pose2D) -> float:
        """Move ``f`` towards its trail point; the speed it walked at."""
        tx, ty = _trail_point([*f.trail, (robot.x, robot.y)], f.distance_m)
        gap = math.hypot(tx - f.x, ty - f.y)
        step = min(gap, max(p.spec.speed_mps, FOLLOW_MIN_SPEED_MPS) * dt)
        if step <= 1e-9:
            return 0.0
        nx, ny = f.x + step * (tx - f.x) / gap, f.y + step * (ty - f.y) / gap
        clearance = math.hypot(nx - robot.x, ny - robot.y)
        if clearance < FOLLOW_CLEARANCE_M and clearance < math.hypot(f.x - robot.x, f.y - robot.y):
            return 0.0
        f.heading = math.atan2(ny - f.y, nx - f.x)
        f.x, f.y = nx, ny
        f.walked_m += step
        return step / dt if dt > 0 else 0.0

    @staticmethod
    def _make(
        p: _Person, x: float, y: float, heading: float, speed: float, walked: float
    ) -> PersonState:
        return PersonState(
            id=p.spec.id,
            cls=p.spec.cls,
            x=x,
            y=y,
            heading=heading,
            speed=speed,
            gait_phase=gait_phase(walked, p.spec.height_m),
            height_m=p.spec.height_m,
            variant=p.variant,
        )
