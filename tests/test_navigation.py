"""The navigator (behaviors/navigation.py) in a kinematic loop: pose += R(yaw) v dt at 10 Hz."""

from __future__ import annotations

import dataclasses
import itertools
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import pytest

from robotapp.behaviors.navigation import HELD_MPS, NavigationConfig, Navigator, NavStep
from robotapp.common.types import BaseState, Pose2D, Velocity
from robotapp.runtime.config import ConfigError, config_from_dict
from robotapp.runtime.governor import MotionConfig, limit

DT = 0.1
ROBOT_RADIUS = 0.225  # Robotino 3


@dataclass
class Run:
    """What a drive recorded, one entry per step."""

    poses: list[Pose2D] = field(default_factory=list)
    steps: list[NavStep] = field(default_factory=list)
    world_v: list[tuple[float, float]] = field(default_factory=list)  # commanded, world frame
    clearances: list[float | None] = field(default_factory=list)
    t: float = 0.0

    @property
    def pose(self) -> Pose2D:
        return self.poses[-1]

    @property
    def status(self) -> str:
        return self.steps[-1].status


def drive(
    nav: Navigator,
    pose: Pose2D,
    max_steps: int = 600,
    clearance: Callable[[Pose2D, float], float | None] | None = None,
    governor: MotionConfig | None = None,
    t0: float = 0.0,
    until: Callable[[Run], bool] | None = None,
) -> Run:
    """Step the navigator and integrate its command until it arrives (or ``until``)."""
    run = Run(poses=[pose], t=t0)
    sent = Velocity()
    for _ in range(max_steps):
        c = clearance(pose, run.t) if clearance else None
        step = nav.step(BaseState(run.t, pose, Velocity()), run.t, c)
        v = step.velocity
        cos, sin = math.cos(pose.yaw), math.sin(pose.yaw)
        run.steps.append(step)
        run.clearances.append(c)
        run.world_v.append((cos * v.vx - sin * v.vy, sin * v.vx + cos * v.vy))
        if governor is not None:
            v = sent = limit(v, sent, governor)
        pose = Pose2D(
            pose.x + (cos * v.vx - sin * v.vy) * DT,
            pose.y + (sin * v.vx + cos * v.vy) * DT,
            pose.yaw + v.omega * DT,
        )
        run.poses.append(pose)
        run.t += DT
        if until is not None and until(run):
            break
        if until is None and step.status == "arrived":
            break
    if governor is not None:  # let the governor's ramp bring the base to rest
        while not sent.is_zero():
            sent = limit(Velocity(), sent, governor)
            cos, sin = math.cos(pose.yaw), math.sin(pose.yaw)
            pose = Pose2D(
                pose.x + (cos * sent.vx - sin * sent.vy) * DT,
                pose.y + (sin * sent.vx + cos * sent.vy) * DT,
                pose.yaw + sent.omega * DT,
            )
        run.poses.append(pose)
    return run


def yaw_error(a: float, b: float) -> float:
    return abs((a - b + math.pi) % (2 * math.pi) - math.pi)


def assert_at(pose: Pose2D, xy: tuple[float, float], yaw: float, cfg: NavigationConfig) -> None:
    assert math.dist((pose.x, pose.y), xy) <= cfg.goal_tolerance_m, (pose, xy)
    assert yaw_error(pose.yaw, yaw) <= math.radians(cfg.yaw_tolerance_deg) + 1e-9, (pose, yaw)


def assert_limits(run: Run, speed_limit: float, cfg: NavigationConfig) -> None:
    """Speed, acceleration (world frame, from one command to the next) and turn rate."""
    previous = (0.0, 0.0)
    for (vx, vy), step in zip(run.world_v, run.steps, strict=True):
        assert math.hypot(vx, vy) <= speed_limit + 1e-9
        assert math.hypot(vx - previous[0], vy - previous[1]) <= cfg.max_accel_mps2 * DT + 1e-9
        assert abs(step.velocity.omega) <= cfg.max_omega_radps + 1e-9
        assert step.velocity.is_finite()
        previous = (vx, vy)


def inside_corridor(run: Run, half_width: float = 2.0) -> bool:
    """The bundled scenarios' corridors are 4-5 m wide: the body stays off the walls."""
    return all(abs(p.y) + ROBOT_RADIUS < half_width and p.x > -1.5 for p in run.poses)


# -- goals ---------------------------------------------------------------------------------


@pytest.mark.parametrize("goal", ["stairs", "elevator"])
@pytest.mark.parametrize("speed", [0.3, 0.6])
def test_reaches_each_goal_and_returns_home(goal: str, speed: float) -> None:
    cfg = NavigationConfig()
    nav = Navigator(cfg)
    home = cfg.home_pose()
    nav.start(goal, speed)
    assert nav.goal == goal
    out = drive(nav, home)
    assert out.status == "arrived"
    waypoints, final_yaw = cfg.route(goal)
    assert_at(out.pose, waypoints[-1], final_yaw, cfg)
    assert_limits(out, speed, cfg)
    assert inside_corridor(out)
    # it went by the route's waypoints, not straight to the goal
    assert min(math.dist((p.x, p.y), waypoints[0]) for p in out.poses) < 0.3
    # once there it stays there
    for _ in range(3):
        assert nav.step(BaseState(0, out.pose, Velocity()), out.t, None).velocity.is_zero()

    nav.start("home", speed)
    back = drive(nav, out.pose, t0=out.t)
    assert back.status == "arrived"
    assert_at(back.pose, (home.x, home.y), home.yaw, cfg)
    assert_limits(back, speed, cfg)
    assert inside_corridor(back)
    # the way back is the route reversed
    assert min(math.dist((p.x, p.y), waypoints[0]) for p in back.poses) < 0.3
    # it took about as long as the route's length allows (no dawdling, no shortcut)
    length = math.dist((0, 0), waypoints[0]) + sum(
        math.dist(a, b) for a, b in itertools.pairwise(waypoints)
    )
    assert length / speed < len(out.steps) * DT < length / speed + 8.0


def test_drives_forward_facing_its_direction_of_travel() -> None:
    cfg = NavigationConfig()
    nav = Navigator(cfg)
    nav.start("stairs", 0.6)
    run = drive(nav, Pose2D())
    moving = [
        (p, v)
        for p, v, s in zip(run.poses, run.world_v, run.steps, strict=False)
        if math.hypot(*v) > 0.3 and s.remaining_m > cfg.lookahead_m
    ]
    assert len(moving) > 20
    for pose, (vx, vy) in moving:
        # the camera looks forward: translation within 45 degrees of the heading
        assert yaw_error(math.atan2(vy, vx), pose.yaw) < math.radians(45)


def test_arrives_with_the_governor_in_the_loop() -> None:
    """The governor clamps and ramps what the navigator asks for; the robot still comes
    to rest within the tolerance."""
    cfg = NavigationConfig()
    motion = MotionConfig()
    for goal in ("stairs", "elevator", "home"):
        nav = Navigator(cfg)
        start = Pose2D(3.5, 1.1, math.radians(90)) if goal == "home" else Pose2D()
        nav.start(goal, 0.6)
        run = drive(nav, start, governor=motion)
        assert run.steps[-1].status == "arrived"
        if goal == "home":
            xy, yaw = (0.0, 0.0), 0.0
        else:
            (*_, xy), yaw = cfg.route(goal)
        assert_at(run.pose, xy, yaw, cfg)


def test_home_without_a_route_goes_straight_home_and_from_midway_the_way_it_came() -> None:
    cfg = NavigationConfig()
    nav = Navigator(cfg)
    nav.start("home", 0.5)
    run = drive(nav, Pose2D(1.5, -0.5, 2.0))
    assert run.status == "arrived"
    assert_at(run.pose, (0.0, 0.0), 0.0, cfg)
    # straight: never farther from the line to home than the start was
    assert all(p.x < 1.6 and -0.6 < p.y < 0.1 for p in run.poses)

    # stopped on the first leg (before the first waypoint): straight home again
    nav.start("stairs", 0.5)
    part = drive(nav, run.pose, t0=run.t, max_steps=12)
    assert part.status == "driving" and nav.goal == "stairs"
    nav.stop()
    assert nav.goal is None
    idle = nav.step(BaseState(0, part.pose, Velocity()), part.t, None)
    assert idle.status == "idle" and idle.velocity.is_zero()
    nav.start("home", 0.5)
    first = nav.step(BaseState(0, part.pose, Velocity()), part.t + DT, None)
    assert first.remaining_m == pytest.approx(math.hypot(part.pose.x, part.pose.y), abs=1e-6)

    # past the first waypoint: home by way of it
    nav.start("stairs", 0.5)
    wp = cfg.stairs_route[0]
    part = drive(
        nav,
        part.pose,
        t0=part.t,
        until=lambda r: r.pose.x > wp[0] + 0.5,
    )
    # stopped there and started again: it carries on, not back to the first waypoint
    nav.stop()
    nav.start("stairs", 0.5)
    goal_xy = tuple(cfg.stairs_route[-1])
    again = nav.step(BaseState(0, part.pose, Velocity()), part.t + DT, None)
    here = (part.pose.x, part.pose.y)
    assert again.remaining_m == pytest.approx(math.dist(here, goal_xy), abs=1e-6)
    nav.start("home", 0.5)
    back = drive(nav, part.pose, t0=part.t)
    assert back.status == "arrived"
    assert min(math.dist((p.x, p.y), wp) for p in back.poses) < 0.3
    # home again: the next trip starts the route from its beginning
    nav.start("stairs", 0.5)
    fresh = nav.step(BaseState(0, back.pose, Velocity()), back.t + DT, None)
    assert fresh.remaining_m == pytest.approx(
        math.dist((back.pose.x, back.pose.y), wp) + math.dist(wp, goal_xy), abs=1e-6
    )


def test_a_lower_speed_limit_takes_effect_at_once() -> None:
    cfg = NavigationConfig(stairs_route=[[8.0, 0.0]], stairs_yaw_deg=0.0)
    nav = Navigator(cfg)
    nav.start("stairs", 0.6)
    fast = drive(nav, Pose2D(), until=lambda r: math.hypot(*r.world_v[-1]) > 0.59)
    nav.start("stairs", 0.2)
    slow = drive(nav, fast.pose, t0=fast.t, max_steps=5)
    assert all(math.hypot(*v) <= 0.2 + 1e-9 for v in slow.world_v)


def test_rejects_unknown_goals_and_speeds() -> None:
    nav = Navigator(NavigationConfig())
    with pytest.raises(ValueError, match="unknown goal"):
        nav.start("cafeteria", 0.5)
    with pytest.raises(ValueError, match="finite"):
        nav.start("stairs", math.nan)
    assert nav.goal is None
    assert nav.step(BaseState(0, Pose2D(), Velocity()), 0.0, None).status == "idle"
    nav.start("stairs", 0.5)
    lost = nav.step(BaseState(0, Pose2D(math.nan, 0.0, 0.0), Velocity()), 0.1, None)
    assert lost.status == "blocked" and lost.velocity.is_zero()
    assert nav.step(BaseState(0, Pose2D(), Velocity()), 0.2, None).status == "driving"


def _segment_distance(p: tuple[float, float], a: tuple[float, float], b: tuple[float, float]):
    ax, ay = a
    dx, dy = b[0] - ax, b[1] - ay
    t = ((p[0] - ax) * dx + (p[1] - ay) * dy) / (dx * dx + dy * dy)
    t = min(1.0, max(0.0, t))
    return math.dist(p, (ax + t * dx, ay + t * dy))


def _box_corners(box) -> list[tuple[float, float]]:  # a BoxSpec
    (cx, cy), (sx, sy, _), yaw = box.center, box.size, box.yaw
    c, s = math.cos(yaw), math.sin(yaw)
    return [
        (cx + c * u - s * v, cy + s * u + c * v)
        for u, v in ((sx / 2, sy / 2), (-sx / 2, sy / 2), (-sx / 2, -sy / 2), (sx / 2, -sy / 2))
    ]


@pytest.mark.parametrize(
    "scenario", sorted((Path(__file__).parents[1] / "config" / "scenarios").glob("*.toml"))
)
def test_the_default_routes_keep_clear_of_the_bundled_worlds(scenario: Path) -> None:
    """Walls and furniture never block the default routes: driving, they stay more than
    0.6 m from the base's centre (outside the 0.35 m clearance corridor to either side),
    and at a goal, where the robot turns on the spot, farther than the stop distance
    plus 0.2 m in every direction."""
    from robotapp.world.scenario import load_scenario

    world = load_scenario(scenario)
    cfg = NavigationConfig()
    edges = [(w.start, w.end) for w in world.walls]
    for box in world.boxes:
        corners = _box_corners(box)
        edges += list(itertools.pairwise([*corners, corners[0]]))
    start = Pose2D(*world.robot.start)
    assert start == Pose2D(0.0, 0.0, 0.0)  # the routes are in this odometry frame
    for goal in ("stairs", "elevator"):
        nav = Navigator(cfg)
        nav.start(goal, 0.6)
        out = drive(nav, start)
        nav.start("home", 0.6)
        back = drive(nav, out.pose, t0=out.t)
        assert out.status == back.status == "arrived"

        def nearest(pose: Pose2D) -> float:
            return min(_segment_distance((pose.x, pose.y), a, b) for a, b in edges)

        assert min(nearest(p) for p in out.poses + back.poses) > 0.6, goal
        assert nearest(out.pose) > cfg.stop_distance_m + 0.2, goal


# -- obstacles -----------------------------------------------------------------------------


def obstacle_at(x: float, y: float, present: Callable[[float], bool], half_width: float = 0.35):
    """The clearance a point obstacle gives: its distance ahead when it is in the corridor."""

    def clearance(pose: Pose2D, t: float) -> float | None:
        if not present(t):
            return None
        dx, dy = x - pose.x, y - pose.y
        ahead = math.cos(pose.yaw) * dx + math.sin(pose.yaw) * dy
        side = -math.sin(pose.yaw) * dx + math.cos(pose.yaw) * dy
        return ahead if ahead > 0 and abs(side) <= half_width else None

    return clearance


def test_slows_and_stops_for_an_obstacle_and_goes_on_when_clear() -> None:
    cfg = NavigationConfig(stairs_route=[[6.0, 0.0]], stairs_yaw_deg=0.0)
    nav = Navigator(cfg)
    speed = 0.5
    nav.start("stairs", speed)
    clear_at = 12.0
    obstacle = obstacle_at(3.0, 0.1, lambda t: t < clear_at)
    run = drive(nav, Pose2D(), clearance=obstacle, max_steps=400)
    assert run.status == "arrived"
    assert_at(run.pose, (6.0, 0.0), 0.0, cfg)
    assert_limits(run, speed, cfg)  # braking is gentle here: the obstacle is seen far off

    statuses = [s.status for s in run.steps]
    assert "blocked" in statuses
    for c, v, step in zip(run.clearances, run.world_v, run.steps, strict=True):
        v_abs = math.hypot(*v)
        if c is not None and c < cfg.slow_distance_m:
            f = (c - cfg.stop_distance_m) / (cfg.slow_distance_m - cfg.stop_distance_m)
            assert v_abs <= max(0.0, f) * speed + 1e-9  # scaled down linearly
        if step.status == "blocked":
            assert step.velocity.is_zero()
    # it never came closer than the stop distance, and waited for the obstacle
    assert min(c for c in run.clearances if c is not None) > cfg.stop_distance_m
    blocked_at = [k * DT for k, s in enumerate(statuses) if s == "blocked"]
    assert blocked_at[-1] == pytest.approx(clear_at - DT, abs=DT + 1e-6)
    x_blocked = run.poses[statuses.index("blocked")].x
    assert 3.0 - 0.55 < x_blocked < 3.0 - cfg.stop_distance_m
    # it went on when clear (ramping up from standstill)
    assert run.t > clear_at


def test_someone_stepping_in_close_blocks_at_once() -> None:
    cfg = NavigationConfig(stairs_route=[[6.0, 0.0]], stairs_yaw_deg=0.0)
    nav = Navigator(cfg)
    nav.start("stairs", 0.6)
    cruising = drive(nav, Pose2D(), until=lambda r: math.hypot(*r.world_v[-1]) > 0.59)
    p = cruising.pose
    step = nav.step(BaseState(0, p, Velocity()), cruising.t, cfg.stop_distance_m - 0.05)
    assert step.status == "blocked" and step.velocity.is_zero()
    # closer than slow_distance: an immediate cut to the scaled speed, no ramp
    nav.start("stairs", 0.6)
    step = nav.step(BaseState(0, p, Velocity()), cruising.t + DT, 0.85)
    assert step.status == "driving"
    assert math.hypot(step.velocity.vx, step.velocity.vy) <= 0.3 + 1e-9
    # an unknown clearance is no clearance
    assert nav.step(BaseState(0, p, Velocity()), cruising.t + 2 * DT, math.nan).status == (
        "blocked"
    )
    # the ramp starts from zero again after a block
    step = nav.step(BaseState(0, p, Velocity()), cruising.t + 3 * DT, None)
    assert math.hypot(step.velocity.vx, step.velocity.vy) <= cfg.max_accel_mps2 * DT + 1e-9


def test_an_obstacle_holding_the_robot_counts_as_blocked() -> None:
    cfg = NavigationConfig()
    nav = Navigator(cfg)
    speed = 0.5
    nav.start("stairs", speed)
    factor = 0.5 * HELD_MPS / speed  # the obstacle caps the speed at HELD_MPS / 2
    held = cfg.stop_distance_m + factor * (cfg.slow_distance_m - cfg.stop_distance_m)
    assert nav.step(BaseState(0, Pose2D(), Velocity()), 0.0, held).status == "blocked"
    # a robot told to stand (speed limit 0) is not "blocked" by what it sees
    nav.start("stairs", 0.0)
    assert nav.step(BaseState(0, Pose2D(), Velocity()), 0.1, 1.0).status == "driving"


# -- configuration ---------------------------------------------------------------------------


def test_default_routes_are_valid_config() -> None:
    config = config_from_dict({}, Path("x.toml"))
    assert config.navigation == NavigationConfig()
    custom = config_from_dict(
        {
            "navigation": {
                "stairs_route": [[1, 2], [3.5, 2]],
                "home_x_m": 1,
                "home_y_m": 0,
                "home_yaw_deg": 90,
            }
        },
        Path("x.toml"),
    )
    assert custom.navigation.stairs_route == [[1.0, 2.0], [3.5, 2.0]]
    assert custom.navigation.route("stairs")[0][-1] == (3.5, 2.0)
    assert custom.navigation.home_pose() == Pose2D(1.0, 0.0, math.pi / 2)  # degrees in


def test_the_old_home_list_is_an_unknown_key_naming_the_new_ones() -> None:
    with pytest.raises(ConfigError) as info:
        config_from_dict({"navigation": {"home": [1, 0, 90]}}, Path("x.toml"))
    message = str(info.value)
    assert "unknown key 'home'" in message
    assert all(k in message for k in ("home_x_m", "home_y_m", "home_yaw_deg"))


def test_a_home_away_from_the_origin_is_reached_at_its_heading_in_degrees() -> None:
    cfg = NavigationConfig(home_x_m=0.3, home_y_m=-0.2, home_yaw_deg=30.0)
    nav = Navigator(cfg)
    nav.start("home", 0.4)
    back = drive(nav, Pose2D(0.0, 0.0, 0.0))
    assert back.status == "arrived"
    assert_at(back.pose, (0.3, -0.2), math.radians(30.0), cfg)


@pytest.mark.parametrize(
    ("key", "value", "problem"),
    [
        ("stairs_route", [], "empty"),
        ("stairs_route", [[1.0, 2.0], [3.0]], "waypoint 1"),
        ("elevator_route", [[1.0, 2.0, 3.0]], "waypoint 0"),
        ("elevator_route", [1.0, 2.0], "list"),
        ("elevator_route", [["a", 2.0]], "list"),
        ("stairs_route", [[1.0, math.inf]], "list"),
        ("home_yaw_deg", 270.0, "<= 180.0"),
        ("slow_distance_m", 0.3, "greater than stop_distance_m"),
    ],
)
def test_a_bad_route_is_a_config_error_naming_section_and_key(
    key: str, value: object, problem: str
) -> None:
    with pytest.raises(ConfigError) as info:
        config_from_dict({"navigation": {key: value}}, Path("x.toml"))
    message = str(info.value)
    assert message.startswith("x.toml: [navigation] ")
    assert key in message and problem in message


def test_a_bad_route_from_the_command_line_names_the_argument() -> None:
    with pytest.raises(ConfigError, match=r"^--set navigation.stairs_route=\[\]: \[navigation\]"):
        config_from_dict({}, Path("x.toml"), ["navigation.stairs_route=[]"])


def test_the_dataclass_checks_routes_itself() -> None:
    with pytest.raises(ValueError, match="elevator_route"):
        NavigationConfig(elevator_route=[[0.0, math.nan]])
    with pytest.raises(ValueError, match="stairs_route"):
        dataclasses.replace(NavigationConfig(), stairs_route=[])
