"""The tasks of one run, each a loop on the event loop (the App starts and cancels them).

- :func:`camera_loop`: frames into the latest-frame mailbox (the camera interface has
  checked each one), each one's stamp to the governor (its frame deadline), and to the
  recorder when recording (it only queues them); a failing camera is restarted with
  backoff, never ends the run. A stream that ends without one usable frame since the
  camera (re)started is a failure (exit status 1). A stream that ends is drained first
  (:func:`drain`): the frame perception holds, the behaviour's decision on the last
  estimate and the prompts queued are finished before the run stops.
- :func:`behavior_loop`: for each new estimate, the behaviour's Decision: its velocity to
  the governor, its events to the event log, its prompts to the speech queue.
- :func:`speech_loop`: prompts to the speaker, one at a time; a failing speaker is logged.
- :func:`service_loop`: systemd watchdog pings while healthy, ``STATUS=`` at its interval.
- :func:`runtime_limit`: stops the run after ``[service] max_runtime_s``.
"""

from __future__ import annotations

import asyncio
import logging
import time
from typing import TYPE_CHECKING

from robotapp.common.limited_log import LimitedLogger
from robotapp.drivers.errors import DriverError

if TYPE_CHECKING:
    from robotapp.common.types import DepthFrame
    from robotapp.runtime.app import App
    from robotapp.runtime.recorder import FrameRecorder

log = logging.getLogger("robotapp")

#: At the end of a stream, how long (real time) the run may wait for perception, the
#: behaviour and speech to use what it delivered (:func:`drain`), and how often it looks.
DRAIN_S = 3.0
DRAIN_POLL_S = 0.01


async def camera_loop(app: App) -> None:
    """Frames into the mailbox (and each to the recorder, with the command in force and the
    camera's ground truth) until the source ends; a camera failure restarts the camera
    after min(0.5 s 2^(n-1), camera_retry_max_s) for its n-th failure in a row."""
    failures = 0
    recorder = app.recorder
    record_failures = LimitedLogger(log, first=3)
    while True:
        delivered = 0  # usable frames since the camera (re)started
        try:
            async for frame in app.camera:
                app.governor.frame_arrived(frame.stamp)
                app.mailbox.put(frame)
                app.frames += 1
                delivered += 1
                if recorder is not None:
                    _record(app, recorder, frame, record_failures)
                failures = 0
                app.camera_state = "ok"
            if delivered:
                await drain(app)
                app.request_stop("camera stream ended")
            else:
                _no_usable_frame(app)
            return
        except Exception as exc:  # any camera failure: restart it, never end the loop
            failures += 1
            delay = min(0.5 * 2 ** (failures - 1), app.config.service.camera_retry_max_s)
            app.camera_state = "reconnecting"
            log.error(
                "camera failed (%s); restarting in %.1f s (attempt %d)",
                exc,
                delay,
                failures,
                exc_info=not isinstance(exc, DriverError),  # a bug, not a device: traceback
            )
            app.events.emit("camera_failed", error=str(exc), retry_in_s=delay)
            await app.bounded(app.camera.stop(), 1.0, "camera.stop")
            await app.clock.sleep(delay)
            try:
                await app.camera.start()
                app.governor.camera_started(app.camera.nominal_fps)
            except Exception as start_exc:
                log.error("camera restart failed: %s", start_exc)


async def drain(app: App, timeout_s: float = DRAIN_S) -> bool:
    """The stream ended: let what it delivered be used before the run stops, for at most
    ``timeout_s`` of real time. Done when perception holds no frame (mailbox empty, the
    worker idle, every estimate handed over), the behaviour has decided on the newest
    estimate, and the speech queue is spoken (``speech.join()``). Waits on the app's clock,
    so a virtual clock advances meanwhile. True when it drained, False at the time limit."""
    deadline = time.monotonic() + timeout_s

    def settled() -> bool:
        worker = app.worker
        handed = app.estimates >= worker.stats.processed
        decided = app.latest_estimate is None or app.decided is app.latest_estimate
        return not app.mailbox.full and not worker.busy and handed and decided

    while not settled():
        if time.monotonic() >= deadline:
            return False
        await app.clock.sleep(DRAIN_POLL_S)
    try:
        async with asyncio.timeout(max(0.0, deadline - time.monotonic())):
            await app.speech.join()
    except TimeoutError:
        return False
    return True


def _no_usable_frame(app: App) -> None:
    """The stream ended without one usable frame: a failure, saying what was wrong."""
    stats = app.camera.stats
    if stats.bad_frames:
        reasons = ", ".join(f"{n} {reason}" for reason, n in stats.bad_reasons.most_common(3))
        every = "all " if app.frames == 0 else ""  # else some came before a restart
        why = f"{every}{stats.bad_frames} frames unusable: {reasons}"
    else:
        why = "the source gave no frame at all"
    log.error("camera stream ended without one usable frame (%s)", why)
    app.events.emit("camera_unusable", why=why)
    app.camera_state = "no usable frame"
    app.request_stop(f"camera stream ended without one usable frame ({why})", 1)


def _record(app: App, recorder: FrameRecorder, frame: DepthFrame, failures: LimitedLogger) -> None:
    """Hand one frame to the recorder with the command in force and the camera's ground
    truth; never blocks (a bounded queue) and never raises: recording never stops frames."""
    try:
        recorder.offer(frame, app.governor.last_sent, app.camera.frame_truth(frame))
    except Exception:  # a bug: this frame is not recorded, the run goes on
        failures.exception("frame %d not recorded (%d failures)", frame.seq, failures.count + 1)


async def behavior_loop(app: App) -> None:
    """One Decision per new estimate (the newest when several arrived meanwhile)."""
    failures = LimitedLogger(log, first=3)
    while True:
        await app.estimate_ready.wait()
        app.estimate_ready.clear()
        estimate = app.latest_estimate
        if estimate is None:
            continue
        # the governor's view of the base driver
        app.behavior.set_fault(
            "base driver error" if app.governor.reason == "driver_error" else None
        )
        try:
            decision = await app.behavior.update(estimate, app.governor.last_state, app.clock.now())
        except Exception:
            failures.exception("behaviour failed (%d times); robot held", failures.count + 1)
            continue
        if decision.velocity is not None:
            app.governor.request(decision.velocity)
        for kind, fields in decision.events:
            app.events.emit(kind, **fields)
        for text in decision.say:
            app.say(text)
        if decision.state != app.behavior_state:
            log.info("behaviour: %s -> %s", app.behavior_state or "-", decision.state)
            app.events.emit("behaviour", state=decision.state, previous=app.behavior_state)
            app.behavior_state = decision.state
        app.decided = estimate


async def speech_loop(app: App) -> None:
    """Speak the queued prompts in order; a failure is logged and the next one spoken."""
    while True:
        text = await app.speech.get()
        try:
            await app.speaker.say(text)
        except Exception as exc:  # a failing speaker never stops the app
            log.warning("speech failed for %r: %s", text, exc or type(exc).__name__)
            app.events.emit("say_failed", text=text, error=str(exc) or type(exc).__name__)
            continue
        else:
            app.spoken += 1
        finally:
            app.speech.task_done()  # drain() waits for every prompt queued
        app.events.emit("say", text=text)


async def service_loop(app: App) -> None:
    """Watchdog pings while healthy, STATUS= every status interval."""
    service = app.config.service
    ping_every = app.notifier.watchdog_interval_s if service.watchdog else None
    tick = min(x for x in (ping_every, service.status_interval_s, 0.5) if x)
    next_status = app.clock.now()
    withheld = False
    while True:
        now = app.clock.now()
        healthy, why = app.health()
        if ping_every is not None:
            if healthy:
                app.notifier.watchdog()
                if withheld:
                    log.warning("healthy again: watchdog pings resumed")
                withheld = False
            elif not withheld:
                log.error("withholding watchdog pings: %s", why)
                app.events.emit("unhealthy", why=why)
                withheld = True
        if now >= next_status:
            app.notifier.status(app.status_line())
            next_status = now + service.status_interval_s
        await app.clock.sleep(tick)


async def runtime_limit(app: App) -> None:
    await app.clock.sleep(app.config.service.max_runtime_s)
    app.request_stop(f"max_runtime_s = {app.config.service.max_runtime_s} reached")
