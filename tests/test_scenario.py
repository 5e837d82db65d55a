"""Scenario files: the examples load, every key of specs/scenario.md is accepted with its
defaults, and every kind of mistake raises ScenarioError naming the file and the key."""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from robotapp.common.classes import PERSON_CLASSES
from robotapp.world.scenario import ScenarioError, load_scenario, parse_scenario
from robotapp.world.spec import (
    THEN_CHOICES,
    BoxSpec,
    PersonSpec,
    RobotSpec,
    Scenario,
    SensorSpec,
    WallSpec,
)

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "config" / "scenarios"
EXPECTED_EXAMPLES = {
    "pedestrian_approaches",
    "wheelchair_approaches",
    "push_wheelchair_approaches",
    "crutches_approaches",
    "walker_approaches",
    "crossing_occlusion",
    "crowded_corridor",
    "robot_drives_corridor",
    "two_visitors",
}
HEAD = 'name = "t"\nduration_s = 10.0\n'


def write(tmp_path: Path, text: str, name: str = "bad.toml") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


# -- the shipped examples ----------------------------------------------------------


def test_all_expected_examples_exist() -> None:
    assert EXPECTED_EXAMPLES - {p.stem for p in SCENARIOS.glob("*.toml")} == set()


@pytest.mark.parametrize("path", sorted(SCENARIOS.glob("*.toml")), ids=lambda p: p.stem)
def test_example_scenario_loads(path: Path) -> None:
    scenario = load_scenario(path)
    assert scenario.name == path.stem
    assert scenario.source == str(path)
    assert scenario.fps == 15.0
    assert 10.0 <= scenario.duration_s <= 20.0
    assert scenario.walls and scenario.boxes and scenario.people


@pytest.mark.parametrize("cls", PERSON_CLASSES)
def test_each_class_approaches_alone_and_stays(cls: str) -> None:
    scenario = load_scenario(SCENARIOS / f"{cls}_approaches.toml")
    (person,) = scenario.people
    assert person.cls == cls and person.then == "stay"
    first, last = person.path[0], person.path[-1]
    assert 6.5 <= math.hypot(*first) <= 8.0
    assert 1.4 <= math.hypot(*last) <= 1.7


def test_two_visitors_both_follow_the_robot() -> None:
    people = load_scenario(SCENARIOS / "two_visitors.toml").people
    assert [p.then for p in people] == ["follow_robot", "follow_robot"]
    assert people[1].start_s == pytest.approx(8.0, abs=1.0)


def test_crowded_corridor_has_six_or_more_mixed_people() -> None:
    people = load_scenario(SCENARIOS / "crowded_corridor.toml").people
    assert len(people) >= 6
    assert len({p.cls for p in people}) >= 4


def test_robot_drives_corridor_drives_at_0_4() -> None:
    robot = load_scenario(SCENARIOS / "robot_drives_corridor.toml").robot
    assert robot.path and robot.speed_mps == 0.4


# -- defaults and every key --------------------------------------------------------


def test_minimal_file_gets_every_default(tmp_path: Path) -> None:
    path = write(tmp_path, 'name = "minimal"\nduration_s = 5\n', "minimal.toml")
    scenario = load_scenario(path)
    assert scenario == Scenario(name="minimal", duration_s=5.0, source=str(path))
    assert isinstance(scenario.duration_s, float)
    assert scenario.fps == 15.0 and scenario.seed == 0
    assert scenario.sensor == SensorSpec()
    assert scenario.sensor.width == 960 and scenario.sensor.height == 540
    assert scenario.sensor.fx == 540.686 and scenario.sensor.cx == 479.75
    assert scenario.sensor.mount_height_m == 1.0 and scenario.sensor.noise == "kinect2"
    assert scenario.sensor.min_range_m == 0.5 and scenario.sensor.max_range_m == 8.0
    assert scenario.robot == RobotSpec(start=(0.0, 0.0, 0.0), path=(), speed_mps=0.0, start_s=0.0)
    assert scenario.walls == scenario.boxes == scenario.people == ()


def test_minimal_tables_get_their_defaults(tmp_path: Path) -> None:
    text = HEAD + (
        "[sensor]\n[robot]\n"
        "[[walls]]\nfrom = [0, 1]\nto = [5, 1]\n"
        "[[boxes]]\ncenter = [2, -1]\nsize = [0.5, 0.5, 1]\n"
        '[[people]]\nclass = "walker"\npath = [[6, 1], [2, 0]]\nspeed_mps = 0.4\n'
        '[[people]]\nclass = "pedestrian"\npath = [[3, 0]]\nspeed_mps = 0\n'
    )
    scenario = load_scenario(write(tmp_path, text))
    assert scenario.sensor == SensorSpec() and scenario.robot == RobotSpec()
    assert scenario.walls == (WallSpec(start=(0.0, 1.0), end=(5.0, 1.0), height_m=2.5),)
    assert scenario.boxes == (BoxSpec(center=(2.0, -1.0), size=(0.5, 0.5, 1.0), yaw=0.0),)
    assert scenario.people == (
        PersonSpec(id=1, cls="walker", path=((6.0, 1.0), (2.0, 0.0)), speed_mps=0.4),
        PersonSpec(id=2, cls="pedestrian", path=((3.0, 0.0),), speed_mps=0.0),
    )
    walker = scenario.people[0]
    assert walker.start_s == 0.0 and walker.end_s is None and walker.wait_s == 0.0
    assert walker.height_m == 1.75 and walker.then == "stay"


EVERY_KEY = """
name = "every_key"
duration_s = 12.5
fps = 30
seed = 42

[sensor]
width = 512
height = 424
fx = 365.0
fy = 366.5
cx = 255.5
cy = 211.5
mount_height_m = 1.1
mount_pitch_deg = 10.0
mount_x_m = 0.05
min_range_m = 0.4
max_range_m = 6.0
noise = "none"

[robot]
start = [1.0, -0.5, 90.0]
path = [[1.0, 3.0], [4.0, 3.0]]
speed_mps = 0.4
start_s = 2.0

[[walls]]
from = [-2.0, 2.5]
to = [12.0, 2.5]
height_m = 3.0

[[boxes]]
center = [5.0, -1.8]
size = [0.6, 0.7, 0.9]
yaw_deg = 30.0

[[people]]
id = 7
class = "push_wheelchair"
path = [[6.0, 1.0], [2.0, 0.0], [2.0, -1.0]]
speed_mps = 0.8
start_s = 1.5
end_s = 11.0
wait_s = 2.0
height_m = 1.9
then = "follow_robot"
"""


def test_every_key_is_accepted(tmp_path: Path) -> None:
    path = write(tmp_path, EVERY_KEY, "every.toml")
    s = load_scenario(path)
    assert (s.name, s.duration_s, s.fps, s.seed, s.source) == (
        "every_key",
        12.5,
        30.0,
        42,
        str(path),
    )
    assert s.sensor == SensorSpec(
        width=512,
        height=424,
        fx=365.0,
        fy=366.5,
        cx=255.5,
        cy=211.5,
        mount_height_m=1.1,
        mount_pitch_deg=10.0,
        mount_x_m=0.05,
        min_range_m=0.4,
        max_range_m=6.0,
        noise="none",
    )
    assert s.robot.start[:2] == (1.0, -0.5)
    assert s.robot.start[2] == pytest.approx(math.pi / 2)  # degrees in the file, radians here
    assert s.robot.path == ((1.0, 3.0), (4.0, 3.0))
    assert (s.robot.speed_mps, s.robot.start_s) == (0.4, 2.0)
    assert s.walls == (WallSpec(start=(-2.0, 2.5), end=(12.0, 2.5), height_m=3.0),)
    (box,) = s.boxes
    assert box.center == (5.0, -1.8) and box.size == (0.6, 0.7, 0.9)
    assert box.yaw == pytest.approx(math.radians(30.0))
    assert s.people == (
        PersonSpec(
            id=7,
            cls="push_wheelchair",
            path=((6.0, 1.0), (2.0, 0.0), (2.0, -1.0)),
            speed_mps=0.8,
            start_s=1.5,
            end_s=11.0,
            wait_s=2.0,
            height_m=1.9,
            then="follow_robot",
        ),
    )


def test_default_and_explicit_ids_mix(tmp_path: Path) -> None:
    person = '[[people]]\nclass = "pedestrian"\npath = [[1, 1], [1, 1]]\nspeed_mps = 0\n'
    text = HEAD + person + person.replace("[[people]]\n", "[[people]]\nid = 9\n") + person
    assert [p.id for p in load_scenario(write(tmp_path, text)).people] == [1, 9, 3]


def test_standing_person_forms(tmp_path: Path) -> None:
    for path in ("[[2, 1], [2, 1]]", "[[2, 1]]"):
        text = HEAD + f'[[people]]\nclass = "walker"\npath = {path}\nspeed_mps = 0.0\n'
        (person,) = load_scenario(write(tmp_path, text)).people
        assert person.path[0] == (2.0, 1.0) and person.speed_mps == 0.0


# -- mistakes ----------------------------------------------------------------------

PERSON = '[[people]]\nclass = "pedestrian"\npath = [[6, 1], [2, 0]]\nspeed_mps = 1.0\n'

BAD: dict[str, tuple[str, list[str]]] = {
    "unknown class": (
        HEAD + PERSON.replace('"pedestrian"', '"skater"'),
        ["people[0].class", '"skater"', "is not allowed", '"pedestrian"', '"walker"'],
    ),
    "unknown class in third person": (
        HEAD + PERSON + PERSON + PERSON.replace('"pedestrian"', '"skater"'),
        ["people[2].class", '"skater"'],
    ),
    "one-point path with speed": (
        HEAD + PERSON.replace("[[6, 1], [2, 0]]", "[[6, 1]]"),
        ["people[0].path", "single point", "speed_mps"],
    ),
    "empty path": (HEAD + PERSON.replace("[[6, 1], [2, 0]]", "[]"), ["people[0].path"]),
    "distinct points at speed 0": (
        HEAD + PERSON.replace("speed_mps = 1.0", "speed_mps = 0"),
        ["people[0].speed_mps", "two equal points"],
    ),
    "path point not a pair": (
        HEAD + PERSON.replace("[[6, 1], [2, 0]]", "[[6, 1], [2, 0, 1]]"),
        ["people[0].path[1]", "[x, y]"],
    ),
    "path not a list of points": (
        HEAD + PERSON.replace("[[6, 1], [2, 0]]", "[6, 1]"),
        ["people[0].path[0]", "[x, y]"],
    ),
    "negative duration": ('name = "t"\nduration_s = -1.0\n', ["duration_s", "-1.0", "> 0"]),
    "zero duration": ('name = "t"\nduration_s = 0\n', ["duration_s", "> 0"]),
    "missing duration": ('name = "t"\n', ["duration_s", "required"]),
    "missing name": ("duration_s = 3.0\n", ["name", "required"]),
    "unknown top-level key": (HEAD + "speed = 3\n", ["unknown top-level key 'speed'", "fps"]),
    "unknown key in people": (
        HEAD + PERSON + "colour = 'red'\n",
        ["people[0] unknown key 'colour'", "allowed keys: id, class, path"],
    ),
    "unknown key in sensor": (
        HEAD + "[sensor]\nfov = 70\n",
        ["sensor unknown key 'fov'", "allowed keys: width, height"],
    ),
    "unknown key in robot": (HEAD + "[robot]\ngoal = [1, 2]\n", ["robot unknown key 'goal'"]),
    "unknown key in walls": (
        HEAD + "[[walls]]\nfrom = [0, 1]\nto = [4, 1]\ncolour = 'white'\n",
        ["walls[0] unknown key 'colour'", "allowed keys: from, to, height_m"],
    ),
    "unknown key in boxes": (
        HEAD + "[[boxes]]\ncenter = [0, 1]\nsize = [1, 1, 1]\nyaw = 3\n",
        ["boxes[0] unknown key 'yaw'", "yaw_deg"],
    ),
    "unknown then": (
        HEAD + PERSON + 'then = "dance"\n',
        ["people[0].then", '"dance"', '"stay"', '"leave"', '"follow_robot"'],
    ),
    "string for fps": (HEAD + 'fps = "fast"\n', ["fps", '"fast"', "a number"]),
    "fps too high": (HEAD + "fps = 500\n", ["fps", "500", "<= 120"]),
    "bool for a number": (HEAD + "[sensor]\nfx = true\n", ["sensor.fx", "true", "a number"]),
    "float for width": (HEAD + "[sensor]\nwidth = 960.0\n", ["sensor.width", "an integer"]),
    "float for seed": (HEAD + "seed = 1.5\n", ["seed", "an integer"]),
    "negative seed": (HEAD + "seed = -1\n", ["seed", ">= 0"]),
    "zero width": (HEAD + "[sensor]\nwidth = 0\n", ["sensor.width", ">= 1"]),
    "zero fx": (HEAD + "[sensor]\nfx = 0\n", ["sensor.fx", "> 0"]),
    "nan fy": (HEAD + "[sensor]\nfy = nan\n", ["sensor.fy", "a number"]),
    "max range below min": (
        HEAD + "[sensor]\nmin_range_m = 2.0\nmax_range_m = 1.0\n",
        ["sensor.max_range_m = 1.0", "> sensor.min_range_m = 2.0"],
    ),
    "negative min range": (HEAD + "[sensor]\nmin_range_m = -0.1\n", ["sensor.min_range_m"]),
    "unknown noise": (HEAD + '[sensor]\nnoise = "gauss"\n', ["sensor.noise", '"kinect2"']),
    "sensor not a table": (HEAD + "sensor = 3\n", ["sensor", "must be a table"]),
    "people not an array of tables": (HEAD + "people = 3\n", ["people", "array of tables"]),
    "robot start too short": (HEAD + "[robot]\nstart = [0, 0]\n", ["robot.start", "yaw_deg"]),
    "negative robot speed": (HEAD + "[robot]\nspeed_mps = -0.1\n", ["robot.speed_mps", ">= 0"]),
    "box size not positive": (
        HEAD + "[[boxes]]\ncenter = [0, 1]\nsize = [1, 0, 1]\n",
        ["boxes[0].size", "> 0"],
    ),
    "box without center": (HEAD + "[[boxes]]\nsize = [1, 1, 1]\n", ["boxes[0].center", "required"]),
    "wall of zero length": (HEAD + "[[walls]]\nfrom = [1, 1]\nto = [1, 1]\n", ["walls[0].to"]),
    "wall height zero": (
        HEAD + "[[walls]]\nfrom = [0, 1]\nto = [4, 1]\nheight_m = 0\n",
        ["walls[0].height_m", "> 0"],
    ),
    "duplicate person id": (
        HEAD + PERSON + "id = 4\n" + PERSON + "id = 4\n",
        ["people[1].id", "4", "already used by people[0]"],
    ),
    "explicit id clashing with a default": (
        HEAD + PERSON + PERSON + "id = 1\n",
        ["people[1].id", "already used by people[0]"],
    ),
    "zero id": (HEAD + PERSON + "id = 0\n", ["people[0].id", ">= 1"]),
    "end_s equal to start_s": (
        HEAD + PERSON + "start_s = 3.0\nend_s = 3.0\n",
        ["people[0].end_s = 3.0", "> people[0].start_s = 3.0"],
    ),
    "end_s before start_s": (HEAD + PERSON + "start_s = 3.0\nend_s = 1.0\n", ["people[0].end_s"]),
    "negative wait": (HEAD + PERSON + "wait_s = -1\n", ["people[0].wait_s", ">= 0"]),
    "person too tall": (HEAD + PERSON + "height_m = 2.5\n", ["people[0].height_m", "<= 2.2"]),
    "person height in cm": (HEAD + PERSON + "height_m = 175\n", ["people[0].height_m"]),
    "missing class": (
        HEAD + "[[people]]\npath = [[1, 1], [2, 2]]\nspeed_mps = 1\n",
        ["people[0].class", "required"],
    ),
    "missing speed": (
        HEAD + '[[people]]\nclass = "walker"\npath = [[1, 1], [2, 2]]\n',
        ["people[0].speed_mps", "required"],
    ),
}


@pytest.mark.parametrize("case", list(BAD))
def test_bad_file_names_file_and_key(tmp_path: Path, case: str) -> None:
    text, fragments = BAD[case]
    path = write(tmp_path, text)
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    message = str(info.value)
    assert message.startswith(f"{path}: "), message
    for fragment in fragments:
        assert fragment in message, f"{fragment!r} not in {message!r}"


def test_scenario_error_is_a_value_error() -> None:
    assert issubclass(ScenarioError, ValueError)


def test_missing_file(tmp_path: Path) -> None:
    path = tmp_path / "nope.toml"
    with pytest.raises(ScenarioError, match="not found") as info:
        load_scenario(path)
    assert str(path) in str(info.value)


def test_not_toml(tmp_path: Path) -> None:
    path = write(tmp_path, "name = \nduration_s = [\n")
    with pytest.raises(ScenarioError, match="not valid TOML") as info:
        load_scenario(path)
    assert str(path) in str(info.value)


def test_parse_scenario_uses_the_given_source() -> None:
    with pytest.raises(ScenarioError, match=r"^somewhere\.toml: fps"):
        parse_scenario({"name": "x", "duration_s": 1.0, "fps": "fast"}, "somewhere.toml")
    assert parse_scenario({"name": "x", "duration_s": 1}, "s.toml").source == "s.toml"


# -- round trip ----------------------------------------------------------------------

coords = st.floats(-20.0, 20.0, allow_nan=False, allow_infinity=False)
people_specs = st.fixed_dictionaries(
    {
        "cls": st.sampled_from(PERSON_CLASSES),
        "path": st.lists(st.tuples(coords, coords), min_size=2, max_size=5),
        "speed_mps": st.floats(0.01, 3.0),
        "start_s": st.floats(0.0, 100.0),
        "end_after": st.one_of(st.none(), st.floats(0.01, 100.0)),
        "wait_s": st.floats(0.0, 30.0),
        "height_m": st.floats(1.0, 2.2),
        "then": st.sampled_from(THEN_CHOICES),
        "explicit_id": st.booleans(),
    }
)


def person_toml(p: dict, person_id: int | None) -> str:
    points = ", ".join(f"[{x!r}, {y!r}]" for x, y in p["path"])
    lines = [
        "[[people]]",
        *([f"id = {person_id}"] if person_id is not None else []),
        f'class = "{p["cls"]}"',
        f"path = [{points}]",
        f"speed_mps = {p['speed_mps']!r}",
        f"start_s = {p['start_s']!r}",
        *([f"end_s = {p['start_s'] + p['end_after']!r}"] if p["end_after"] is not None else []),
        f"wait_s = {p['wait_s']!r}",
        f"height_m = {p['height_m']!r}",
        f'then = "{p["then"]}"',
    ]
    return "\n".join(lines) + "\n"


@settings(max_examples=60, deadline=None)
@given(st.lists(people_specs, min_size=1, max_size=5))
def test_people_round_trip_through_toml(people: list[dict]) -> None:
    ids = [100 + i if p["explicit_id"] else i + 1 for i, p in enumerate(people)]
    text = HEAD + "".join(
        person_toml(p, 100 + i if p["explicit_id"] else None) for i, p in enumerate(people)
    )
    parsed = parse_scenario(tomllib.loads(text), "generated.toml").people
    expected = tuple(
        PersonSpec(
            id=person_id,
            cls=p["cls"],
            path=tuple(p["path"]),
            speed_mps=p["speed_mps"],
            start_s=p["start_s"],
            end_s=None if p["end_after"] is None else p["start_s"] + p["end_after"],
            wait_s=p["wait_s"],
            height_m=p["height_m"],
            then=p["then"],
        )
        for person_id, p in zip(ids, people, strict=True)
    )
    assert parsed == expected
