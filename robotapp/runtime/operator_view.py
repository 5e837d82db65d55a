"""The operator view of a run (``[view]``, robotapp/view/, docs/view.md): the live
Foxglove view and the video recorder, fed from the perception thread.

Either failing to start (foxglove-sdk or imageio-ffmpeg missing, the port taken) is
logged and the run goes on without it: the operator view never stops the robot.
"""

from __future__ import annotations

import asyncio
import logging
from typing import Any

from robotapp.common.types import DepthFrame
from robotapp.drivers.clock import Clock, VirtualClock
from robotapp.perception.types import PeopleEstimate
from robotapp.runtime.config import AppConfig
from robotapp.runtime.events import EventLog

log = logging.getLogger("robotapp")


class OperatorView:
    """Builds what ``[view]`` asks for; :meth:`observe` is the perception worker's observer."""

    def __init__(self, config: AppConfig, clock: Clock, events: EventLog) -> None:
        self.config = config
        self.clock = clock
        self.events = events
        self.state: Any = None  # the ViewState the event log keeps up to date
        self.live: Any = None
        self.recorder: Any = None

    @property
    def wanted(self) -> bool:
        return bool(self.config.view.live or self.config.view.video)

    def start(self, camera_fps: float | None) -> bool:
        """Start the live view and/or the recorder; True when one of them runs."""
        if not self.wanted:
            return False
        from robotapp.behaviors.guidance import GuidanceConfig
        from robotapp.view.frame import ViewState

        view = self.config.view
        options = self.config.guidance.options
        guidance = options if isinstance(options, GuidanceConfig) else GuidanceConfig()
        navigation = self.config.navigation
        self.state = ViewState()
        self.events.listeners.append(self.state.apply)
        if view.live:
            try:
                from robotapp.view.live import LiveView

                live = LiveView(view, guidance, navigation)
                live.start()
                self.live = live
                self.events.emit("live_view", url=f"ws://{view.host}:{live.port}")
            except Exception as exc:  # ImportError (no extra), OSError / RuntimeError (port)
                log.error("live view not started: %s", exc)
                self.events.emit("view_failed", what="live", error=str(exc))
        if view.video:
            try:
                from robotapp.view.recorder import ViewRecorder

                self.recorder = ViewRecorder(
                    view.video,
                    camera_fps or view.video_fps,
                    guidance,
                    navigation,
                    lossless=isinstance(self.clock, VirtualClock),
                )
            except Exception as exc:
                log.error("video %s not recorded: %s", view.video, exc)
                self.events.emit("view_failed", what="video", error=str(exc))
        return self.live is not None or self.recorder is not None

    def observe(self, frame: DepthFrame, estimate: PeopleEstimate) -> None:
        """In the perception thread: one view frame to the live view and the recorder."""
        from robotapp.view.frame import ViewFrame

        state = self.state
        view = ViewFrame(
            frame=frame,
            estimate=estimate,
            proposals=estimate.proposal_boxes,
            state=state.state,
            said=state.said,
            decision=state.decision,
            t=self.clock.now() - self.events.start,
        )
        if self.live is not None:
            self.live.offer(view)
        if self.recorder is not None:
            self.recorder.offer(view)

    async def stop(self) -> None:
        if self.live is not None:
            await asyncio.to_thread(self.live.stop)
            self.live = None
        if self.recorder is not None:
            recorder, self.recorder = self.recorder, None
            path = await asyncio.to_thread(recorder.close)
            if path is not None:
                log.info("video: %s (%d frames)", path, recorder.frames)
                self.events.emit("video", path=str(path), frames=recorder.frames)
