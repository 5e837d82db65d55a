"""Navigation to the guidance goals: a holonomic path follower for the Robotino.

The goals are fixed routes in the odometry (world) frame, ``[navigation]`` in the
config: the stairs and the elevator (polylines of waypoints, the last one the goal,
with a final heading) and home (where the robot waits for visitors). The way home is
the route driven so far, reversed, then the home pose (straight home when no route
was driven).

:class:`Navigator` is a plain class: no asyncio, no clock (time comes in as ``now``),
no drivers. Each :meth:`Navigator.step` takes the base's pose and the clearance ahead
and returns one body-frame velocity request; the motion governor
(:mod:`robotapp.runtime.governor`) still clamps speed and acceleration and stops the robot
when it is not safe to move: navigation does not replace it.

Control law, one step at time t_k (dt = t_k - t_{k-1}, at most ``MAX_DT_S``). The
path P is the robot's position at the first step after the goal was given, then the
route's waypoints; s is arc length along it, S its length, g = P(S) the goal, psi_g
its final heading. A step with a non-finite pose is "blocked" (zero velocity).

1. Progress: q = P(s*), the point of P nearest to the robot's position p (searched on
   the current segment and those after it, so progress never runs backwards); the
   remaining distance is d = (S - s*) + |p - q| (the path left, plus the way back to
   it).
2. Carrot (pure pursuit): c = P(min(S, s* + L)), L = ``lookahead_m``; the driving
   direction u = (c - p) / |c - p|, and the heading wanted psi_ref = atan2(u_y, u_x):
   the robot faces where it drives (the camera looks forward).
   Near the goal (d <= goal_tolerance_m, until d > 2 goal_tolerance_m again) the
   carrot is g itself and psi_ref = psi_g: the robot finishes the position and turns
   to the final heading.
3. Speed wanted: with f the obstacle factor (below), a = ``max_accel_mps2``, v_lim the
   speed limit given with the goal (at most ``max_speed_mps``) and e = wrap(psi_ref - psi)
   the heading error,

       v_ref = min(f v_lim, sqrt(2 a d), k_d d) h u,    h = max(0, cos e)^2

   sqrt(2 a d) is the braking profile that stops at the goal at deceleration a; k_d d
   (``POSITION_GAIN``) makes the last centimetres converge without overshoot; h holds
   the translation back while the robot is not yet facing its driving direction (h = 1
   in the final phase, where psi_ref is the final heading).
4. Acceleration: the world-frame command follows v_ref with |v_k - v_{k-1}| <= a dt,
   then is capped: |v_k| <= f v_lim (braking for an obstacle, or for a lower speed
   limit, is immediate; only speeding up is rate-limited).
5. Obstacles: with the clearance c_o (free distance ahead, None = nothing seen),
   D_s = ``slow_distance_m`` and D_0 = ``stop_distance_m``,

       f = clip((c_o - D_0) / (D_s - D_0), 0, 1)   (f = 1 when nothing is seen),

   and the cap is f v_lim. The robot does not stop at once (:mod:`robotapp.common.stopping`):
   it reacts t_r = ``stop_reaction_s`` after the clearance's frame, then slows at
   a_s = ``stop_decel_mps2`` (the drive daemon's 0.4 m/s^2), covering
   d(v) = v t_r + v^2 / (2 a_s). The configuration must leave the slow zone room for a
   full stop from the highest speed, D_s - D_0 >= d(v_max) (``max_speed_mps``; a
   ValueError naming both fixes when the configuration loads). Then the linear cap
   always stops in time: with D = c_o - D_0 and R = D_s - D_0, the speed that stops
   within D, v_fit(D) = -a_s t_r + sqrt((a_s t_r)^2 + 2 a_s D), is concave with
   v_fit(0) = 0 and v_fit(R) >= v_max >= v_lim, so v_fit(D) >= v_lim D / R = f v_lim
   on [0, R]: whatever is seen at D_s or farther is stopped for outside D_0 (what
   appears closer is the bumper's). The step is "blocked" (zero
   velocity; the ramp starts from zero again once the way is clear) at c_o <= D_0, or
   once the obstacle holds the speed below
   ``HELD_MPS`` (f v_lim < HELD_MPS <= v_lim): the approach to D_0 is exponential,
   c_{k+1} - D_0 = (c_k - D_0)(1 - v_lim dt / (D_s - D_0)), so a standing obstacle
   would otherwise never quite reach it.
6. Heading: omega = clip(k_psi e, -omega_max, omega_max) (``YAW_GAIN``,
   ``max_omega_radps``).
7. Body frame: (vx, vy) = R(psi)^T v_k = (cos psi v_x + sin psi v_y,
   -sin psi v_x + cos psi v_y).
8. Arrival: |g - p| <= goal_tolerance_m, |wrap(psi_g - psi)| <= yaw_tolerance_deg and
   |v_{k-1}| <= a dt (stopping now keeps to the acceleration limit: the braking
   profile has brought the robot nearly to rest): "arrived", zero velocity.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from robotapp.common.options import option
from robotapp.common.stopping import speed_within, stopping_distance
from robotapp.common.types import ZERO_VELOCITY, BaseState, Pose2D, Velocity

#: The goals :meth:`Navigator.start` accepts.
GOALS: tuple[str, ...] = ("stairs", "elevator", "home")
#: k_psi (1/s): heading error to turn rate.
YAW_GAIN = 1.5
#: k_d (1/s): remaining distance to speed near the goal.
POSITION_GAIN = 2.0
#: Below this speed cap (m/s) set by an obstacle, the step counts as "blocked".
HELD_MPS = 0.02
#: Longest step dt (s) the acceleration limit allows for: a pause in the estimates never
#: lets the speed jump.
MAX_DT_S = 0.25

_ROUTE_DOC = (
    "list of [x, y] waypoints (m, odometry frame: x forward, y left of the robot's start), "
    "driven in order from wherever the robot is; the last one is the goal"
)


@dataclass
class NavigationConfig:
    """``[navigation]``: the goal routes and the path follower's limits.

    The default routes suit the bundled scenarios (``config/scenarios/``): a corridor 4-5 m
    wide along +x (walls at |y| = 2-2.5 m), the robot starting at the origin facing +x,
    visitors stopping about 1.5 m in front of it. The stairs are 3.5 m ahead on the left,
    the elevator 3.5 m ahead on the right: each route first bears off to its side (to
    |y| = 0.9-1 m, clear of where visitors stand), then runs along the corridor to a goal
    1-1.6 m from the wall, at least 0.7 m from the carts, benches, bins and plants by the
    walls (the nearest: the linen cart of the ``*_approaches`` scenarios, 0.73 m from the
    elevator goal), so the turn to the final heading never sees anything within the stop
    distance.
    """

    home_x_m: float = option(
        0.0, "home pose, where the robot waits for visitors: x (m, odometry frame)"
    )
    home_y_m: float = option(0.0, "home pose: y (m, odometry frame)")
    home_yaw_deg: float = option(
        0.0, "home pose: heading (deg, 0 = +x, 90 = +y)", min=-180.0, max=180.0
    )
    stairs_route: list[list[float]] = option(
        [[0.8, 0.9], [3.5, 1.0]], "route to the stairs: " + _ROUTE_DOC
    )
    stairs_yaw_deg: float = option(
        90.0, "heading at the stairs (deg, 0 = +x, 90 = +y: facing them)", min=-180.0, max=180.0
    )
    elevator_route: list[list[float]] = option(
        [[0.8, -1.0], [3.5, -0.9]], "route to the elevator: " + _ROUTE_DOC
    )
    elevator_yaw_deg: float = option(
        -90.0, "heading at the elevator (deg, -90 = -y: facing it)", min=-180.0, max=180.0
    )
    goal_tolerance_m: float = option(
        0.15, "arrived within this distance of the goal", min=0.02, max=1.0
    )
    yaw_tolerance_deg: float = option(
        10.0, "arrived within this heading error of the goal's heading", min=1.0, max=45.0
    )
    max_accel_mps2: float = option(
        0.4,
        "acceleration limit (planar, world frame) and the braking profile's deceleration",
        min=0.0,
        max=5.0,
        min_exclusive=True,
    )
    max_omega_radps: float = option(0.8, "turn-rate limit", min=0.0, max=6.3, min_exclusive=True)
    lookahead_m: float = option(
        0.5, "pure pursuit: the carrot this far ahead along the route", min=0.1, max=3.0
    )
    slow_distance_m: float = option(
        1.2,
        "start slowing for an obstacle this close ahead (speed scaled linearly to 0 at "
        "stop_distance_m)",
        min=0.1,
        max=10.0,
    )
    stop_distance_m: float = option(
        0.5,
        "stop (blocked) with an obstacle this close ahead, measured from the base's centre",
        min=0.0,
        max=5.0,
    )
    max_speed_mps: float = option(
        0.6,
        "the highest speed a goal is driven at (a higher speed limit given with a goal is "
        "lowered to it); slow_distance_m - stop_distance_m must hold the stopping distance "
        "from it",
        min=0.0,
        max=2.0,
        min_exclusive=True,
    )
    stop_decel_mps2: float = option(
        0.4,
        "the deceleration the robot really stops at (the drive daemon's ramp, 0.4 m/s^2; the "
        "governor's max_accel_mps2 if lower), for the stopping distance",
        min=0.0,
        max=5.0,
        min_exclusive=True,
    )
    stop_reaction_s: float = option(
        0.3,
        "from the frame a clearance was measured in to the zero in force at the base "
        "(perception's latency, the governor's period and input grace, the command's way), "
        "for the stopping distance",
        min=0.0,
        max=2.0,
    )

    def __post_init__(self) -> None:
        # Messages start with the option's name (robotapp.runtime.config names the section and
        # where the value came from).
        for name in ("stairs_route", "elevator_route"):
            problem = _route_problem(getattr(self, name))
            if problem:
                raise ValueError(
                    f"{name} = {getattr(self, name)!r} {problem}: expected a non-empty list "
                    "of [x, y] waypoints (finite numbers, m)"
                )
        for name in ("home_x_m", "home_y_m", "home_yaw_deg"):
            if not _finite_number(getattr(self, name)):
                raise ValueError(f"{name} = {getattr(self, name)!r} must be a finite number")
        if self.slow_distance_m <= self.stop_distance_m:
            raise ValueError(
                f"slow_distance_m = {self.slow_distance_m!r} must be greater than "
                f"stop_distance_m = {self.stop_distance_m!r}"
            )
        room = self.slow_distance_m - self.stop_distance_m
        need = self.stopping_distance(self.max_speed_mps)
        if room < need - 1e-9:
            fits = speed_within(room, self.stop_reaction_s, self.stop_decel_mps2)
            raise ValueError(
                f"slow_distance_m = {self.slow_distance_m!r} leaves {room:.2f} m to "
                f"stop_distance_m = {self.stop_distance_m!r}, less than the stopping distance "
                f"from max_speed_mps = {self.max_speed_mps!r}: {need:.2f} m "
                f"({self.stop_reaction_s:g} s reaction, then {self.stop_decel_mps2:g} m/s^2); "
                f"raise slow_distance_m to at least {self.stop_distance_m + need:.2f} or lower "
                f"max_speed_mps to {fits:.2f}"
            )

    def stopping_distance(self, speed_mps: float) -> float:
        """d(v) = v t_r + v^2 / (2 a_s) with ``stop_reaction_s`` and ``stop_decel_mps2``."""
        return stopping_distance(speed_mps, self.stop_reaction_s, self.stop_decel_mps2)

    def stopping_speed(self, free_m: float) -> float:
        """v_fit(D): the highest speed that stops within ``free_m`` (inverse of d(v))."""
        return speed_within(free_m, self.stop_reaction_s, self.stop_decel_mps2)

    def home_pose(self) -> Pose2D:
        """The home pose (x m, y m, yaw rad): the ``home_*`` options, the yaw in radians."""
        return Pose2D(self.home_x_m, self.home_y_m, math.radians(self.home_yaw_deg))

    @property
    def home(self) -> list[float]:
        """The home pose as ``[x m, y m, yaw deg]``, the options as they are written; for
        readers that draw it (the operator view). The navigator takes :meth:`home_pose`."""
        return [self.home_x_m, self.home_y_m, self.home_yaw_deg]

    def route(self, goal: str) -> tuple[list[tuple[float, float]], float]:
        """(waypoints, final heading in rad) of ``"stairs"`` or ``"elevator"``."""
        if goal == "stairs":
            points, yaw_deg = self.stairs_route, self.stairs_yaw_deg
        elif goal == "elevator":
            points, yaw_deg = self.elevator_route, self.elevator_yaw_deg
        else:
            raise ValueError(f"no route for goal {goal!r}: expected 'stairs' or 'elevator'")
        return [(float(x), float(y)) for x, y in points], math.radians(yaw_deg)


def _finite_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


def _route_problem(route: Any) -> str:
    if not isinstance(route, list | tuple) or len(route) == 0:
        return "is empty" if isinstance(route, list | tuple) else "is not a list"
    for k, point in enumerate(route):
        if not isinstance(point, list | tuple) or len(point) != 2:
            return f"has waypoint {k} = {point!r}, not [x, y]"
        if not all(_finite_number(v) for v in point):
            return f"has waypoint {k} = {point!r}, not two finite numbers"
    return ""


@dataclass(frozen=True)
class NavStep:
    """One navigation step: the body-frame ``velocity`` request (vx forward, vy left,
    omega), the ``status`` ("driving", "arrived", "blocked" or "idle": no goal) and the
    distance left along the route, ``remaining_m``."""

    velocity: Velocity
    status: str
    remaining_m: float


def _wrap(angle: float) -> float:
    """The angle in [-pi, pi)."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


class _Path:
    """A polyline with arc length: vertices P_0..P_n, segment i from P_i to P_{i+1}."""

    def __init__(self, points: list[tuple[float, float]]) -> None:
        if len(points) == 1:  # already at the only waypoint: a point path
            points = [points[0], points[0]]
        self.points = points
        self.lengths = [math.dist(points[i], points[i + 1]) for i in range(len(points) - 1)]
        self.starts = [0.0]
        for length in self.lengths[:-1]:
            self.starts.append(self.starts[-1] + length)
        self.total = self.starts[-1] + self.lengths[-1]

    def locate(self, p: tuple[float, float], first: int) -> tuple[int, float, tuple[float, float]]:
        """(segment i >= first, arc length s, point q) of the path's point nearest to p."""
        best: tuple[float, int, float, tuple[float, float]] | None = None
        for i in range(first, len(self.lengths)):
            (ax, ay), (bx, by) = self.points[i], self.points[i + 1]
            length = self.lengths[i]
            t = 0.0
            if length > 1e-9:
                t = ((p[0] - ax) * (bx - ax) + (p[1] - ay) * (by - ay)) / (length * length)
                t = min(1.0, max(0.0, t))
            q = (ax + t * (bx - ax), ay + t * (by - ay))
            dist = math.dist(p, q)
            if best is None or dist < best[0] - 1e-9:
                best = (dist, i, self.starts[i] + t * length, q)
        assert best is not None
        return best[1], best[2], best[3]

    def point_at(self, s: float) -> tuple[float, float]:
        """P(s), s clipped to [0, S]."""
        s = min(self.total, max(0.0, s))
        for i in range(len(self.lengths)):
            if s <= self.starts[i] + self.lengths[i] or i == len(self.lengths) - 1:
                length = self.lengths[i]
                t = 0.0 if length <= 1e-9 else (s - self.starts[i]) / length
                (ax, ay), (bx, by) = self.points[i], self.points[i + 1]
                t = min(1.0, max(0.0, t))
                return (ax + t * (bx - ax), ay + t * (by - ay))
        return self.points[-1]  # pragma: no cover - the loop always returns


class Navigator:
    """Drives the routes of a :class:`NavigationConfig` (control law: module docstring).

    ``start(goal, speed_limit_mps)`` sets the goal ("stairs", "elevator" or "home") and the
    speed limit (m/s, the visitor's class speed); ``step(base, now, clearance_m)`` gives
    one velocity request per estimate; ``stop()`` drops the goal (then steps are "idle").
    """

    def __init__(self, config: NavigationConfig) -> None:
        self.config = config
        self._goal: str | None = None
        self._speed_limit = 0.0
        self._final_yaw = 0.0
        self._waypoints: list[tuple[float, float]] = []
        self._path: _Path | None = None
        self._skipped = 0  # leading waypoints dropped: the robot was already there
        self._segment = 0
        self._final = False
        self._last_now: float | None = None
        self._v = (0.0, 0.0)  # last commanded velocity, world frame
        # the waypoints of route _trail_goal passed since the robot left home: the way
        # back, reversed (and where a new start of that route carries on from)
        self._trail: list[tuple[float, float]] = []
        self._trail_goal: str | None = None
        self._trail_at_start: list[tuple[float, float]] = []
        self._resume = 0  # waypoints of the route already passed when it was started

    @property
    def goal(self) -> str | None:
        """The goal being driven to, or None."""
        return self._goal

    def start(self, goal: str, speed_limit_mps: float) -> None:
        """Drive to ``goal`` at no more than ``speed_limit_mps`` (and ``max_speed_mps``);
        replaces any goal (the speed carries on from the last command, so a new goal
        mid-drive has no jump).

        A route started again (after :meth:`stop`, or part of the way home) carries on
        from the waypoints it had passed; home goes back by them, reversed."""
        if goal not in GOALS:
            raise ValueError(f"unknown goal {goal!r}: expected one of {', '.join(GOALS)}")
        if not math.isfinite(speed_limit_mps):
            raise ValueError(f"speed limit {speed_limit_mps!r} is not a finite number")
        if goal == "home":
            home = self.config.home_pose()
            self._trail_at_start = list(self._trail)
            self._waypoints = [*reversed(self._trail), (float(home.x), float(home.y))]
            self._final_yaw = home.yaw
            self._resume = 0
        else:
            self._waypoints, self._final_yaw = self.config.route(goal)
            if self._trail_goal != goal:
                self._trail, self._trail_goal = [], goal
            self._resume = min(len(self._trail), len(self._waypoints) - 1)
        self._goal = goal
        self._speed_limit = min(self.config.max_speed_mps, max(0.0, float(speed_limit_mps)))
        self._path = None  # built at the next step, from where the robot is then
        self._segment = 0
        self._final = False

    def stop(self) -> None:
        """Drop the goal; the next steps are "idle" and a new start ramps up from zero.
        The way back home is kept."""
        self._goal = None
        self._path = None
        self._v = (0.0, 0.0)

    # -- the controller ------------------------------------------------------------------
    def step(self, base: BaseState, now: float, clearance_m: float | None) -> NavStep:
        """One velocity request from the base's pose at time ``now`` and the free distance
        ahead ``clearance_m`` (None: nothing seen; NaN counts as no clearance)."""
        dt = 0.0 if self._last_now is None else min(MAX_DT_S, max(0.0, now - self._last_now))
        self._last_now = now
        if self._goal is None:
            self._v = (0.0, 0.0)
            return NavStep(ZERO_VELOCITY, "idle", 0.0)
        cfg = self.config
        pose = base.pose
        p = (pose.x, pose.y)
        if not (math.isfinite(pose.x) and math.isfinite(pose.y) and math.isfinite(pose.yaw)):
            self._v = (0.0, 0.0)  # no pose, no driving (a driver's fault)
            return NavStep(ZERO_VELOCITY, "blocked", math.inf)
        if self._path is None:
            self._path = self._build_path(p)
        path = self._path
        self._segment, s, q = path.locate(p, self._segment)
        remaining = (path.total - s) + math.dist(p, q)
        goal = path.points[-1]
        to_goal = math.dist(p, goal)
        tol = cfg.goal_tolerance_m
        if self._final and remaining > 2.0 * tol:
            self._final = False
        elif remaining <= tol:
            self._final = True
        self._update_trail(arrived=False)

        accel = cfg.max_accel_mps2
        speed_prev = math.hypot(*self._v)
        yaw_error_final = _wrap(self._final_yaw - pose.yaw)
        if (
            self._final
            and to_goal <= tol
            and speed_prev <= accel * dt + 1e-12
            and abs(yaw_error_final) <= math.radians(cfg.yaw_tolerance_deg)
        ):
            self._v = (0.0, 0.0)
            self._update_trail(arrived=True)
            return NavStep(ZERO_VELOCITY, "arrived", to_goal)

        if clearance_m is not None and math.isnan(clearance_m):
            clearance_m = 0.0  # an unknown clearance is no clearance
        factor = 1.0
        if clearance_m is not None and clearance_m < cfg.slow_distance_m:
            factor = max(0.0, clearance_m - cfg.stop_distance_m) / (
                cfg.slow_distance_m - cfg.stop_distance_m
            )
        cap = factor * self._speed_limit
        if clearance_m is not None and (
            clearance_m <= cfg.stop_distance_m or cap < HELD_MPS <= self._speed_limit
        ):
            self._v = (0.0, 0.0)
            return NavStep(ZERO_VELOCITY, "blocked", remaining)

        if self._final:
            target, distance, yaw_ref = goal, to_goal, self._final_yaw
        else:
            target, distance = path.point_at(s + cfg.lookahead_m), remaining
            yaw_ref = math.atan2(target[1] - p[1], target[0] - p[0])
        ux, uy = target[0] - p[0], target[1] - p[1]
        norm = math.hypot(ux, uy)
        if norm < 1e-9:
            ux, uy, yaw_ref = 0.0, 0.0, (self._final_yaw if self._final else pose.yaw)
        else:
            ux, uy = ux / norm, uy / norm
        yaw_error = _wrap(yaw_ref - pose.yaw)
        heading = 1.0 if self._final else max(0.0, math.cos(yaw_error)) ** 2
        speed = min(cap, math.sqrt(2.0 * accel * distance), POSITION_GAIN * distance) * heading

        # acceleration limit on the world-frame command, then the hard cap
        dvx, dvy = speed * ux - self._v[0], speed * uy - self._v[1]
        change = math.hypot(dvx, dvy)
        if change > accel * dt:
            scale = accel * dt / change
            dvx, dvy = dvx * scale, dvy * scale
        vx, vy = self._v[0] + dvx, self._v[1] + dvy
        planar = math.hypot(vx, vy)
        if planar > cap:
            vx, vy = (vx * cap / planar, vy * cap / planar) if planar > 0 else (0.0, 0.0)
        self._v = (vx, vy)

        omega = max(-cfg.max_omega_radps, min(cfg.max_omega_radps, YAW_GAIN * yaw_error))
        c, sn = math.cos(pose.yaw), math.sin(pose.yaw)
        velocity = Velocity(c * vx + sn * vy, -sn * vx + c * vy, omega)
        return NavStep(velocity, "driving", remaining)

    # -- bookkeeping -----------------------------------------------------------------------
    def _build_path(self, p: tuple[float, float]) -> _Path:
        """The robot's position, then the waypoints (those passed before and leading ones
        it is already at dropped)."""
        waypoints = self._waypoints
        skip = self._resume
        while skip < len(waypoints) - 1 and (
            math.dist(p, waypoints[skip]) <= self.config.goal_tolerance_m
        ):
            skip += 1
        self._skipped = skip
        return _Path([p, *waypoints[skip:]])

    def _update_trail(self, arrived: bool) -> None:
        """The waypoints passed: on a route out they are the way back; on the way home
        the ones passed are taken off it."""
        passed = len(self._waypoints) if arrived else self._skipped + self._segment
        if self._goal == "home":
            keep = max(0, len(self._trail_at_start) - passed)
            self._trail = self._trail_at_start[:keep]
            if arrived:
                self._trail_goal = None
        else:
            self._trail = self._waypoints[:passed]
