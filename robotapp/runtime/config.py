"""Loading and validating the application configuration (TOML).

A file has the sections of :data:`SECTIONS`. A driver-like section chooses its
implementation with ``kind = "..."`` and takes that kind's options; a plain
section has one fixed set of options. Every option is a field of a config
dataclass declared with :func:`robotapp.common.options.option`, where it is documented.

The whole file, plus any ``--set section.key=value`` overrides, is validated
before anything starts. Any problem raises :class:`ConfigError` whose message
names the file (or the ``--set`` argument), the section and key, the bad value
and what is allowed, in one line; the CLI prints it and exits with status 2.

Every input that ``robotapp run`` would fail on is checked here, so ``check-config`` and
``run`` fail alike: the file's own bytes (UTF-8, TOML; the line, section and key of the
first bad byte or token), each value's type, range and choices, input paths (they exist),
output paths (``path="out"``/``"out-dir"``: nothing is created; see :func:`_path_problem`),
and what an option's own ``check`` says (``option(check=...)``: the detector model opened
and held to its contract, the tracking parameters read, the speech player's command line
split), for given values and defaults alike.

Relative paths are taken from the folder of the config file (from the current
folder for a ``--set`` value). An empty
``[camera] path`` of the playback camera means the built-in sample recording.
"""

from __future__ import annotations

import dataclasses
import math
import os
import re
import tomllib
import typing
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from robotapp import resources
from robotapp.behaviors.navigation import NavigationConfig
from robotapp.behaviors.registry import BEHAVIORS
from robotapp.common.options import option
from robotapp.drivers import factory
from robotapp.perception.registry import PIPELINES
from robotapp.perception.tracking.tracker import TrackerConfig
from robotapp.runtime.motion_config import MotionConfig
from robotapp.view.config import ViewConfig

#: The value of a path option that stands for the file the package ships (its option names
#: which one with ``shipped=``).
SHIPPED_VALUE = "shipped"
#: option(shipped=NAME) -> the shipped file (robotapp.resources)
SHIPPED_FILES: dict[str, Callable[[], Path]] = {
    "detector": lambda: resources.SHIPPED_MODEL,
    "tracking-params": lambda: resources.SHIPPED_PARAMS,
}


class ConfigError(ValueError):
    """A configuration problem; the message says what, where, and what is allowed."""


@dataclass
class ServiceConfig:
    """``[service]``: how the process lives under systemd (or in a terminal)."""

    watchdog: bool = option(True, "send WATCHDOG=1 when systemd asks for it (WATCHDOG_USEC)")
    stall_timeout_s: float = option(
        2.0,
        "the perception worker or the motion governor silent this long counts as stuck: "
        "watchdog pings stop, so systemd restarts the service",
        min=0.2,
        max=60.0,
    )
    status_interval_s: float = option(1.0, "how often STATUS= is sent", min=0.1, max=60.0)
    max_runtime_s: float = option(
        0.0,
        "stop cleanly after this long (0 = run until the source ends or a signal)",
        min=0.0,
    )
    shutdown_timeout_s: float = option(
        1.5, "the most a clean shutdown may take after SIGTERM", min=0.2, max=10.0
    )
    camera_retry_max_s: float = option(
        5.0, "longest wait between camera restarts after a camera failure", min=0.1, max=300.0
    )
    clock: str = option(
        "monotonic",
        "'monotonic' (real time) or 'virtual' (closed-loop simulation only: as fast as the "
        "computation allows, same decisions every run)",
        choices=("monotonic", "virtual"),
    )
    virtual_latency_s: float = option(
        0.0,
        "virtual clock only: a frame's perception result reaches the behaviour this long "
        "after the frame's stamp (0 = perceiving takes no virtual time); more than one "
        "frame period lets the next frame render while this one is perceived",
        min=0.0,
        max=1.0,
    )


@dataclass
class LoggingConfig:
    """``[logging]``: log to stdout (journald under systemd) and decisions to a JSON-lines file."""

    level: str = option("info", "log level", choices=("debug", "info", "warning", "error"))
    event_log: str = option(
        "", "JSON-lines file receiving the app's decisions (empty = none)", path="out"
    )
    echo_events: bool = option(
        False, "also print each event as a readable line on stdout (robotapp simulate does)"
    )


@dataclass(frozen=True)
class Section:
    """How one section is validated: either ``kinds`` (kind -> dataclass) with a
    default kind, or a single ``plain`` dataclass."""

    doc: str
    kinds: dict[str, type] | None = None
    default_kind: str | None = None
    plain: type | None = None
    #: kind -> a check run when the config chooses it: why it cannot be used here, or None
    checks: dict[str, Callable[[], str | None]] | None = None


def _kinds(registry: dict[str, factory.DriverKind]) -> dict[str, type]:
    return {name: entry.config for name, entry in registry.items()}


def _checks(registry: dict[str, factory.DriverKind]) -> dict[str, Callable[[], str | None]]:
    return {name: entry.check for name, entry in registry.items() if entry.check is not None}


SECTIONS: dict[str, Section] = {
    "camera": Section(
        "depth camera driver", _kinds(factory.CAMERAS), "playback", checks=_checks(factory.CAMERAS)
    ),
    "base": Section(
        "mobile base driver", _kinds(factory.BASES), "kinematic", checks=_checks(factory.BASES)
    ),
    "speech": Section(
        "speaker driver", _kinds(factory.SPEAKERS), "log", checks=_checks(factory.SPEAKERS)
    ),
    "perception": Section(
        "perception pipeline", {k: entry.config for k, entry in PIPELINES.items()}, "passthrough"
    ),
    "tracking": Section("people tracker", plain=TrackerConfig),
    "guidance": Section(
        "guidance behaviour", {k: entry.config for k, entry in BEHAVIORS.items()}, "hold"
    ),
    "navigation": Section("navigation goals", plain=NavigationConfig),
    "motion": Section("motion governor", plain=MotionConfig),
    "service": Section("process and systemd", plain=ServiceConfig),
    "logging": Section("logs and event log", plain=LoggingConfig),
    "view": Section("operator view: live (Foxglove) and video", plain=ViewConfig),
}


@dataclass(frozen=True)
class Choice:
    """A driver-like section after validation: the kind and its options."""

    kind: str
    options: Any


@dataclass(frozen=True)
class AppConfig:
    """The validated configuration. ``source`` is the file it came from."""

    source: Path
    camera: Choice
    base: Choice
    speech: Choice
    perception: Choice
    tracking: TrackerConfig
    guidance: Choice
    navigation: NavigationConfig
    motion: MotionConfig
    service: ServiceConfig
    logging: LoggingConfig
    view: ViewConfig


# -- value checks ------------------------------------------------------------------


def _fmt(value: Any) -> str:
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, list):
        return "[" + ", ".join(_fmt(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{k} = {_fmt(v)}" for k, v in value.items()) + "}"
    return repr(value)


def _type_name(tp: Any) -> str:
    if typing.get_origin(tp) is list:
        (inner,) = typing.get_args(tp)
        return f"a list of {_type_name(inner)}"
    return {bool: "true or false", int: "an integer", float: "a number", str: "a string"}.get(
        tp, str(tp)
    )


def _check_type(value: Any, tp: Any) -> Any | None:
    """``value`` converted to ``tp`` (int -> float), or None if it is not of that type."""
    if tp is bool:
        return value if isinstance(value, bool) else None
    if tp is int:
        return value if isinstance(value, int) and not isinstance(value, bool) else None
    if tp is float:
        if isinstance(value, int | float) and not isinstance(value, bool):
            return float(value) if math.isfinite(value) else None
        return None
    if tp is str:
        return value if isinstance(value, str) else None
    if typing.get_origin(tp) is list:
        if not isinstance(value, list):
            return None
        (inner,) = typing.get_args(tp)
        items = [_check_type(v, inner) for v in value]
        return None if any(i is None for i in items) else items
    raise TypeError(f"unsupported option type {tp!r}")


def _allowed(meta: dict[str, Any], tp: Any) -> str:
    parts = [_type_name(tp)]
    if meta.get("choices"):
        parts = ["one of " + ", ".join(_fmt(c) for c in meta["choices"])]
    lo, hi = meta.get("min"), meta.get("max")
    if lo is not None:
        parts.append(f"{'>' if meta.get('min_exclusive') else '>='} {lo}")
    if hi is not None:
        parts.append(f"<= {hi}")
    if meta.get("length") is not None:
        parts.append(f"with {meta['length']} elements")
    return " ".join(parts) if len(parts) == 1 else parts[0] + ", " + ", ".join(parts[1:])


def _check_value(value: Any, tp: Any, meta: dict[str, Any], base_dir: Path) -> tuple[Any, str]:
    """(converted value, "") or (None, the problem): the type, range, choices and path
    checks, then the option's own ``check`` (``option(check=...)``) on a value not empty."""
    converted, problem = _convert(value, tp, meta, base_dir)
    check = meta.get("check")
    if problem or check is None or converted in ("", None):
        return converted, problem
    try:
        problem = check(converted)
    except Exception as exc:  # a check must not raise; if it does, that is the problem
        problem = f"cannot be checked: {type(exc).__name__}: {exc}"
    if problem:
        return None, " ".join(str(problem).split())  # one line, whatever the check said
    return converted, ""


def _convert(value: Any, tp: Any, meta: dict[str, Any], base_dir: Path) -> tuple[Any, str]:
    converted = _check_type(value, tp)
    if converted is None:
        return None, f"must be {_allowed(meta, tp)}"
    numbers = converted if isinstance(converted, list) else [converted]
    lo, hi = meta.get("min"), meta.get("max")
    for number in numbers:
        if not isinstance(number, int | float) or isinstance(number, bool):
            continue
        too_low = lo is not None and (number <= lo if meta.get("min_exclusive") else number < lo)
        if too_low or (hi is not None and number > hi):
            return None, f"is out of range: must be {_allowed(meta, tp)}"
    if meta.get("length") is not None and len(converted) != meta["length"]:
        return None, f"must have {meta['length']} elements"
    if meta.get("choices") and converted not in meta["choices"]:
        return None, f"is not allowed: must be {_allowed(meta, tp)}"
    kind = meta.get("path")
    if kind and converted == SHIPPED_VALUE and meta.get("shipped"):
        return str(SHIPPED_FILES[meta["shipped"]]()), ""
    if kind and converted:
        try:
            path = Path(converted).expanduser()
            if not path.is_absolute():
                path = base_dir / path
            path = Path(str(path.resolve()))
            problem = _path_problem(path, kind)
        except (OSError, ValueError, RuntimeError) as exc:  # a NUL byte, no home, a loop
            return None, f"is not a usable path: {exc}"
        if problem:
            return None, problem
        converted = str(path)
    return converted, ""


#: Filesystems that take no new files: writing an output there fails however it is tried.
PSEUDO_FILESYSTEMS = frozenset(
    [
        "proc",
        "sysfs",
        "cgroup",
        "cgroup2",
        "devpts",
        "securityfs",
        "debugfs",
        "tracefs",
        "pstore",
        "efivarfs",
        "bpf",
        "configfs",
        "fusectl",
        "binfmt_misc",
        "selinuxfs",
    ]
)


def _path_problem(path: Path, kind: str) -> str | None:
    """What is wrong with a resolved path of an option ``path=kind``, or None. An output
    (``"out"``: a file, ``"out-dir"``: a folder) is checked without creating anything:
    where it exists it must be of its kind and writable; else its nearest existing
    ancestor must be a writable folder on a filesystem that takes new files."""
    if kind == "dir":
        return None if path.is_dir() else f"names a folder that does not exist ({path})"
    if kind == "file":
        return None if path.is_file() else f"names a file that does not exist ({path})"
    want = "folder" if kind == "out-dir" else "file"
    if path.exists():
        if path.is_dir() != (kind == "out-dir"):
            other = "file" if want == "folder" else "folder"
            return f"names a {other}, not a {want} to write ({path})"
        if not os.access(path, os.W_OK):
            return f"names a {want} that is not writable ({path})"
        where = _filesystem_problem(path)
        return f"cannot be written ({path}): {where}" if where else None
    ancestor = path.parent
    while not ancestor.exists() and ancestor != ancestor.parent:
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        return f"cannot be created ({path}): {ancestor} is a file, not a folder"
    if not os.access(ancestor, os.W_OK | os.X_OK):
        return f"cannot be created ({path}): the folder {ancestor} is not writable"
    where = _filesystem_problem(ancestor, creating=True)
    return f"cannot be created ({path}): {where}" if where else None


def _filesystem_problem(path: Path, creating: bool = False) -> str | None:
    """Why nothing can be written at ``path`` because of its filesystem (read-only; when
    ``creating``, a pseudo filesystem such as /proc), or None."""
    stat = os.statvfs(path)
    if stat.f_flag & os.ST_RDONLY:
        return f"{path} is on a read-only filesystem"
    fstype = _filesystem_type(path) if creating else None
    if fstype in PSEUDO_FILESYSTEMS:
        return f"{path} is on the {fstype} filesystem, where no files can be created"
    return None


def _filesystem_type(path: Path) -> str | None:
    """The type of the filesystem mounted at the longest mount point above ``path``
    (``/proc/self/mountinfo``), or None where that cannot be read (not Linux)."""
    try:
        lines = Path("/proc/self/mountinfo").read_text(encoding="utf-8", errors="replace")
    except OSError:
        return None
    best, fstype = -1, None
    text = str(path)
    for line in lines.splitlines():
        fields = line.split(" ")
        if " - " not in line or len(fields) < 5:
            continue
        point = re.sub(r"\\([0-7]{3})", lambda m: chr(int(m.group(1), 8)), fields[4])
        inside = text == point or text.startswith(point.rstrip("/") + "/")
        if inside and len(point) > best:
            best, fstype = len(point), line.split(" - ", 1)[1].split(" ")[0]
    return fstype


# -- sections ----------------------------------------------------------------------


def _options_of(cls: type) -> dict[str, dataclasses.Field[Any]]:
    return {f.name: f for f in dataclasses.fields(cls)}


def _build(
    cls: type,
    section: str,
    values: dict[str, tuple[Any, str]],
    base_dir: Path,
    label: str,
    source: Path,
) -> Any:
    """An instance of ``cls`` from ``values`` (key -> (value, where it came from))."""
    fields = _options_of(cls)
    hints = typing.get_type_hints(cls)
    kwargs: dict[str, Any] = {}
    for key, (value, where) in values.items():
        if key not in fields:
            allowed = ", ".join(["kind", *fields] if label else fields) or "(none)"
            raise ConfigError(
                f"{where}: [{section}] unknown key {key!r} (= {_fmt(value)}){label}; "
                f"allowed keys: {allowed}"
            )
        # a path typed on the command line is taken from where it was typed
        folder = Path.cwd() if where.startswith("--set ") else base_dir
        converted, problem = _check_value(value, hints[key], dict(fields[key].metadata), folder)
        if problem:
            raise ConfigError(f"{where}: [{section}] {key} = {_fmt(value)} {problem}")
        kwargs[key] = converted
    for name, f in fields.items():
        if f.metadata.get("required") and kwargs.get(name, f.default) in ("", None):
            raise ConfigError(
                f"{source}: [{section}] {name} is required{label}: {f.metadata['doc']}"
            )
    # defaults that are relative paths are resolved the same way as given values, and
    # defaults are checked (option(check=...)) as given values are: "shipped" is a model
    for name, f in fields.items():
        meta = dict(f.metadata)
        if name in kwargs or f.default in ("", None, dataclasses.MISSING):
            continue
        if meta.get("path") or meta.get("check"):
            kwargs[name], problem = _check_value(f.default, hints[name], meta, base_dir)
            if problem:
                raise ConfigError(
                    f"{source}: [{section}] {name} = {_fmt(f.default)} (the default){label} "
                    f"{problem}"
                )
    try:
        return cls(**kwargs)
    except ValueError as exc:  # the dataclass's own checks (__post_init__), across options
        # its message starts with the option's name where it is about one: say where it
        # came from
        message = str(exc)
        key = message.split(" ", 1)[0]
        where = values[key][1] if key in values else str(source)
        raise ConfigError(f"{where}: [{section}] {message}{label}") from None


def _section(
    name: str, spec: Section, raw: dict[str, tuple[Any, str]], base_dir: Path, source: Path
) -> Any:
    if spec.plain is not None:
        return _build(spec.plain, name, raw, base_dir, "", source)
    assert spec.kinds is not None and spec.default_kind is not None
    kind_value, where = raw.pop("kind", (spec.default_kind, "default"))
    if kind_value not in spec.kinds:
        raise ConfigError(
            f"{where}: [{name}] kind = {_fmt(kind_value)} is not a known {spec.doc}; "
            f"allowed: {', '.join(_fmt(k) for k in spec.kinds)}"
        )
    check = (spec.checks or {}).get(kind_value)
    problem = check() if check is not None else None
    if problem:
        raise ConfigError(f"{where}: [{name}] kind = {_fmt(kind_value)} cannot be used: {problem}")
    options = _build(
        spec.kinds[kind_value], name, raw, base_dir, f" for kind {kind_value!r}", source
    )
    return Choice(kind_value, options)


def parse_override(text: str) -> tuple[str, str, Any]:
    """``section.key=value`` -> (section, key, value); the value is read as a TOML value,
    or taken as a plain string when it is not one (``--set camera.pace=fast``)."""
    where = f"--set {text}"
    if "=" not in text:
        raise ConfigError(f"{where}: expected section.key=value")
    dotted, _, value_text = text.partition("=")
    section, dot, key = dotted.strip().partition(".")
    if not dot or not section or not key or "." in key:
        raise ConfigError(f"{where}: expected section.key=value, got {dotted.strip()!r}")
    value_text = value_text.strip()
    try:
        value = tomllib.loads(f"v = {value_text}")["v"]
    except tomllib.TOMLDecodeError:
        value = value_text
    return section, key, value


def load_config(path: str | Path, overrides: list[str] | tuple[str, ...] = ()) -> AppConfig:
    """Read, merge overrides into, and validate a configuration file."""
    path = Path(path)
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise ConfigError(f"{path}: configuration file not found") from None
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read configuration file: {exc}") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        start = raw.rfind(b"\n", 0, exc.start) + 1
        line = raw.count(b"\n", 0, exc.start) + 1
        where = _place(raw[: exc.start].decode("utf-8", "replace"), line)
        raise ConfigError(
            f"{path}: {where}line {line}, column {exc.start - start + 1}: byte "
            f"0x{raw[exc.start]:02x} is not UTF-8 (a configuration file is UTF-8 text: save "
            "it as UTF-8)"
        ) from None
    if text.startswith("\ufeff"):
        raise ConfigError(
            f"{path}: starts with a byte-order mark (BOM): save it as UTF-8 without a BOM"
        )
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        at = re.search(r"at line (\d+), column (\d+)", str(exc))
        where = _place(text, int(at.group(1))) if at else ""
        raise ConfigError(f"{path}: {where}not valid TOML: {exc}") from None
    return config_from_dict(data, path, overrides)


_HEADER = re.compile(r"^\s*\[+\s*([A-Za-z0-9_.-]+)\s*\]")
_KEY = re.compile(r"^\s*([A-Za-z0-9_-]+)\s*=")


def _place(text: str, line: int) -> str:
    """``"[section] key: "`` of line ``line`` (1-based) of a configuration's ``text``, as
    far as the text up to that line says (the last table header above it, the key the line
    starts with), or ``""``: for the one line of an error in a file that does not parse."""
    lines = text.splitlines()
    headers = [m.group(1) for m in map(_HEADER.match, lines[: line - 1]) if m]
    key = _KEY.match(lines[line - 1]) if 0 < line <= len(lines) else None
    place = f"[{headers[-1]}]" if headers else ""
    if key:
        place = f"{place} {key.group(1)}".strip()
    return f"{place}: " if place else ""


def config_from_dict(
    data: dict[str, Any], path: Path, overrides: list[str] | tuple[str, ...] = ()
) -> AppConfig:
    """Validate already-parsed TOML ``data`` as if it came from ``path``."""
    raw: dict[str, dict[str, tuple[Any, str]]] = {name: {} for name in SECTIONS}
    for name, table in data.items():
        if name not in SECTIONS:
            raise ConfigError(
                f"{path}: unknown section [{name}]; allowed sections: {', '.join(SECTIONS)}"
            )
        if not isinstance(table, dict):
            raise ConfigError(f"{path}: {name} = {_fmt(table)} must be a section [{name}]")
        for key, value in table.items():
            raw[name][key] = (value, str(path))
    for text in overrides:
        section, key, value = parse_override(text)
        if section not in SECTIONS:
            raise ConfigError(
                f"--set {text}: unknown section [{section}]; allowed sections: "
                f"{', '.join(SECTIONS)}"
            )
        raw[section][key] = (value, f"--set {text}")
    base_dir = path.parent.resolve()
    built = {
        name: _section(name, spec, raw[name], base_dir, path) for name, spec in SECTIONS.items()
    }
    config = AppConfig(source=path, **built)
    _check_combination(config)
    return config


def _check_combination(config: AppConfig) -> None:
    """Rules across sections: the simulated world's camera and base come together, and
    virtual time is only for that world (never for hardware)."""
    where = str(config.source)
    cam_sim, base_sim = config.camera.kind == "sim", config.base.kind == "sim"
    if cam_sim != base_sim:
        raise ConfigError(
            f"{where}: [camera] kind = {_fmt(config.camera.kind)} with [base] kind = "
            f'{_fmt(config.base.kind)}: the simulated world needs both kinds "sim"'
        )
    if config.service.clock == "virtual" and not cam_sim:
        raise ConfigError(
            f'{where}: [service] clock = "virtual" is only allowed with [camera] and [base] '
            'kind = "sim" (virtual time must never drive real hardware)'
        )


# -- printing ----------------------------------------------------------------------


def render_config(config: AppConfig) -> str:
    """The resolved configuration as TOML, every option with its documentation."""
    lines = [f"# resolved configuration of {config.source}"]
    for name, spec in SECTIONS.items():
        value = getattr(config, name)
        lines += ["", f"[{name}]  # {spec.doc}"]
        options = value
        if isinstance(value, Choice):
            lines.append(f"kind = {_fmt(value.kind)}")
            options = value.options
        for f in dataclasses.fields(options):
            doc = f.metadata.get("doc", "")
            if doc:
                lines.append(f"# {doc}")
            lines.append(f"{f.name} = {_fmt(getattr(options, f.name))}")
    return "\n".join(lines) + "\n"
