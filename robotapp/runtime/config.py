"""Loading and validating the application configuration (TOML).

A file has the sections of :data:`SECTIONS`. A driver-like section chooses its
implementation with ``kind = "..."`` and takes that kind's options; a plain
section has one fixed set of options. Every option is a field of a config
dataclass declared with :func:`robotapp.common.options.option`, where it is documented.

The whole file, plus any ``--set section.key=value`` overrides, is validated
before anything starts. Any problem raises :class:`ConfigError` whose message
names the file (or the ``--set`` argument), the section and key, the bad value
and what is allowed; the CLI prints it and exits with status 2.

Relative paths are taken from the folder of the config file (from the current
folder for a ``--set`` value). An empty
``[camera] path`` of the playback camera means the built-in sample recording.
"""

from __future__ import annotations

import dataclasses
import math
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
from robotapp.runtime.governor import MotionConfig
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
    """(converted value, "") or (None, the problem)."""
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
        path = Path(converted).expanduser()
        if not path.is_absolute():
            path = base_dir / path
        path = Path(str(path.resolve()))
        if kind == "dir" and not path.is_dir():
            return None, f"names a folder that does not exist ({path})"
        if kind == "file" and not path.is_file():
            return None, f"names a file that does not exist ({path})"
        converted = str(path)
    return converted, ""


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
    # defaults that are relative paths are resolved the same way as given values
    for name, f in fields.items():
        if name not in kwargs and f.metadata.get("path") and f.default not in ("", None):
            kwargs[name], _ = _check_value(f.default, hints[name], dict(f.metadata), base_dir)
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
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError(f"{path}: configuration file not found") from None
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read configuration file: {exc}") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML: {exc}") from None
    return config_from_dict(data, path, overrides)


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
