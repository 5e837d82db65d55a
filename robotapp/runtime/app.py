"""The asyncio application: one run's parts, put together, started and stopped.

camera task -> latest-frame mailbox (old frames dropped, counted) -> perception worker
thread -> estimate delivery -> behaviour (on the loop, per estimate) -> motion governor
(the only writer to the base, fixed rate) -> base. Prompts go through a bounded speech
queue to the speaker. With ``[camera] record``, every frame the camera delivered also goes
to the recorder's bounded queue and its writer thread (:mod:`robotapp.runtime.recorder`),
which never holds the loop and whose failures never stop the run. A service task pings
the systemd watchdog only while the perception worker and the governor are alive, and
sends STATUS=. The parts are built in :mod:`robotapp.runtime.build`; the tasks are
:mod:`robotapp.runtime.loops`.

Shutdown (SIGTERM, SIGINT, SIGHUP or SIGQUIT, all alike; the source ending,
``max_runtime_s``, or a failure): the governor commands zero at once (every command after a
stop request is zero), zero velocity is sent first, STOPPING=1, then tasks are cancelled
and drivers closed, all within ``service.shutdown_timeout_s``. A second signal during the
shutdown ends the process at once (exit status 1) after one more zero, bounded
(:data:`FORCED_EXIT_S`). :meth:`App.run` returns the exit code: 0 clean, 1 runtime failure
(a camera stream that ends without one usable frame is one).
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import math
import os
import signal
import sys
import threading
import time
from collections import Counter
from collections.abc import Awaitable, Coroutine, Iterable
from typing import Any

import numpy as np

from robotapp.behaviors.behavior import Behavior
from robotapp.common.classes import PERSON_CLASSES
from robotapp.common.types import DepthFrame, Pose2D
from robotapp.drivers.base import MobileBase
from robotapp.drivers.camera import DepthCamera
from robotapp.drivers.clock import Clock, VirtualClock
from robotapp.drivers.errors import DriverError
from robotapp.drivers.speaker import Speaker
from robotapp.perception.types import PeopleEstimate, PerceptionPipeline, TrackedPerson
from robotapp.runtime import loops
from robotapp.runtime.build import (
    build_behavior,
    build_devices,
    build_pipeline,
    build_recorder,
    make_clock,
)
from robotapp.runtime.config import AppConfig
from robotapp.runtime.events import EventLog, wall_clock
from robotapp.runtime.governor import MotionGovernor
from robotapp.runtime.operator_view import OperatorView
from robotapp.runtime.systemd import Notifier
from robotapp.runtime.worker import EstimateDelivery, LatestMailbox, PerceptionWorker

log = logging.getLogger("robotapp")

#: Prompts waiting to be spoken; when the speaker falls this far behind, the oldest is dropped.
SPEECH_QUEUE_SIZE = 8

#: The signals that stop the app, all the same way (module docstring).
STOP_SIGNALS = (signal.SIGTERM, signal.SIGINT, signal.SIGHUP, signal.SIGQUIT)

#: After a second signal: the one more zero may take this long, closing the base as long;
#: the process ends within FORCED_EXIT_S even if the event loop is stuck.
FORCED_ZERO_S = 0.2
FORCED_EXIT_S = 1.0


class PeopleSeen:
    """The people perception found over a run, for the summary: the tracks reported in the
    estimates for at least ``min_s`` seconds (first to last stamp; shorter ones are
    blips), each by its final class: the most probable person class of its belief when a
    detection last updated it (a track that coasts on after the person has gone drifts
    towards background before it is deleted; that is not what it was seen as).

    Per estimate (:meth:`update`, on the loop): one dict operation per person reported. A
    track that is no longer reported (deleted, or the tracker was reset) is counted by its
    final class and forgotten, so memory stays bounded however long the run.
    """

    def __init__(self, min_s: float = 1.0) -> None:
        self.min_s = min_s
        self.finished: Counter[str] = Counter()  # tracks gone that lasted, by final class
        self._active: dict[int, tuple[float, float, TrackedPerson]] = {}  # first, last stamp
        self._stamp = -math.inf  # of the latest estimate

    def update(self, estimate: PeopleEstimate) -> None:
        previous, current = self._active, {}
        stamp = estimate.stamp
        if stamp < self._stamp:  # a replay that starts over: the tracker starts over too
            self._finish(previous.values())
            previous = {}
        self._stamp = stamp
        for person in estimate.people:
            entry = previous.pop(person.track_id, None)
            if entry is None:
                current[person.track_id] = (stamp, stamp, person)
            else:  # keep the belief of the last matched frame
                current[person.track_id] = (
                    entry[0],
                    stamp,
                    person if person.is_matched else entry[2],
                )
        if previous:  # no longer reported
            self._finish(previous.values())
        self._active = current

    def _finish(self, tracks: Iterable[tuple[float, float, TrackedPerson]]) -> None:
        for first, last, person in tracks:
            if last - first >= self.min_s:
                self.finished[_person_class(person)] += 1

    def counts(self) -> Counter[str]:
        """Tracks that lasted, by their final class (those still reported included)."""
        counts = Counter(self.finished)
        for first, last, person in self._active.values():
            if last - first >= self.min_s:
                counts[_person_class(person)] += 1
        return counts

    def summary(self) -> str:
        """``seen 0``, ``seen 1 (walker)``, ``seen 3 (2 pedestrian, walker)``: most
        frequent class first, ties in the class list's order."""
        counts = self.counts()
        total = sum(counts.values())
        if not total:
            return "seen 0"
        order = sorted(counts, key=lambda c: (-counts[c], _class_rank(c)))
        classes = ", ".join(c if counts[c] == 1 else f"{counts[c]} {c}" for c in order)
        return f"seen {total} ({classes})"


def _exit_now(code: int) -> None:
    """End the process at once (a second stop signal): the log flushed, nothing else."""
    with contextlib.suppress(Exception):
        logging.shutdown()
        sys.stdout.flush()
        sys.stderr.flush()
    os._exit(code)


def _person_class(person: TrackedPerson) -> str:
    """The most probable of the person classes (index 0 of the belief is background)."""
    return PERSON_CLASSES[int(np.argmax(person.class_probs[1:]))]


def _class_rank(cls: str) -> int:
    return PERSON_CLASSES.index(cls)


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
        self.camera, self.base, self.speaker = build_devices(
            config, self.clock, camera, base, speaker
        )
        self.behavior = behavior or build_behavior(config)
        self.governor = MotionGovernor(config.motion, self.base, self.clock, self.events)
        self.camera.set_odometry_source(self._odometry)
        self.mailbox: LatestMailbox[DepthFrame] = LatestMailbox()
        self.delivery = EstimateDelivery(
            self.clock, config.service.virtual_latency_s, self._on_estimate
        )
        self.worker = PerceptionWorker(
            pipeline or build_pipeline(config), self.mailbox, self.delivery.hand_over
        )
        self.view = OperatorView(config, self.clock, self.events)
        self.recorder = build_recorder(config, self.events)
        if self.recorder is not None and isinstance(self.clock, VirtualClock):
            self.clock.add_busy_check(self.recorder.behind)  # virtual time waits for it
        self.speech: asyncio.Queue[str] = asyncio.Queue(SPEECH_QUEUE_SIZE)
        self.estimate_ready = asyncio.Event()
        self.latest_estimate: PeopleEstimate | None = None
        self.decided: PeopleEstimate | None = None  # the estimate the behaviour last decided on
        self.people_seen = PeopleSeen()
        self.behavior_state = ""
        self.camera_state = "starting"
        self.frames = 0
        self.estimates = 0
        self.spoken = 0
        self.speech_dropped = 0
        self.exit_code = 0
        self.stop_reason = ""
        self._stop = asyncio.Event()
        self._signalled: str | None = None  # the first stop signal's name
        self._shutdown_done = False
        self._forced: asyncio.Task[None] | None = None  # the exit after a second signal

    @property
    def bad_frames(self) -> int:
        """Frames the camera dropped as unusable (the camera interface's check)."""
        return self.camera.stats.bad_frames

    # -- lifecycle --------------------------------------------------------------
    def request_stop(self, reason: str, exit_code: int = 0) -> None:
        """Begin a shutdown (idempotent; the first reason and a failure code win). The
        governor's commands are zero from here on."""
        self.governor.halt()
        if not self.stop_reason:
            self.stop_reason = reason
            log.info("stopping: %s", reason)
        self.exit_code = max(self.exit_code, exit_code)
        self._stop.set()

    async def run(self) -> int:
        """Run until stopped; returns the exit code."""
        loop = asyncio.get_running_loop()
        self._install_signal_handlers(loop)
        self.delivery.attach(loop, self.worker)
        advancer = None
        if isinstance(self.clock, VirtualClock):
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
        self.camera_state = "ok"
        self.governor.camera_started(self.camera.nominal_fps)
        if self.recorder is not None:
            self.recorder.start(loop, self.camera.nominal_fps)
        if self.view.start(self.camera.nominal_fps):
            self.worker.observers.append(self.view.observe)
        self.worker.start()
        governor = self.governor.start()
        tasks = [self._task(loops.camera_loop(self), "camera")]
        tasks.append(self._task(loops.behavior_loop(self), "behavior"))
        tasks.append(self._task(loops.speech_loop(self), "speech"))
        tasks.append(self._task(loops.service_loop(self), "service"))
        if self.config.service.max_runtime_s > 0:
            tasks.append(self._task(loops.runtime_limit(self), "runtime-limit"))
        if advancer is not None:
            tasks.append(advancer)
        self._announce()
        stop_wait = asyncio.create_task(self._stop.wait(), name="stop-wait")
        try:
            await self._watch(stop_wait, [*tasks, governor])
        finally:
            await self._shutdown([stop_wait, *tasks])
        return self.exit_code

    def _task(self, coro: Coroutine[Any, Any, None], name: str) -> asyncio.Task[None]:
        return asyncio.create_task(coro, name=name)

    def _announce(self) -> None:
        self.notifier.ready()
        self.notifier.status(self.status_line())
        self.events.emit("started", config=str(self.config.source), wall=wall_clock())
        config = self.config
        log.info(
            "running: camera %s, base %s, speech %s, perception %s, guidance %s",
            config.camera.kind,
            config.base.kind,
            config.speech.kind,
            config.perception.kind,
            config.guidance.kind,
        )

    async def _watch(self, stop_wait: asyncio.Task[Any], watched: list[asyncio.Task[Any]]) -> None:
        """Until a stop is requested or a task ends: a task that fails or ends stops the run
        with exit code 1."""
        done, _ = await asyncio.wait([stop_wait, *watched], return_when=asyncio.FIRST_COMPLETED)
        for task in done:
            if task is not stop_wait and not task.cancelled() and task.exception():
                exc = task.exception()
                log.error("task %s failed: %r", task.get_name(), exc, exc_info=exc)
                self.request_stop(f"task {task.get_name()} failed: {exc!r}", 1)
            elif task is not stop_wait and not self._stop.is_set():
                self.request_stop(f"task {task.get_name()} ended", 1)

    async def _shutdown(self, tasks: list[asyncio.Task[Any]]) -> None:
        pending = self.delivery.close()  # estimates not yet due are dropped
        deadline = self.clock.now() + self.config.service.shutdown_timeout_s
        zero_sent = await self.governor.shutdown(timeout=0.3)  # zero velocity first
        self.notifier.stopping()
        self.events.emit("stopping", reason=self.stop_reason, zero_sent=zero_sent)
        for task in tasks:
            task.cancel()
        await asyncio.wait([*tasks, *pending], timeout=self._left(deadline, 0.4))
        self.mailbox.close()
        await self.bounded(self.camera.stop(), self._left(deadline, 0.3), "camera.stop")
        stopped, _ = await asyncio.gather(  # the worker thread and the recorder's together
            asyncio.to_thread(self.worker.stop, self._left(deadline, 0.4)),
            self._close_recorder(deadline),
        )
        if not stopped:
            log.error("perception worker did not stop in time (left behind: daemon thread)")
        await self.view.stop()
        await self._close_drivers(deadline)
        self.notifier.status(f"stopped: {self.stop_reason}")
        log.info("summary: %s", self.status_line())
        self.events.emit("stopped", exit_code=self.exit_code, summary=self.status_line())
        self.events.close()
        self.notifier.close()
        self._shutdown_done = True

    async def _close_recorder(self, deadline: float) -> None:
        """Let the recorder write what is waiting and its summary (bounded; it never fails
        the shutdown)."""
        if self.recorder is None:
            return
        try:
            await self.recorder.close(self._left(deadline, 0.6), self.stop_reason)
        except Exception as exc:
            log.error("closing the recorder failed: %s", exc)

    async def _close_drivers(self, deadline: float | None = None) -> None:
        if deadline is None:
            deadline = self.clock.now() + 1.0
        await self.bounded(self.speaker.close(), self._left(deadline, 0.5), "speaker.close")
        await self.bounded(self.base.close(), self._left(deadline, 0.3), "base.close")

    def _left(self, deadline: float, cap: float) -> float:
        return max(0.05, min(cap, deadline - self.clock.now()))

    async def bounded(self, awaitable: Awaitable[Any], timeout: float, what: str) -> None:
        """Await ``awaitable`` for at most ``timeout`` s; a timeout or failure is logged."""
        try:
            async with asyncio.timeout(timeout):  # not wait_for: see governor._within
                await awaitable
        except TimeoutError:
            log.error("%s did not finish within %.2f s", what, timeout)
        except Exception as exc:
            log.error("%s failed: %s", what, exc)

    def _install_signal_handlers(self, loop: asyncio.AbstractEventLoop) -> None:
        if threading.current_thread() is not threading.main_thread():
            return
        for sig in STOP_SIGNALS:
            with contextlib.suppress(NotImplementedError, RuntimeError):
                loop.add_signal_handler(sig, self._on_signal, sig)

    def _on_signal(self, sig: signal.Signals) -> None:
        """A stop signal: the first begins the shutdown (zero velocity first); a second one
        during it ends the process at once, after one more zero (bounded)."""
        name = signal.Signals(sig).name
        if self._shutdown_done:
            log.info("%s after the shutdown: nothing left to stop", name)
            return
        if self._signalled is None:
            self._signalled = name
            self.request_stop(name)
            return
        log.warning("%s during the shutdown (after %s): exiting now", name, self._signalled)
        self.governor.halt()
        self.exit_code = 1
        backstop = threading.Timer(FORCED_EXIT_S, _exit_now, (1,))
        backstop.daemon = True
        backstop.start()  # even if the event loop is stuck
        self._forced = asyncio.get_running_loop().create_task(self._last_zero_and_exit())

    async def _last_zero_and_exit(self) -> None:
        zero_sent = await self.governor.final_zero(FORCED_ZERO_S)
        await self.bounded(self.base.close(), FORCED_ZERO_S, "base.close")
        with contextlib.suppress(Exception):
            self.events.emit("stopped", exit_code=1, forced=True, zero_sent=zero_sent)
            self.events.close()
        _exit_now(1)

    # -- between the parts ------------------------------------------------------
    def _odometry(self) -> Pose2D:
        """The base's latest odometry pose (the governor reads it at its rate), for a
        camera that cannot know it: each of its frames is stamped with it."""
        state = self.governor.last_state
        return state.pose if state is not None else Pose2D()

    def _on_estimate(self, estimate: PeopleEstimate) -> None:
        self.latest_estimate = estimate
        self.estimates += 1
        self.people_seen.update(estimate)
        self.governor.perception_updated(estimate.stamp)
        self.governor.clearance_updated(estimate.clearance_m, estimate.stamp)
        self.estimate_ready.set()

    def say(self, text: str) -> None:
        """Queue a prompt; if the speaker is this far behind, the oldest prompt is dropped."""
        if self.speech.full():
            dropped = self.speech.get_nowait()
            self.speech.task_done()  # never spoken: not waited for (loops.drain)
            self.speech_dropped += 1
            log.warning("speech queue full: dropped %r", dropped)
        self.speech.put_nowait(text)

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
        """A one-line summary for STATUS= and the log. ``people N, seen M (classes)``: N
        people in the latest estimate, M tracks that lasted over the run
        (:class:`PeopleSeen`); with ``[camera] record``, ``recording N frames, M dropped``
        (frames written, frames the recorder had to drop; ``recording stopped (why)`` once
        low disk space or a write error stopped it)."""
        stats = self.worker.stats
        people = len(self.latest_estimate.people) if self.latest_estimate else 0
        device = self.camera.status_text  # a live camera's own link (kinect2)
        device = f" (device {device})" if device and device != "ok" else ""
        base_link = self.base.status_text  # a real base's link state
        return (
            f"camera {self.camera_state}{device}: {self.frames} frames, "
            f"{self.mailbox.dropped} dropped, "
            f"{self.bad_frames} bad | perception {stats.processed} done, "
            f"{stats.mean_latency_s * 1e3:.1f} ms, {stats.errors} errors | "
            f"people {people}, {self.people_seen.summary()} | "
            f"motion {self.governor.status_text}, {self.governor.sent} commands, "
            f"{self.governor.errors} errors | said {self.spoken}"
            + (f" | {self.recorder.status_segment()}" if self.recorder is not None else "")
            + (f" | base {base_link}" if base_link is not None else "")
        )
