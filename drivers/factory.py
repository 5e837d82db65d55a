"""Build the configured device from its config section.

Each registry maps a ``kind`` to its config dataclass and the dotted path of the
class implementing the interface; the class is imported only when built, so a
missing optional dependency of one driver never breaks another, and raises
:class:`~robotapp.drivers.errors.DriverUnavailable` saying what to install.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from robotapp.drivers.base import MobileBase
from robotapp.drivers.camera import DepthCamera
from robotapp.drivers.clock import Clock
from robotapp.drivers.errors import DriverUnavailable
from robotapp.drivers.kinect2 import missing_dependency as kinect2_missing
from robotapp.drivers.kinect2.config import Kinect2CameraConfig
from robotapp.drivers.playback.config import PlaybackCameraConfig
from robotapp.drivers.robotino.rest_config import RobotinoRestConfig
from robotapp.drivers.robotino.serial_config import RobotinoSerialConfig
from robotapp.drivers.sim.config import KinematicBaseConfig, SimCameraConfig, SimWorldBaseConfig
from robotapp.drivers.speaker import Speaker
from robotapp.drivers.speech.config import LogSpeakerConfig, Pyttsx3SpeakerConfig


@dataclass(frozen=True)
class DriverKind:
    """One implementation of an interface: its config dataclass and its class."""

    config: type
    target: str  # "module:Class"
    summary: str
    world: bool = False  # part of the closed-loop world: built by make_sim_world, not alone
    #: run when a config chooses this kind: why it cannot be used here (e.g. an optional
    #: dependency missing, saying how to install it), or None
    check: Callable[[], str | None] | None = None

    def load(self) -> type:
        module_name, _, class_name = self.target.partition(":")
        try:
            module = importlib.import_module(module_name)
        except ImportError as exc:
            raise DriverUnavailable(
                f"driver {self.target} cannot be imported: {exc}; reinstall robotapp "
                "(`pip install robotapp`; in a checkout `make setup`)"
            ) from exc
        return getattr(module, class_name)


CAMERAS: dict[str, DriverKind] = {
    "playback": DriverKind(
        PlaybackCameraConfig,
        "robotapp.drivers.playback.camera:PlaybackCamera",
        "replays a recording folder (docs/recording-format.md)",
    ),
    "sim": DriverKind(
        SimCameraConfig,
        "robotapp.drivers.sim.world:SimCamera",
        "renders the closed-loop simulated world of a scenario from the simulated robot",
        world=True,
    ),
    "kinect2": DriverKind(
        Kinect2CameraConfig,
        "robotapp.drivers.kinect2.camera:Kinect2Camera",
        "Kinect v2 through libfreenect2 (pylibfreenect2, the extra `kinect`; docs/hardware.md)",
        check=kinect2_missing,
    ),
}

BASES: dict[str, DriverKind] = {
    "kinematic": DriverKind(
        KinematicBaseConfig,
        "robotapp.drivers.sim.kinematic_base:KinematicBase",
        "simulated holonomic base with velocity and acceleration limits and odometry",
    ),
    "sim": DriverKind(
        SimWorldBaseConfig,
        "robotapp.drivers.sim.world:SimWorldBase",
        "the robot of the closed-loop simulated world (moves the sim camera's view)",
        world=True,
    ),
    "robotino_rest": DriverKind(
        RobotinoRestConfig,
        "robotapp.drivers.robotino.rest:RobotinoRestBase",
        "Festo Robotino 3/4 over its REST API (HTTP; robot software V4 and later)",
    ),
    "robotino_serial": DriverKind(
        RobotinoSerialConfig,
        "robotapp.drivers.robotino.serial_base:RobotinoSerialBase",
        "Festo Robotino 3/4 (or 2) through its I/O board's serial port (controld3 stopped)",
    ),
}

SPEAKERS: dict[str, DriverKind] = {
    "log": DriverKind(
        LogSpeakerConfig,
        "robotapp.drivers.speech.log_speaker:LogSpeaker",
        "logs and records utterances",
    ),
    "pyttsx3": DriverKind(
        Pyttsx3SpeakerConfig,
        "robotapp.drivers.speech.pyttsx3_speaker:Pyttsx3Speaker",
        "speaks through pyttsx3 and espeak-ng in a worker thread",
    ),
}


def _build(registry: dict[str, DriverKind], what: str, kind: str, *args: Any) -> Any:
    try:
        entry = registry[kind]
    except KeyError:
        raise DriverUnavailable(
            f"unknown {what} kind {kind!r}; known: {', '.join(sorted(registry))}"
        ) from None
    if entry.world:
        raise DriverUnavailable(
            f"{what} kind {kind!r} is part of the simulated world: build camera and base "
            "together with make_sim_world()"
        )
    return entry.load()(*args)


def make_camera(kind: str, config: Any, clock: Clock) -> DepthCamera:
    """The camera of this kind, built from its config dataclass."""
    return _build(CAMERAS, "camera", kind, config, clock)


def make_base(kind: str, config: Any, clock: Clock) -> MobileBase:
    """The mobile base of this kind, built from its config dataclass."""
    return _build(BASES, "base", kind, config, clock)


def make_speaker(kind: str, config: Any, clock: Clock) -> Speaker:
    """The speaker of this kind, built from its config dataclass."""
    return _build(SPEAKERS, "speech", kind, config, clock)


def make_camera_and_base(
    camera_kind: str, camera_config: Any, base_kind: str, base_config: Any, clock: Clock
) -> tuple[DepthCamera, MobileBase]:
    """The camera and the base of these kinds. Kinds that are part of the closed-loop
    simulated world (``world``: both "sim", as config validation ensures) are built
    together: one world moves the robot and renders what its camera sees."""
    if CAMERAS[camera_kind].world or BASES[base_kind].world:
        return make_sim_world(camera_config, base_config, clock)
    return make_camera(camera_kind, camera_config, clock), make_base(base_kind, base_config, clock)


def make_sim_world(camera_config: Any, base_config: Any, clock: Clock) -> tuple[Any, Any]:
    """The camera and the base of one closed-loop simulated world (kinds "sim")."""
    from robotapp.drivers.sim.world import SimWorld

    world = SimWorld.from_file(camera_config.scenario, base_config, clock)
    return world.camera, world.base
