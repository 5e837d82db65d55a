"""The operator view of a run (``[view]``, robotapp/view/, docs/view.md): the live
Foxglove view, its MCAP file and the video recorder, fed from the perception thread.

One :class:`~robotapp.view.live.LiveView` publishes to the server (``[view] live``) and
the MCAP file (``[view] mcap``), either or both. Any of them failing to start
(foxglove-sdk or imageio-ffmpeg missing, the port taken, a folder not writable) is
logged and the run goes on without it: the operator view never stops the robot. The
app's shutdown (the end of the run, SIGTERM, SIGINT) calls :meth:`OperatorView.stop`,
which finishes the MCAP file and the video.
"""

from __future__ import annotations

import asyncio
import dataclasses
import logging
import time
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
        view = self.config.view
        return bool(view.live or view.mcap or view.video)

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
        if view.live or view.mcap:
            self._start_live(view, guidance, navigation)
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

    def _start_live(self, view: Any, guidance: Any, navigation: Any) -> None:
        """The live view and/or its MCAP file; when one of the two fails, the other alone."""
        from robotapp.view.errors import McapError

        while view.live or view.mcap:
            try:
                from robotapp.view.live import LiveView

                live = LiveView(
                    view,
                    guidance,
                    navigation,
                    lossless=isinstance(self.clock, VirtualClock),
                    epoch_offset=time.time() - self.clock.now(),
                    metadata={"config": str(self.config.source)},
                )
                live.start()
            except Exception as exc:  # ImportError (no extra), OSError (port), McapError
                failed_mcap = isinstance(exc, McapError) or not view.live
                what = "mcap" if failed_mcap else "live"
                log.error("%s not started: %s", "MCAP file" if what == "mcap" else "live view", exc)
                self.events.emit("view_failed", what=what, error=str(exc))
                if isinstance(exc, ImportError):
                    return
                view = dataclasses.replace(
                    view, **({"mcap": ""} if what == "mcap" else {"live": False})
                )
                continue
            self.live = live
            if view.live:
                self.events.emit("live_view", url=f"ws://{view.host}:{live.port}")
            return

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
            live, self.live = self.live, None
            await asyncio.to_thread(live.stop)
            if live.mcap_written is not None:
                log.info("MCAP: %s (%d frames)", live.mcap_written, live.published)
                self.events.emit("mcap", path=str(live.mcap_written), frames=live.published)
        if self.recorder is not None:
            recorder, self.recorder = self.recorder, None
            path = await asyncio.to_thread(recorder.close)
            if path is not None:
                log.info("video: %s (%d frames)", path, recorder.frames)
                self.events.emit("video", path=str(path), frames=recorder.frames)
