"""Building one run's parts from the validated configuration (no loop, no I/O).

Each ``[section] kind`` names a registry entry (drivers/factory.py, perception/registry.py,
behaviors/registry.py) whose ``build`` makes the part; the simulated world's camera and
base are built together (one world moves both).
"""

from __future__ import annotations

import dataclasses
import logging
from pathlib import Path
from typing import Any

from robotapp.behaviors.behavior import Behavior
from robotapp.behaviors.registry import BEHAVIORS
from robotapp.drivers import factory
from robotapp.drivers.base import MobileBase
from robotapp.drivers.camera import CameraRecordConfig, DepthCamera
from robotapp.drivers.clock import Clock, MonotonicClock, VirtualClock
from robotapp.drivers.speaker import Speaker
from robotapp.perception.registry import PIPELINES
from robotapp.perception.types import PerceptionPipeline
from robotapp.runtime.config import AppConfig
from robotapp.runtime.events import EventLog
from robotapp.runtime.recorder import FrameRecorder

log = logging.getLogger("robotapp")


def make_clock(config: AppConfig) -> Clock:
    """The clock ``[service] clock`` names (virtual only for the simulated world)."""
    return VirtualClock() if config.service.clock == "virtual" else MonotonicClock()


def resolve_camera_options(config: AppConfig) -> Any:
    """The camera options, with an empty playback path replaced by the built-in sample."""
    options = config.camera.options
    if config.camera.kind == "playback" and not options.path:
        from robotapp.world.sample import default_cache_dir, ensure_sample_recording

        path = ensure_sample_recording(default_cache_dir())
        log.info("camera: built-in sample recording %s", path)
        options = dataclasses.replace(options, path=str(path))
    return options


def build_devices(
    config: AppConfig,
    clock: Clock,
    camera: DepthCamera | None = None,
    base: MobileBase | None = None,
    speaker: Speaker | None = None,
) -> tuple[DepthCamera, MobileBase, Speaker]:
    """The camera, base and speaker of ``[camera]``, ``[base]`` and ``[speech]``; a part
    given is kept (tests and tools inject their own); the simulated world's camera and base
    come together (:func:`robotapp.drivers.factory.make_camera_and_base`)."""
    if camera is None and base is None:
        camera, base = factory.make_camera_and_base(
            config.camera.kind,
            resolve_camera_options(config),
            config.base.kind,
            config.base.options,
            clock,
        )
    camera = camera or factory.make_camera(
        config.camera.kind, resolve_camera_options(config), clock
    )
    base = base or factory.make_base(config.base.kind, config.base.options, clock)
    speaker = speaker or factory.make_speaker(config.speech.kind, config.speech.options, clock)
    return camera, base, speaker


def build_pipeline(config: AppConfig) -> PerceptionPipeline:
    """The ``[perception]`` pipeline, given the ``[tracking]`` options."""
    return PIPELINES[config.perception.kind].build(config.perception.options, config.tracking)


def build_behavior(config: AppConfig) -> Behavior:
    """The ``[guidance]`` behaviour, given the ``[navigation]`` options."""
    return BEHAVIORS[config.guidance.kind].build(config.guidance.options, config.navigation)


def build_recorder(config: AppConfig, events: EventLog) -> FrameRecorder | None:
    """The recorder of ``[camera] record`` (every camera kind has the option), or None when
    it is empty. Its ``source``: the camera's kind and options, and the config file."""
    options = config.camera.options
    if not options.record:
        return None
    shared = {f.name for f in dataclasses.fields(CameraRecordConfig)}
    settings = ", ".join(
        f"{f.name} = {getattr(options, f.name)!r}"
        for f in dataclasses.fields(options)
        if f.name not in shared
    )
    source = (
        f"robotapp: [camera] kind = {config.camera.kind!r} ({settings}), config {config.source}"
    )
    return FrameRecorder(Path(options.record), options.record_min_free_mb, events, source=source)
