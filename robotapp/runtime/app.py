"""The asyncio application: one frame's way from the camera to the base.

camera task -> latest-frame mailbox (old frames dropped, counted) -> perception
worker thread -> behaviour (on the loop, per estimate) -> motion governor (the
only writer to the base, fixed rate) -> base. Prompts go through a bounded
speech queue to the speaker. A service task pings the systemd watchdog only
while the perception worker and the governor are alive, and sends STATUS=.

Shutdown (SIGTERM, SIGINT, the source ending, ``max_runtime_s``, or a failure):
zero velocity first, STOPPING=1, then tasks are cancelled and drivers closed,
all within ``service.shutdown_timeout_s``. :meth:`App.run` returns the exit code:
0 clean, 1 runtime failure.
"""

from __future__ import annotations

import asyncio
import contextlib
import dataclasses
import inspect
import logging
import signal
import sys
import threading
import time
from collections.abc import Awaitable
from typing import Any

from behaviors.behavior import Behavior
from behaviors.registry import BEHAVIORS
from drivers import factory
from drivers.base import MobileBase
from drivers.camera import DepthCamera
from drivers.clock import Clock, MonotonicClock, VirtualClock
from drivers.errors import DriverError
from drivers.speaker import Speaker
from robotapp.common.types import DepthFrame, Pose2D, depth_problem
from robotapp.perception.registry import PIPELINES
from robotapp.perception.types import PeopleEstimate, PerceptionPipeline
from robotapp.runtime.config import AppConfig
from robotapp.runtime.events import EventLog, wall_clock
from robotapp.runtime.governor import MotionGovernor
from robotapp.runtime.mailbox import LatestMailbox
from robotapp.runtime.systemd import Notifier
from robotapp.runtime.worker import PerceptionWorker

log = logging.getLogger("robotapp")

#: Prompts waiting to be spoken; when the speaker falls this far behind, the oldest is dropped.
SPEECH_QUEUE_SIZE = 8


def resolve_camera_options(config: AppConfig) -> Any:
    """The camera options, with an empty playback path replaced by the built-in sample."""
    options = config.camera.options
    if config.camera.kind == "playback" and not options.path:
        from robotapp.world.sample import default_cache_dir, ensure_sample_recording

        path = ensure_sample_recording(default_cache_dir())
        log.info("camera: built-in sample recording %s", path)
        options = dataclasses.replace(options, path=str(path))
    return options


def make_clock(config: AppConfig) -> Clock:
    """The clock ``[service] clock`` names (virtual only for the simulated world)."""
    return VirtualClock() if config.service.clock == "virtual" else MonotonicClock()


def build_pipeline(config: AppConfig) -> PerceptionPipeline:
    """The ``[perception]`` pipeline; one that tracks gets the ``[tracking]`` options."""
    cls = PIPELINES[config.perception.kind][1]
    if getattr(cls, "tracks", False):
        return cls(config.perception.options, tracking=config.tracking)
    return cls(config.perception.options)


def build_behavior(config: AppConfig) -> Behavior:
    """The ``[guidance]`` behaviour; one that drives gets a Navigator of ``[navigation]``."""
    cls = BEHAVIORS[config.guidance.kind][1]
    if getattr(cls, "navigates", False):
        from behaviors.navigation import Navigator

        return cls(config.guidance.options, navigator=Navigator(config.navigation))
    return cls(config.guidance.options)


class App:
    """Owns the drivers, the tasks and the worker thread of one run."""

    def __init__(
        self,
        config: AppConfig,
        *,
        clock: Clock | None = None,
        notifier: Notifier | None = None,
        camera: DepthCamera | None = None,
        base: MobileBase | None = None,
        speaker: Speaker | None = None,
        pipeline: PerceptionPipeline | None = None,
        behavior: Behavior | None = None,
    ) -> None:
        self.config = config
        self.clock = clock or make_clock(config)
        self.notifier = notifier or Notifier()
        self.events = EventLog(
            config.logging.event_log or None,
            self.clock,
            echo=sys.stdout if config.logging.echo_events else None,
        )
        if config.camera.kind == "sim" and camera is None and base is None:
            camera, base = factory.make_sim_world(
                config.camera.options, config.base.options, self.clock
            )
        self.camera = camera or factory.make_camera(
            config.camera.kind, resolve_camera_options(config), self.clock
        )
        self.base = base or factory.make_base(config.base.kind, config.base.options, self.clock)
        self.speaker = speaker or factory.make_speaker(
            config.speech.kind, config.speech.options, self.clock
        )
        self.behavior = behavior or build_behavior(config)
        self.governor = MotionGovernor(config.motion, self.base, self.clock, self.events)
        if getattr(self.camera, "odom_source", False) is None:  # a live camera (kinect2)
            self.camera.odom_source = self._odometry  # type: ignore[attr-defined]
        self.mailbox: LatestMailbox[DepthFrame] = LatestMailbox()
        self.worker = PerceptionWorker(
            pipeline or build_pipeline(config), self.mailbox, self._from_worker
        )
        self.latest_estimate: PeopleEstimate | None = None
        self.behavior_state = ""
        self.frames = 0
        self.bad_frames = 0
        self.estimates = 0
        self.spoken = 0
        self.speech_dropped = 0
        self.exit_code = 0
        self.stop_reason = ""
        self._loop: asyncio.AbstractEventLoop | None = None
        self._stop = asyncio.Event()
        self._estimate_ready = asyncio.Event()
        self._speech: asyncio.Queue[str] = asyncio.Queue(SPEECH_QUEUE_SIZE)
        self._camera_state = "starting"
        self._stopping = False
        # virtual clock: a frame's estimate is handed on at its stamp + this (0: at once)
        virtual = isinstance(self.clock, VirtualClock)
        self._latency = config.service.virtual_latency_s if virtual else 0.0
        self._deliveries: set[asyncio.Task[None]] = set()  # estimates not yet due
        # the operator view ([view]): built in run() when live or video is configured
        self.view_state: Any = None
        self.live_view: Any = None
        self.recorder: Any = None

    # -- lifecycle --------------------------------------------------------------
    def request_stop(self, reason: str, exit_code: int = 0) -> None:
        """Begin a shutdown (idempotent; the first reason and a failure code win)."""
        if not self.stop_reason:
            self.stop_reason = reason
            log.info("stopping: %s", reason)
        self.exit_code = max(self.exit_code, exit_code)
        self._stop.set()

    async def run(self) -> int:
        """Run until stopped; returns the exit code."""
        self._loop = asyncio.get_running_loop()
        self._install_signal_handlers()
        advancer = None
        if isinstance(self.clock, VirtualClock):
            if self._latency > 0:  # perception takes virtual time: due `latency` after a frame
                self.clock.add_busy_check(lambda: self.mailbox.full)
                self.clock.add_horizon(self._perception_due)
            else:  # time moves once perception is done too
                self.clock.add_busy_check(lambda: self.mailbox.full or self.worker.busy)
            advancer = asyncio.create_task(self.clock.run(), name="virtual-clock")
        try:
            await self.base.open()
            await self.camera.start()
        except (DriverError, OSError) as exc:
            log.error("drivers failed to start: %s", exc)
            self.events.emit("start_failed", error=str(exc))
            await self._close_drivers()
            if advancer is not None:
                advancer.cancel()
            return 1
        self._camera_state = "ok"
        self._start_view()
        self.worker.start()
        self.governor.start()
        tasks = [
            asyncio.create_task(self._camera_loop(), name="camera"),
            asyncio.create_task(self._behavior_loop(), name="behaviour"),
            asyncio.create_task(self._speech_loop(), name="speech"),
            asyncio.create_task(self._service_loop(), name="service"),
        ]
        if self.config.service.max_runtime_s > 0:
            tasks.append(asyncio.create_task(self._runtime_limit(), name="runtime-limit"))
        if advancer is not None:
            tasks.append(advancer)
        assert self.governor._task is not None
        watched = [*tasks, self.governor._task]
        self.notifier.ready()
        self.notifier.status(self.status_line())
        self.events.emit("started", config=str(self.config.source), wall=wall_clock())
        log.info(
            "running: camera %s, base %s, speech %s, perception %s, guidance %s",
            self.config.camera.kind,
            self.config.base.kind,
            self.config.speech.kind,
            self.config.perception.kind,
            self.config.guidance.kind,
        )
        stop_wait = asyncio.create_task(self._stop.wait(), name="stop-wait")
        try:
            done, _ = await asyncio.wait([stop_wait, *watched], return_when=asyncio.FIRST_COMPLETED)
            for task in done:
                if task is not stop_wait and not task.cancelled() and task.exception():
                    exc = task.exception()
                    log.error("task %s failed: %r", task.get_name(), exc, exc_info=exc)
                    self.request_stop(f"task {task.get_name()} failed: {exc!r}", 1)
                elif task is not stop_wait and not self._stop.is_set():
                    self.request_stop(f"task {task.get_name()} ended", 1)
        finally:
            await self._shutdown([stop_wait, *tasks])
        return self.exit_code

    async def _shutdown(self, tasks: list[asyncio.Task[Any]]) -> None:
        self._stopping = True
        deadline = self.clock.now() + self.config.service.shutdown_timeout_s
        zero_sent = await self.governor.shutdown(timeout=0.3)  # zero velocity first
        self.notifier.stopping()
        self.events.emit("stopping", reason=self.stop_reason, zero_sent=zero_sent)
        for task in [*tasks, *self._deliveries]:  # estimates not yet due are dropped
            task.cancel()
        await asyncio.wait([*tasks, *self._deliveries], timeout=self._left(deadline, 0.4))
        self.mailbox.close()
        await self._bounded(self.camera.stop(), self._left(deadline, 0.3), "camera.stop")
        stopped = await asyncio.to_thread(self.worker.stop, self._left(deadline, 0.4))
        if not stopped:
            log.error("perception worker did not stop in time (left behind: daemon thread)")
        await self._stop_view()
        await self._close_drivers(deadline)
        self.notifier.status(f"stopped: {self.stop_reason}")
        log.info("summary: %s", self.status_line())
        self.events.emit("stopped", exit_code=self.exit_code, summary=self.status_line())
        self.events.close()
        self.notifier.close()

    async def _close_drivers(self, deadline: float | None = None) -> None:
        if deadline is None:
            deadline = self.clock.now() + 1.0
        await self._bounded(self.speaker.close(), self._left(deadline, 0.5), "speaker.close")
        await self._bounded(self.base.close(), self._left(deadline, 0.3), "base.close")

    def _left(self, deadline: float, cap: float) -> float:
        return max(0.05, min(cap, deadline - self.clock.now()))

    async def _bounded(self, awaitable: Awaitable[Any], timeout: float, what: str) -> None:
        try:
            async with asyncio.timeout(timeout):  # not wait_for: see governor._within
                await awaitable
        except TimeoutError:
            log.error("%s did not finish within %.2f s", what, timeout)
        except Exception as exc:
            log.error("%s failed: %s", what, exc)

    def _install_signal_handlers(self) -> None:
        if threading.current_thread() is not threading.main_thread():
            return
        assert self._loop is not None
        for sig in (signal.SIGTERM, signal.SIGINT):
            with contextlib.suppress(NotImplementedError, RuntimeError):
                self._loop.add_signal_handler(sig, self.request_stop, sig.name)

    # -- tasks ------------------------------------------------------------------
    async def _camera_loop(self) -> None:
        """Frames into the mailbox; a failing camera is restarted with backoff."""
        failures = 0
        while True:
            try:
                async for frame in self.camera:
                    problem = depth_problem(frame.depth, frame.intrinsics)
                    if problem:
                        self.bad_frames += 1
                        if self.bad_frames <= 5 or self.bad_frames % 100 == 0:
                            log.warning(
                                "frame %d dropped: %s (%d bad so far)",
                                frame.seq,
                                problem,
                                self.bad_frames,
                            )
                        continue
                    self.mailbox.put(frame)
                    self.frames += 1
                    failures = 0
                    self._camera_state = "ok"
                self.request_stop("camera stream ended")
                return
            except Exception as exc:  # any camera failure: restart it, never end the loop
                failures += 1
                delay = min(0.5 * 2 ** (failures - 1), self.config.service.camera_retry_max_s)
                self._camera_state = "reconnecting"
                log.error(
                    "camera failed (%s); restarting in %.1f s (attempt %d)",
                    exc,
                    delay,
                    failures,
                    exc_info=not isinstance(exc, DriverError),  # a bug, not a device: traceback
                )
                self.events.emit("camera_failed", error=str(exc), retry_in_s=delay)
                await self._bounded(self.camera.stop(), 1.0, "camera.stop")
                await self.clock.sleep(delay)
                try:
                    await self.camera.start()
                except Exception as start_exc:
                    log.error("camera restart failed: %s", start_exc)

    def _from_worker(self, estimate: PeopleEstimate) -> None:
        """Called in the worker thread: hand the estimate to the event loop."""
        loop = self._loop
        if loop is None or self._stopping:
            return
        deliver = self._deliver_later if self._latency > 0 else self._on_estimate
        with contextlib.suppress(RuntimeError):  # the loop closed during shutdown
            loop.call_soon_threadsafe(deliver, estimate)

    def _perception_due(self) -> float | None:
        """The virtual time the frame being perceived is due at (``virtual_latency_s``)."""
        stamp = self.worker.busy_stamp
        return stamp + self._latency if self.worker.busy and stamp is not None else None

    def _deliver_later(self, estimate: PeopleEstimate) -> None:
        """Hand ``estimate`` on at exactly its stamp + ``virtual_latency_s`` of virtual time."""

        async def deliver() -> None:
            await self.clock.sleep(estimate.stamp + self._latency - self.clock.now())
            if not self._stopping:
                self._on_estimate(estimate)

        task = asyncio.ensure_future(deliver())
        self._deliveries.add(task)
        task.add_done_callback(self._deliveries.discard)

    # -- the operator view (robotapp/view/, docs/view.md) ------------------------------
    def _start_view(self) -> None:
        """Start the live view and/or the video recorder of ``[view]``; either failing
        (foxglove-sdk or imageio-ffmpeg missing, the port taken) is logged and the run
        goes on without it: the operator view never stops the robot."""
        view = self.config.view
        if not (view.live or view.video):
            return
        from behaviors.guidance import GuidanceConfig
        from robotapp.view.frame import ViewState

        options = self.config.guidance.options
        guidance = options if isinstance(options, GuidanceConfig) else GuidanceConfig()
        navigation = self.config.navigation
        self.view_state = ViewState()
        self.events.listeners.append(self.view_state.apply)
        if view.live:
            try:
                from robotapp.view.live import LiveView

                live = LiveView(view, guidance, navigation)
                live.start()
                self.live_view = live
                self.events.emit("live_view", url=f"ws://{view.host}:{live.port}")
            except Exception as exc:  # ImportError (no extra), OSError / RuntimeError (port)
                log.error("live view not started: %s", exc)
                self.events.emit("view_failed", what="live", error=str(exc))
        if view.video:
            try:
                from robotapp.view.recorder import ViewRecorder

                fps = getattr(self.camera, "nominal_fps", None) or view.video_fps
                self.recorder = ViewRecorder(
                    view.video,
                    fps,
                    guidance,
                    navigation,
                    lossless=isinstance(self.clock, VirtualClock),
                )
            except Exception as exc:
                log.error("video %s not recorded: %s", view.video, exc)
                self.events.emit("view_failed", what="video", error=str(exc))
        if self.live_view is not None or self.recorder is not None:
            self.worker.observers.append(self._observe)

    def _observe(self, frame: DepthFrame, estimate: PeopleEstimate) -> None:
        """In the perception thread: one view frame to the live view and the recorder."""
        from robotapp.view.frame import ViewFrame

        state = self.view_state
        view = ViewFrame(
            frame=frame,
            estimate=estimate,
            proposals=estimate.proposal_boxes,
            state=state.state,
            said=state.said,
            decision=state.decision,
            t=self.clock.now() - self.events.start,
        )
        if self.live_view is not None:
            self.live_view.offer(view)
        if self.recorder is not None:
            self.recorder.offer(view)

    async def _stop_view(self) -> None:
        if self.live_view is not None:
            await asyncio.to_thread(self.live_view.stop)
            self.live_view = None
        if self.recorder is not None:
            recorder, self.recorder = self.recorder, None
            path = await asyncio.to_thread(recorder.close)
            if path is not None:
                log.info("video: %s (%d frames)", path, recorder.frames)
                self.events.emit("video", path=str(path), frames=recorder.frames)

    def _odometry(self) -> Pose2D:
        """The base's latest odometry pose (the governor reads it at its rate), for a
        camera that cannot know it: each of its frames is stamped with it."""
        state = self.governor.last_state
        return state.pose if state is not None else Pose2D()

    def _on_estimate(self, estimate: PeopleEstimate) -> None:
        self.latest_estimate = estimate
        self.estimates += 1
        self.governor.perception_updated(estimate.stamp)
        self._estimate_ready.set()

    async def _behavior_loop(self) -> None:
        failures = 0
        while True:
            await self._estimate_ready.wait()
            self._estimate_ready.clear()
            estimate = self.latest_estimate
            if estimate is None:
                continue
            set_fault = getattr(self.behavior, "set_fault", None)
            if set_fault is not None:  # the governor's view of the base driver
                set_fault("base driver error" if self.governor.reason == "driver_error" else None)
            try:
                decision = self.behavior.update(
                    estimate, self.governor.last_state, self.clock.now()
                )
                if inspect.isawaitable(decision):
                    decision = await decision
            except Exception:
                failures += 1
                if failures <= 3 or failures % 100 == 0:
                    log.exception("behaviour failed (%d times); robot held", failures)
                continue
            if decision.velocity is not None:
                self.governor.request(decision.velocity)
            for kind, fields in decision.events:
                self.events.emit(kind, **fields)
            for text in decision.say:
                self.say(text)
            if decision.state != self.behavior_state:
                log.info("behaviour: %s -> %s", self.behavior_state or "-", decision.state)
                self.events.emit("behaviour", state=decision.state, previous=self.behavior_state)
                self.behavior_state = decision.state

    def say(self, text: str) -> None:
        """Queue a prompt; if the speaker is this far behind, the oldest prompt is dropped."""
        if self._speech.full():
            dropped = self._speech.get_nowait()
            self.speech_dropped += 1
            log.warning("speech queue full: dropped %r", dropped)
        self._speech.put_nowait(text)

    async def _speech_loop(self) -> None:
        while True:
            text = await self._speech.get()
            try:
                await self.speaker.say(text)
            except Exception as exc:  # a failing speaker never stops the app
                log.warning("speech failed for %r: %s", text, exc or type(exc).__name__)
                self.events.emit("say_failed", text=text, error=str(exc) or type(exc).__name__)
                continue
            self.spoken += 1
            self.events.emit("say", text=text)

    async def _service_loop(self) -> None:
        """Watchdog pings while healthy, STATUS= every status interval."""
        service = self.config.service
        ping_every = self.notifier.watchdog_interval_s if service.watchdog else None
        tick = min(x for x in (ping_every, service.status_interval_s, 0.5) if x)
        next_status = self.clock.now()
        withheld = False
        while True:
            now = self.clock.now()
            healthy, why = self.health()
            if ping_every is not None:
                if healthy:
                    self.notifier.watchdog()
                    if withheld:
                        log.warning("healthy again: watchdog pings resumed")
                    withheld = False
                elif not withheld:
                    log.error("withholding watchdog pings: %s", why)
                    self.events.emit("unhealthy", why=why)
                    withheld = True
            if now >= next_status:
                self.notifier.status(self.status_line())
                next_status = now + service.status_interval_s
            await self.clock.sleep(tick)

    async def _runtime_limit(self) -> None:
        await self.clock.sleep(self.config.service.max_runtime_s)
        self.request_stop(f"max_runtime_s = {self.config.service.max_runtime_s} reached")

    # -- reporting --------------------------------------------------------------
    def health(self) -> tuple[bool, str]:
        """(healthy, why not): the perception worker and the governor must be ticking, in
        real time (the watchdog's), whatever the app's clock."""
        stall = self.config.service.stall_timeout_s
        if not self.worker.alive(stall):
            return False, f"perception worker stuck for more than {stall} s"
        if time.monotonic() - self.governor.alive_at > stall:
            return False, f"motion governor stuck for more than {stall} s"
        return True, ""

    def status_line(self) -> str:
        """A one-line summary for STATUS= and the log."""
        stats = self.worker.stats
        people = len(self.latest_estimate.people) if self.latest_estimate else 0
        camera_bad = self.camera.stats.bad_frames + self.bad_frames
        base_link = getattr(self.base, "status_text", None)  # a real base's link state
        device = getattr(self.camera, "state", None)  # a live camera's own link (kinect2)
        device = f" (device {device})" if isinstance(device, str) and device != "ok" else ""
        return (
            f"camera {self._camera_state}{device}: {self.frames} frames, "
            f"{self.mailbox.dropped} dropped, "
            f"{camera_bad} bad | perception {stats.processed} done, "
            f"{stats.mean_latency_s * 1e3:.1f} ms, {stats.errors} errors | people {people} | "
            f"motion {self.governor.reason}, {self.governor.sent} commands, "
            f"{self.governor.errors} errors | said {self.spoken}"
            + (f" | base {base_link}" if isinstance(base_link, str) else "")
        )
