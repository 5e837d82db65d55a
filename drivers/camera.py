"""The depth-camera interface.

Contract: ``await start()`` opens the device; ``async for frame in camera`` yields
:class:`~robotapp.common.types.DepthFrame` objects until the source ends (a recording
without loop) or ``stop()`` is called; ``await stop()`` releases the device and
may be called more than once. Every frame is checked once, at the camera, with
:func:`~robotapp.common.types.depth_problem`: by the driver itself where it can do better
at the source (``checks_depth = True``: the playback camera names the file, the Kinect
drops a bad frame in its device thread), else here, on each frame :meth:`DepthCamera.frames`
yields. A frame that fails is dropped, logged (rate-limited) and counted in ``stats`` by
reason rather than raised: one bad frame never ends the stream, and nothing after the
camera checks the depth again.

Optional capabilities, declared here with their defaults so the composition never probes
for them: :attr:`nominal_fps` (the rate the source delivers at, if it knows),
:meth:`set_odometry_source` (a live camera stamps each frame with the base's latest
odometry; sources whose frames carry their own ignore it), :attr:`status_text` (a
device's own link state for ``STATUS=``, None when there is nothing to say) and
:meth:`frame_truth` (the ground truth of a frame it delivered, for a source that knows it:
the simulated world).

Options every camera kind shares: :class:`CameraRecordConfig`, the base of each kind's
config dataclass (``[camera] record``, ``record_min_free_mb``: the app records every frame
the camera delivered, robotapp/runtime/recorder.py, docs/recording-format.md).
"""

from __future__ import annotations

import abc
import logging
from collections import Counter
from collections.abc import AsyncIterator, Callable
from dataclasses import dataclass, field
from typing import Any

from robotapp.common.limited_log import LimitedLogger
from robotapp.common.options import option
from robotapp.common.types import DepthFrame, Pose2D, depth_problem

log = logging.getLogger("robotapp.camera")


@dataclass
class CameraRecordConfig:
    """The ``[camera]`` options of every kind (each kind's config dataclass inherits them):
    recording every frame the camera delivered (robotapp/runtime/recorder.py)."""

    record: str = option(
        "",
        "folder to record every frame the camera delivers into (docs/recording-format.md): "
        "each run writes a new subfolder named by its UTC start time (YYYYMMDDTHHMMSSZ), with "
        "the odometry, the velocity command in force and, in the simulated world, the ground "
        "truth of each frame; empty = no recording",
        path="out-dir",
    )
    record_min_free_mb: float = option(
        500.0,
        "recording stops (once, with a warning and an event; the robot runs on) when the disk "
        "of 'record' has less than this many MB (10^6 bytes) free: checked before the first "
        "frame and every second while recording",
        min=0.0,
    )


@dataclass
class CameraStats:
    """Counters a camera keeps: frames delivered, and frames dropped by reason."""

    frames: int = 0
    bad_frames: int = 0
    bad_reasons: Counter[str] = field(default_factory=Counter)

    def count_bad(self, reason: str) -> None:
        self.bad_frames += 1
        self.bad_reasons[reason] += 1


class DepthCamera(abc.ABC):
    """A source of depth frames."""

    #: True for a driver that checks each frame with depth_problem itself, at its source;
    #: the interface then does not check it again (module docstring)
    checks_depth: bool = False

    def __init__(self) -> None:
        self.stats = CameraStats()
        self._bad_log = LimitedLogger(log)

    @abc.abstractmethod
    async def start(self) -> None:
        """Open the device or source."""

    @abc.abstractmethod
    async def stop(self) -> None:
        """Release the device; ends any iteration in progress. Idempotent."""

    @abc.abstractmethod
    def frames(self) -> AsyncIterator[DepthFrame]:
        """The frames, in capture order, until the source ends or stop() is called."""

    def __aiter__(self) -> AsyncIterator[DepthFrame]:
        return self.frames() if self.checks_depth else self._checked(self.frames())

    async def _checked(self, frames: AsyncIterator[DepthFrame]) -> AsyncIterator[DepthFrame]:
        """The frames that pass :func:`depth_problem`; the others counted and logged."""
        async for frame in frames:
            problem = depth_problem(frame.depth, frame.intrinsics)
            if problem is None:
                yield frame
                continue
            self.stats.count_bad(problem)
            self._bad_log.warning(
                "frame %d dropped: %s (%d bad so far)", frame.seq, problem, self.stats.bad_frames
            )

    # -- optional capabilities (module docstring) -------------------------------------
    @property
    def nominal_fps(self) -> float | None:
        """Frames per second the source delivers at, or None when it cannot say."""
        return None

    def set_odometry_source(self, source: Callable[[], Pose2D]) -> None:  # noqa: B027
        """Stamp each frame with ``source()`` (the base's latest odometry pose); a camera
        whose frames carry their own odometry (a recording, the simulated world) ignores it."""

    @property
    def status_text(self) -> str | None:
        """The device's link state when it has something to report (e.g. "reconnecting"),
        or None."""
        return None

    def frame_truth(self, frame: DepthFrame) -> Any:
        """The ground truth of ``frame``, one this camera delivered last (called right after
        it was yielded), as a JSON-ready object in the recording format's ``truth`` form
        (docs/recording-format.md), or None: a camera that does not know it (every real
        device). Cheap: it runs on the event loop."""
        return None

    async def __aenter__(self) -> DepthCamera:
        await self.start()
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.stop()
