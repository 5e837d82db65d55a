"""Reading and validating scenario files (TOML, docs/scenario-format.md).

:func:`load_scenario` reads a file, :func:`parse_scenario` validates already-parsed
TOML; both return a :class:`~robotapp.world.spec.Scenario` or raise
:class:`ScenarioError`, whose message names the file, the key path
(``people[2].class``, ``sensor.fx``), the bad value and what is allowed.

Rules, beyond the defaults (all in docs/scenario-format.md):

- Unknown keys are an error, at the top level and in every table and array of
  tables; ``name``, ``duration_s`` are required, as are ``from``/``to`` of a wall,
  ``center``/``size`` of a box and ``class``/``path``/``speed_mps`` of a person.
- Numbers: an integer is accepted where a number is expected, true/false never;
  NaN and infinities are refused. Integers (``seed``, ``width``, ``height``, ``id``)
  must be integers.
- Ranges: ``duration_s`` > 0; 0 < ``fps`` <= 120; ``seed`` >= 0; ``width``,
  ``height`` in 1..8192; ``fx``, ``fy`` > 0; 0 < ``mount_height_m`` <= 3;
  -90 < ``mount_pitch_deg`` < 90; ``min_range_m`` >= 0; ``max_range_m`` >
  ``min_range_m``; speeds >= 0; every ``start_s`` >= 0; ``end_s`` > ``start_s``;
  ``wait_s`` >= 0; a person's ``height_m`` in [1.0, 2.2]; a wall's ``height_m`` > 0
  and its ends distinct; a box's ``size`` all > 0.
- A person's ``path`` is a non-empty list of [x, y]. One point, or several, are a
  person standing still only with ``speed_mps = 0``: a single point with a nonzero
  speed is an error, and so are distinct points with speed 0 (they would never be
  walked; two equal points with speed 0 are the way to stand still).
- People ids default to the position in the list + 1; explicit ids are integers
  >= 1; all ids (given or default) must be unique.
- Angles are degrees in the file and radians in the dataclasses (robot start yaw,
  box yaw); ``sensor.mount_pitch_deg`` stays in degrees, as in
  :class:`~robotapp.world.spec.SensorSpec`.
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path
from typing import Any

from robotapp.common.classes import PERSON_CLASSES
from robotapp.world.spec import (
    NOISE_CHOICES,
    THEN_CHOICES,
    BoxSpec,
    PersonSpec,
    RobotSpec,
    Scenario,
    SensorSpec,
    WallSpec,
)

TOP_KEYS: tuple[str, ...] = (
    "name",
    "duration_s",
    "fps",
    "seed",
    "sensor",
    "robot",
    "walls",
    "boxes",
    "people",
)
SENSOR_KEYS: tuple[str, ...] = (
    "width",
    "height",
    "fx",
    "fy",
    "cx",
    "cy",
    "mount_height_m",
    "mount_pitch_deg",
    "mount_x_m",
    "min_range_m",
    "max_range_m",
    "noise",
)
ROBOT_KEYS: tuple[str, ...] = ("start", "path", "speed_mps", "start_s")
WALL_KEYS: tuple[str, ...] = ("from", "to", "height_m")
BOX_KEYS: tuple[str, ...] = ("center", "size", "yaw_deg")
PERSON_KEYS: tuple[str, ...] = (
    "id",
    "class",
    "path",
    "speed_mps",
    "start_s",
    "end_s",
    "wait_s",
    "height_m",
    "then",
)

MAX_FPS = 120.0
MAX_IMAGE_SIDE = 8192
PERSON_HEIGHT_RANGE_M = (1.0, 2.2)

_MISSING = object()


class ScenarioError(ValueError):
    """A scenario problem; the message names the file, the key path, the value and
    what is allowed."""


def _fmt(value: Any) -> str:
    """``value`` written the way it looks in a TOML file."""
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_fmt(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{k} = {_fmt(v)}" for k, v in value.items()) + "}"
    return repr(value)


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


class _Table:
    """One table of the file being read: its values, where it is (``people[2]``) and
    the file, so that every error can name the file and the key path."""

    def __init__(self, data: dict[str, Any], source: str, label: str) -> None:
        self.data = data
        self.source = source
        self.label = label  # "" for the top level, "sensor", "people[2]"

    def path(self, key: str) -> str:
        return f"{self.label}.{key}" if self.label else key

    def fail(self, key: str, value: Any, problem: str) -> ScenarioError:
        return ScenarioError(f"{self.source}: {self.path(key)} = {_fmt(value)} {problem}")

    def check_keys(self, allowed: tuple[str, ...]) -> None:
        for key in self.data:
            if key not in allowed:
                where = f"{self.label} unknown key" if self.label else "unknown top-level key"
                raise ScenarioError(
                    f"{self.source}: {where} {key!r}; allowed keys: {', '.join(allowed)}"
                )

    def get(self, key: str, default: Any = _MISSING) -> Any:
        if key in self.data:
            return self.data[key]
        if default is _MISSING:
            raise ScenarioError(f"{self.source}: {self.path(key)} is required but missing")
        return default

    # -- typed values --------------------------------------------------------------

    def number(
        self,
        key: str,
        default: Any = _MISSING,
        *,
        lo: float | None = None,
        hi: float | None = None,
        lo_open: bool = False,
        hi_open: bool = False,
    ) -> float:
        """A finite number (int or float) within [lo, hi] (open ends where asked)."""
        if key not in self.data:
            return self.get(key, default)
        value = self.data[key]
        if not _is_number(value) or not math.isfinite(value):
            raise self.fail(
                key, value, f"must be {_range_text('a number', lo, hi, lo_open, hi_open)}"
            )
        if _out_of_range(value, lo, hi, lo_open, hi_open):
            raise self.fail(
                key,
                value,
                f"is out of range: must be {_range_text('a number', lo, hi, lo_open, hi_open)}",
            )
        return float(value)

    def integer(
        self, key: str, default: Any = _MISSING, *, lo: int | None = None, hi: int | None = None
    ) -> int:
        """An integer (not a bool, not a float) within [lo, hi]."""
        if key not in self.data:
            return self.get(key, default)
        value = self.data[key]
        if not isinstance(value, int) or isinstance(value, bool):
            raise self.fail(key, value, f"must be {_range_text('an integer', lo, hi)}")
        if _out_of_range(value, lo, hi):
            raise self.fail(
                key, value, f"is out of range: must be {_range_text('an integer', lo, hi)}"
            )
        return value

    def string(self, key: str, default: Any = _MISSING) -> str:
        value = self.get(key, default)
        if not isinstance(value, str) or not value.strip():
            raise self.fail(key, value, "must be a non-empty string")
        return value

    def choice(self, key: str, choices: tuple[str, ...], default: Any = _MISSING) -> str:
        value = self.get(key, default)
        if value not in choices or not isinstance(value, str):
            allowed = ", ".join(_fmt(c) for c in choices)
            raise self.fail(key, value, f"is not allowed: must be one of {allowed}")
        return value

    def vector(
        self, key: str, names: tuple[str, ...], default: Any = _MISSING, *, positive: bool = False
    ) -> tuple[float, ...]:
        """A list of ``len(names)`` finite numbers, e.g. [x, y] (all > 0 if ``positive``)."""
        if key not in self.data:
            return self.get(key, default)
        value = self.data[key]
        return _vector(value, names, positive, lambda problem: self.fail(key, value, problem))

    def points(self, key: str, default: Any = _MISSING) -> tuple[tuple[float, float], ...]:
        """A list of [x, y] points (possibly empty)."""
        if key not in self.data:
            return self.get(key, default)
        value = self.data[key]
        if not isinstance(value, list):
            raise self.fail(key, value, "must be a list of [x, y] points")
        out = []
        for i, item in enumerate(value):
            point = _vector(
                item,
                ("x", "y"),
                False,
                lambda problem, i=i, item=item: self.fail(f"{key}[{i}]", item, problem),
            )
            out.append((point[0], point[1]))
        return tuple(out)


def _vector(value: Any, names: tuple[str, ...], positive: bool, fail: Any) -> tuple[float, ...]:
    wanted = f"[{', '.join(names)}]: a list of {len(names)} numbers" + (
        ", all > 0" if positive else ""
    )
    if not isinstance(value, list) or len(value) != len(names):
        raise fail(f"must be {wanted}")
    if not all(_is_number(v) and math.isfinite(v) for v in value):
        raise fail(f"must be {wanted}")
    if positive and not all(v > 0 for v in value):
        raise fail(f"is out of range: must be {wanted}")
    return tuple(float(v) for v in value)


def _out_of_range(
    value: float, lo: float | None, hi: float | None, lo_open: bool = False, hi_open: bool = False
) -> bool:
    if lo is not None and (value <= lo if lo_open else value < lo):
        return True
    return hi is not None and (value >= hi if hi_open else value > hi)


def _range_text(
    kind: str, lo: float | None, hi: float | None, lo_open: bool = False, hi_open: bool = False
) -> str:
    parts = [kind]
    if lo is not None:
        parts.append(f"{'>' if lo_open else '>='} {lo}")
    if hi is not None:
        parts.append(f"{'<' if hi_open else '<='} {hi}")
    return parts[0] + (" " + " and ".join(parts[1:]) if len(parts) > 1 else "")


# -- sections ----------------------------------------------------------------------


def _table(data: dict[str, Any], key: str, source: str) -> _Table:
    value = data.get(key, {})
    if not isinstance(value, dict):
        raise ScenarioError(f"{source}: {key} = {_fmt(value)} must be a table [{key}]")
    return _Table(value, source, key)


def _array_of_tables(data: dict[str, Any], key: str, source: str) -> list[_Table]:
    value = data.get(key, [])
    if not isinstance(value, list) or not all(isinstance(v, dict) for v in value):
        raise ScenarioError(f"{source}: {key} = {_fmt(value)} must be an array of tables [[{key}]]")
    return [_Table(v, source, f"{key}[{i}]") for i, v in enumerate(value)]


def _sensor(t: _Table) -> SensorSpec:
    t.check_keys(SENSOR_KEYS)
    d = SensorSpec()
    min_range = t.number("min_range_m", d.min_range_m, lo=0.0)
    max_range = t.number("max_range_m", d.max_range_m, lo=0.0, lo_open=True)
    if max_range <= min_range:
        raise t.fail(
            "max_range_m",
            max_range,
            f"is out of range: must be > {t.path('min_range_m')} = {_fmt(min_range)}",
        )
    return SensorSpec(
        width=t.integer("width", d.width, lo=1, hi=MAX_IMAGE_SIDE),
        height=t.integer("height", d.height, lo=1, hi=MAX_IMAGE_SIDE),
        fx=t.number("fx", d.fx, lo=0.0, lo_open=True),
        fy=t.number("fy", d.fy, lo=0.0, lo_open=True),
        cx=t.number("cx", d.cx),
        cy=t.number("cy", d.cy),
        mount_height_m=t.number("mount_height_m", d.mount_height_m, lo=0.0, hi=3.0, lo_open=True),
        mount_pitch_deg=t.number(
            "mount_pitch_deg", d.mount_pitch_deg, lo=-90.0, hi=90.0, lo_open=True, hi_open=True
        ),
        mount_x_m=t.number("mount_x_m", d.mount_x_m),
        min_range_m=min_range,
        max_range_m=max_range,
        noise=t.choice("noise", NOISE_CHOICES, d.noise),
    )


def _robot(t: _Table) -> RobotSpec:
    t.check_keys(ROBOT_KEYS)
    d = RobotSpec()
    x, y, yaw_deg = t.vector("start", ("x", "y", "yaw_deg"), (0.0, 0.0, 0.0))
    return RobotSpec(
        start=(x, y, math.radians(yaw_deg)),
        path=t.points("path", ()),
        speed_mps=t.number("speed_mps", d.speed_mps, lo=0.0),
        start_s=t.number("start_s", d.start_s, lo=0.0),
    )


def _wall(t: _Table) -> WallSpec:
    t.check_keys(WALL_KEYS)
    start = t.vector("from", ("x", "y"))
    end = t.vector("to", ("x", "y"))
    if start == end:
        raise t.fail("to", list(end), f"must differ from {t.path('from')}: a wall needs a length")
    return WallSpec(
        start=(start[0], start[1]),
        end=(end[0], end[1]),
        height_m=t.number("height_m", 2.5, lo=0.0, lo_open=True),
    )


def _box(t: _Table) -> BoxSpec:
    t.check_keys(BOX_KEYS)
    cx, cy = t.vector("center", ("x", "y"))
    sx, sy, sz = t.vector("size", ("sx", "sy", "sz"), positive=True)
    return BoxSpec(center=(cx, cy), size=(sx, sy, sz), yaw=math.radians(t.number("yaw_deg", 0.0)))


def _person(t: _Table, index: int) -> PersonSpec:
    t.check_keys(PERSON_KEYS)
    person_id = t.integer("id", index + 1, lo=1)
    cls = t.choice("class", PERSON_CLASSES)
    path = t.points("path")
    speed = t.number("speed_mps", lo=0.0)
    if not path:
        raise t.fail("path", [], "must have at least one [x, y] point")
    if len(path) == 1 and speed > 0:
        raise t.fail(
            "path",
            [list(p) for p in path],
            f"has a single point but {t.path('speed_mps')} = {_fmt(speed)}: a walked path "
            "needs two or more points (a standing person has speed_mps = 0)",
        )
    if speed == 0 and len(set(path)) > 1:
        raise t.fail(
            "speed_mps",
            speed,
            f"but {t.path('path')} has distinct points that would never be walked: "
            "give a speed > 0, or two equal points for a person standing still",
        )
    start_s = t.number("start_s", 0.0, lo=0.0)
    end_s = t.get("end_s", None)
    if end_s is not None:
        end_s = t.number("end_s")
        if end_s <= start_s:
            raise t.fail(
                "end_s", end_s, f"is out of range: must be > {t.path('start_s')} = {_fmt(start_s)}"
            )
    lo_h, hi_h = PERSON_HEIGHT_RANGE_M
    return PersonSpec(
        id=person_id,
        cls=cls,
        path=path,
        speed_mps=speed,
        start_s=start_s,
        end_s=end_s,
        wait_s=t.number("wait_s", 0.0, lo=0.0),
        height_m=t.number("height_m", 1.75, lo=lo_h, hi=hi_h),
        then=t.choice("then", THEN_CHOICES, "stay"),
    )


def _people(tables: list[_Table]) -> tuple[PersonSpec, ...]:
    people: list[PersonSpec] = []
    used: dict[int, str] = {}
    for i, t in enumerate(tables):
        person = _person(t, i)
        if person.id in used:
            raise t.fail(
                "id",
                person.id,
                f"is already used by {used[person.id]}: people ids must be unique "
                "(the default id is the position in the list + 1)",
            )
        used[person.id] = t.label
        people.append(person)
    return tuple(people)


# -- entry points ------------------------------------------------------------------


def parse_scenario(data: dict[str, Any], source: str) -> Scenario:
    """Validate already-parsed TOML ``data``; ``source`` (the file) starts every message."""
    top = _Table(data, source, "")
    top.check_keys(TOP_KEYS)
    name = top.string("name")
    duration = top.number("duration_s", lo=0.0, lo_open=True)
    return Scenario(
        name=name,
        duration_s=duration,
        fps=top.number("fps", 15.0, lo=0.0, hi=MAX_FPS, lo_open=True),
        seed=top.integer("seed", 0, lo=0),
        sensor=_sensor(_table(data, "sensor", source)),
        robot=_robot(_table(data, "robot", source)),
        walls=tuple(_wall(t) for t in _array_of_tables(data, "walls", source)),
        boxes=tuple(_box(t) for t in _array_of_tables(data, "boxes", source)),
        people=_people(_array_of_tables(data, "people", source)),
        source=source,
    )


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario file; any problem raises :class:`ScenarioError`."""
    source = str(path)
    try:
        text = Path(path).read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ScenarioError(f"{source}: scenario file not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(f"{source}: cannot read scenario file: {exc}") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{source}: not valid TOML: {exc}") from None
    return parse_scenario(data, source)
