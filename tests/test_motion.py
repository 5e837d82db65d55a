"""People and open-loop robot motion: paths walked at speed, appearing and leaving on time,
stay / leave / follow_robot, swaying while standing, gait phase, determinism."""

from __future__ import annotations

import math
from collections.abc import Callable
from itertools import pairwise
from pathlib import Path

import pytest

from robotapp.common.types import Pose2D
from robotapp.world.motion import (
    FOLLOW_DISTANCE_M,
    PeopleMotion,
    gait_phase,
    person_variant,
    robot_pose_open_loop,
    stride_length,
)
from robotapp.world.scenario import load_scenario
from robotapp.world.spec import PersonSpec, PersonState, RobotSpec, Scenario

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "config" / "scenarios"
FPS = 15.0
STILL = Pose2D(0.0, 0.0, 0.0)


def scenario(*people: PersonSpec, seed: int = 0, robot: RobotSpec | None = None) -> Scenario:
    return Scenario(
        name="t", duration_s=60.0, seed=seed, robot=robot or RobotSpec(), people=tuple(people)
    )


def person(**kwargs: object) -> PersonSpec:
    values: dict[str, object] = {
        "id": 1,
        "cls": "pedestrian",
        "path": ((0.0, 0.0), (4.0, 0.0), (4.0, 3.0)),
        "speed_mps": 1.0,
    }
    values.update(kwargs)
    return PersonSpec(**values)  # type: ignore[arg-type]


def run(
    motion: PeopleMotion,
    until: float,
    robot: Callable[[float], Pose2D] = lambda t: STILL,
    since: float = 0.0,
) -> list[tuple[float, list[PersonState]]]:
    """Step ``motion`` at FPS from ``since`` to ``until`` (inclusive)."""
    frames = []
    k0 = round(since * FPS)
    for k in range(k0, round(until * FPS) + 1):
        t = k / FPS
        frames.append((t, motion.step(t, robot(t))))
    return frames


def only(states: list[PersonState]) -> PersonState:
    assert len(states) == 1, states
    return states[0]


def angle_diff(a: float, b: float) -> float:
    return abs(math.atan2(math.sin(a - b), math.cos(a - b)))


# -- walking a path ----------------------------------------------------------------


def test_person_walks_the_path_at_speed_facing_the_motion() -> None:
    motion = PeopleMotion(scenario(person(speed_mps=0.8)))
    for t, (x, y, heading) in [
        (0.0, (0.0, 0.0, 0.0)),
        (2.5, (2.0, 0.0, 0.0)),
        (5.0 + 1.0 / 0.8, (4.0, 1.0, math.pi / 2)),
        (5.0 + 2.5 / 0.8, (4.0, 2.5, math.pi / 2)),
    ]:
        state = only(motion.step(t, STILL))
        assert (state.x, state.y) == pytest.approx((x, y), abs=1e-9)
        assert angle_diff(state.heading, heading) < 1e-9
        assert state.speed == 0.8
        assert (state.id, state.cls, state.height_m) == (1, "pedestrian", 1.75)


def test_heading_turns_smoothly_at_a_corner() -> None:
    frames = run(PeopleMotion(scenario(person())), until=7.0)
    headings = [only(states).heading for _, states in frames]
    steps = [angle_diff(a, b) for a, b in pairwise(headings)]
    assert max(steps) < math.radians(50)  # a 90 degree corner spread over ~0.3 s
    assert angle_diff(headings[0], 0.0) < 1e-9 and angle_diff(headings[-1], math.pi / 2) < 0.2


def test_person_appears_at_start_s_at_the_first_waypoint() -> None:
    motion = PeopleMotion(scenario(person(start_s=2.0)))
    assert motion.step(0.0, STILL) == []
    assert motion.step(1.999, STILL) == []
    state = only(motion.step(2.0, STILL))
    assert (state.x, state.y) == (0.0, 0.0)
    assert only(motion.step(3.0, STILL)).x == pytest.approx(1.0)


def test_end_s_removes_the_person() -> None:
    motion = PeopleMotion(scenario(person(start_s=1.0, end_s=3.0)))
    assert len(motion.step(2.99, STILL)) == 1
    assert motion.step(3.0, STILL) == []
    assert motion.step(10.0, STILL) == []


def test_end_s_removes_a_staying_person_too() -> None:
    motion = PeopleMotion(scenario(person(path=((0.0, 0.0), (1.0, 0.0)), end_s=20.0)))
    assert len(motion.step(19.9, STILL)) == 1
    assert motion.step(20.0, STILL) == []


def test_leave_removes_after_wait_at_the_end() -> None:
    spec = person(path=((0.0, 0.0), (2.0, 0.0)), wait_s=1.5, then="leave")
    motion = PeopleMotion(scenario(spec))
    assert only(motion.step(2.5, STILL)).speed == 0.0  # arrived at 2 s, waiting
    assert only(motion.step(3.45, STILL)).x == pytest.approx(2.0, abs=0.05)
    assert motion.step(3.5, STILL) == []
    assert motion.step(30.0, STILL) == []


def test_leave_without_wait_removes_on_arrival() -> None:
    motion = PeopleMotion(scenario(person(path=((0.0, 0.0), (2.0, 0.0)), then="leave")))
    assert len(motion.step(1.99, STILL)) == 1
    assert motion.step(2.0, STILL) == []


def test_stay_keeps_them_near_the_last_waypoint_swaying_a_little() -> None:
    spec = person(path=((0.0, 0.0), (4.0, 0.0), (4.0, 3.0)), then="stay")
    frames = run(PeopleMotion(scenario(spec)), until=60.0, since=7.0)
    states = [only(s) for _, s in frames]
    assert all(math.hypot(s.x - 4.0, s.y - 3.0) <= 0.1 for s in states)
    deviations = [angle_diff(s.heading, math.pi / 2) for s in states]
    assert max(deviations) <= math.radians(10.0) + 1e-9
    assert max(deviations) > math.radians(3.0)  # they do turn a little
    assert {s.speed for s in states} == {0.0}
    assert max(abs(s.x - states[0].x) + abs(s.y - states[0].y) for s in states) > 0.005


def test_standing_still_person_stays_there_modulo_sway() -> None:
    spec = person(path=((3.0, 1.0), (3.0, 1.0)), speed_mps=0.0, start_s=1.0)
    frames = run(PeopleMotion(scenario(spec)), until=40.0)
    states = [only(s) for t, s in frames if t >= 1.0]
    assert len(states) == len(frames) - round(1.0 * FPS)
    assert (states[0].x, states[0].y) == (3.0, 1.0)  # sway starts at zero
    assert all(abs(s.x - 3.0) <= 0.03 + 1e-12 and abs(s.y - 1.0) <= 0.02 + 1e-12 for s in states)
    # facing the robot's start position, within the sway
    facing = math.atan2(-1.0, -3.0)
    assert all(angle_diff(s.heading, facing) <= math.radians(10.0) + 1e-9 for s in states)
    assert {s.speed for s in states} == {0.0}
    assert len({s.gait_phase for s in states}) == 1


def test_single_point_with_speed_zero_stands_still() -> None:
    motion = PeopleMotion(scenario(person(path=((2.0, 2.0),), speed_mps=0.0)))
    state = only(motion.step(0.0, STILL))
    assert (state.x, state.y, state.speed) == (2.0, 2.0, 0.0)


def test_time_must_not_go_backwards() -> None:
    motion = PeopleMotion(scenario(person()))
    motion.step(1.0, STILL)
    motion.step(1.0, STILL)
    with pytest.raises(ValueError, match="backwards"):
        motion.step(0.5, STILL)


# -- gait --------------------------------------------------------------------------


def test_gait_phase_is_distance_over_stride() -> None:
    assert stride_length(1.75) == pytest.approx(0.75 * 0.8 * 1.75)
    motion = PeopleMotion(scenario(person(speed_mps=1.0, height_m=1.6)))
    state = only(motion.step(2.3, STILL))
    assert state.gait_phase == pytest.approx((2.3 / (0.6 * 1.6)) % 1.0)
    assert gait_phase(0.96 * 3 + 0.24, 1.6) == pytest.approx(0.25)
    assert 0.0 <= gait_phase(0.96 * 1e6, 1.6) < 1.0


def test_gait_phase_in_range_and_constant_while_standing() -> None:
    spec = person(path=((0.0, 0.0), (3.0, 0.0)), speed_mps=1.2, wait_s=2.0)
    frames = run(PeopleMotion(scenario(spec)), until=20.0)
    states = [only(s) for _, s in frames]
    assert all(0.0 <= s.gait_phase < 1.0 for s in states)
    walking = [s.gait_phase for t, s in zip(frames, states, strict=True) if t[0] < 2.4]
    standing = [s.gait_phase for t, s in zip(frames, states, strict=True) if t[0] >= 2.5]
    assert len(set(walking)) > 10
    assert len(set(standing)) == 1
    assert standing[0] == pytest.approx((3.0 / stride_length(1.75)) % 1.0)


@pytest.mark.parametrize("path", sorted(SCENARIOS.glob("*.toml")), ids=lambda p: p.stem)
def test_examples_give_valid_states(path: Path) -> None:
    sc = load_scenario(path)
    motion = PeopleMotion(sc, open_loop=True)
    ids = {p.id for p in sc.people}
    for k in range(round(sc.duration_s * sc.fps)):
        t = k / sc.fps
        for s in motion.step(t, robot_pose_open_loop(sc.robot, t)):
            assert 0.0 <= s.gait_phase < 1.0
            assert s.id in ids and s.speed >= 0.0
            assert all(math.isfinite(v) for v in (s.x, s.y, s.heading, s.speed))


# -- follow_robot ------------------------------------------------------------------


def drive_3m(t: float) -> Pose2D:
    """Still until 1 s, then forward along x at 0.5 m/s for 3 m (until 7 s), then still."""
    return Pose2D(0.5 * min(max(t - 1.0, 0.0), 6.0), 0.0, 0.0)


FOLLOWER = person(path=((-2.2, 0.3), (-1.5, 0.1)), speed_mps=1.0, then="follow_robot")


def test_follow_robot_walks_behind_the_driving_robot_and_leaves_3s_after_it_stops() -> None:
    frames = dict(run(PeopleMotion(scenario(FOLLOWER)), until=12.0, robot=drive_3m))
    before = only(frames[round(0.9 * FPS) / FPS])
    assert math.hypot(before.x + 1.5, before.y - 0.1) < 0.05  # waits until the robot drives
    for t in (4.0, 5.0, 6.0, 7.0, 9.0):
        s = only(frames[round(t * FPS) / FPS])
        robot = drive_3m(t)
        assert s.x < robot.x  # behind
        assert math.hypot(robot.x - s.x, robot.y - s.y) == pytest.approx(
            FOLLOW_DISTANCE_M, abs=0.15
        )
        if t <= 7.0:
            assert s.speed == pytest.approx(0.5, abs=0.05)
            assert angle_diff(s.heading, 0.0) < math.radians(10)
    assert len(frames[round(9.8 * FPS) / FPS]) == 1
    assert all(frames[t] == [] for t in frames if t >= 10.01)


def test_follow_robot_stays_while_the_robot_never_drives() -> None:
    frames = run(PeopleMotion(scenario(FOLLOWER)), until=30.0)
    last = only(frames[-1][1])
    assert math.hypot(last.x + 1.5, last.y - 0.1) < 0.1 and last.speed == 0.0


def test_follow_robot_is_stay_in_open_loop() -> None:
    frames = run(PeopleMotion(scenario(FOLLOWER), open_loop=True), until=15.0, robot=drive_3m)
    states = [only(s) for _, s in frames]
    assert all(math.hypot(s.x + 1.5, s.y - 0.1) < 0.1 for s in states if s.speed == 0.0)
    assert math.hypot(states[-1].x + 1.5, states[-1].y - 0.1) < 0.1


def test_turning_in_place_is_not_driving() -> None:
    def turn(t: float) -> Pose2D:
        return Pose2D(0.0, 0.0, 0.5 * min(max(t - 1.0, 0.0), 4.0))

    frames = dict(run(PeopleMotion(scenario(FOLLOWER)), until=15.0, robot=turn))
    last = only(frames[15.0])
    assert math.hypot(last.x + 1.5, last.y - 0.1) < 0.1


def test_follower_in_front_ends_behind_a_robot_that_turns_and_drives_away() -> None:
    ahead = person(path=((4.0, 0.4), (1.6, 0.1)), speed_mps=1.0, then="follow_robot")

    def turn_and_go(t: float) -> Pose2D:
        if t < 4.0:
            return Pose2D(0.0, 0.0, math.pi / 2 * min(max(t - 2.0, 0.0), 2.0))
        return Pose2D(-0.5 * (t - 4.0), 0.0, math.pi)

    frames = dict(run(PeopleMotion(scenario(ahead)), until=12.0, robot=turn_and_go))
    robot, s = turn_and_go(12.0), only(frames[12.0])
    assert s.x > robot.x  # behind: the robot drives towards -x
    assert math.hypot(robot.x - s.x, robot.y - s.y) == pytest.approx(FOLLOW_DISTANCE_M, abs=0.15)
    assert angle_diff(s.heading, math.pi) < math.radians(10)
    assert all(
        math.hypot(p.x - turn_and_go(t).x, p.y) > 0.75 for t, st in frames.items() for p in st
    )


def test_robot_that_stopped_before_a_later_follower_does_not_release_them() -> None:
    late = person(
        id=2, path=((3.0, 2.0), (3.0, 2.0)), speed_mps=0.0, start_s=8.0, then="follow_robot"
    )
    frames = dict(run(PeopleMotion(scenario(late)), until=20.0, robot=drive_3m))
    assert len(frames[20.0]) == 1  # robot stopped at 7 s, before this person began to follow


def test_two_followers_keep_apart() -> None:
    second = person(id=2, path=((-2.6, -0.4), (-2.2, -0.3)), speed_mps=1.0, then="follow_robot")
    frames = dict(run(PeopleMotion(scenario(FOLLOWER, second)), until=9.0, robot=drive_3m))
    a, b = frames[6.0]
    assert math.hypot(a.x - b.x, a.y - b.y) > 0.5


# -- the robot ---------------------------------------------------------------------


def test_robot_pose_open_loop_follows_its_path_at_speed() -> None:
    robot = RobotSpec(
        start=(0.0, 0.0, 0.3), path=((2.0, 0.0), (2.0, 2.0)), speed_mps=0.5, start_s=1.0
    )
    assert robot_pose_open_loop(robot, 0.0) == Pose2D(0.0, 0.0, 0.3)
    assert robot_pose_open_loop(robot, 1.0) == Pose2D(0.0, 0.0, 0.3)
    pose = robot_pose_open_loop(robot, 3.0)
    assert (pose.x, pose.y, pose.yaw) == pytest.approx((1.0, 0.0, 0.0))
    pose = robot_pose_open_loop(robot, 6.0)
    assert (pose.x, pose.y, pose.yaw) == pytest.approx((2.0, 0.5, math.pi / 2))
    pose = robot_pose_open_loop(robot, 100.0)
    assert (pose.x, pose.y, pose.yaw) == pytest.approx((2.0, 2.0, math.pi / 2))


def test_robot_without_path_or_speed_stands_at_its_start() -> None:
    start = (1.0, 2.0, -0.5)
    assert robot_pose_open_loop(RobotSpec(start=start), 5.0) == Pose2D(*start)
    still = RobotSpec(start=start, path=((5.0, 5.0),), speed_mps=0.0)
    assert robot_pose_open_loop(still, 5.0) == Pose2D(*start)


def test_example_robot_drives_at_0_4() -> None:
    robot = load_scenario(SCENARIOS / "robot_drives_corridor.toml").robot
    a = robot_pose_open_loop(robot, robot.start_s + 1.0)
    b = robot_pose_open_loop(robot, robot.start_s + 3.0)
    assert math.hypot(b.x - a.x, b.y - a.y) == pytest.approx(0.8)


# -- determinism -------------------------------------------------------------------


def trace(path: Path, robot: Callable[[float], Pose2D] | None = None) -> list[list[PersonState]]:
    sc = load_scenario(path)
    motion = PeopleMotion(sc)
    pose = robot or (lambda t: robot_pose_open_loop(sc.robot, t))
    return [motion.step(k / sc.fps, pose(k / sc.fps)) for k in range(round(sc.duration_s * sc.fps))]


@pytest.mark.parametrize("name", ["crowded_corridor", "robot_drives_corridor", "two_visitors"])
def test_same_scenario_gives_identical_outputs(name: str) -> None:
    path = SCENARIOS / f"{name}.toml"
    robot = (
        (lambda t: Pose2D(0.4 * max(0.0, min(t - 10.0, 5.0)), 0.0, 0.0))
        if name == "two_visitors"
        else None
    )
    first, second = trace(path, robot), trace(path, robot)
    assert first == second
    assert any(first)


def test_variant_depends_on_seed_and_id_only() -> None:
    assert person_variant(3, 1) == person_variant(3, 1)
    assert len({person_variant(3, i) for i in range(1, 20)}) == 19
    assert person_variant(3, 1) != person_variant(4, 1)
    a = only(PeopleMotion(scenario(person(), seed=5)).step(0.0, STILL))
    b = only(PeopleMotion(scenario(person(), seed=6)).step(0.0, STILL))
    assert a.variant == person_variant(5, 1) != b.variant
