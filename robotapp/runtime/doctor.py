"""``robotapp doctor --config FILE``: try each configured device once; nothing moves
(unless the speed-profile check is asked for: ``run_checks(motion_check=True)``).

The checks, in this order, one function each, each giving a :class:`CheckResult`
(name, ok, message, and a fix hint when it failed):

1. config: the file (with its ``--set`` overrides) validates. When it does not, the
   error is printed and the command exits 2 before any device is touched.
2. :func:`check_camera`: the camera starts and gives one frame that passes
   :func:`~robotapp.common.types.depth_problem` within the timeout, then is stopped.
3. :func:`check_base`: the base opens, answers :meth:`~robotapp.drivers.base.MobileBase.state`
   (odometry), is sent one zero-velocity command, and is closed (which sends zero
   again). Zero is the only velocity doctor ever sends: the robot does not move.
   With ``motion_check`` (and only then: it moves the robot about 0.15 m forward, so the
   way ahead must be clear), :func:`check_speed_profile` runs on the open base before it
   is closed: it commands :data:`SPEED_CHECK_MPS` straight ahead until
   :class:`~robotapp.common.stopping.SpeedRatio` has a window of odometry
   (:data:`SPEED_CHECK_SETTLE_S` to settle, then :data:`SPEED_CHECK_WINDOW_S`), then zero.
   An odometry speed under :data:`SPEED_CHECK_RATIO` of the commanded one fails, naming
   the drive daemon's speed profile it matches (slow: 0.5): ``FAIL speed profile
   (robotino_rest): odometry shows 0.50 of the commanded 0.10 m/s ...``.
4. :func:`check_speech`: the speaker says a short test phrase (``--quiet-speech``
   skips it; the log speaker only logs it).
5. :func:`check_model`: the ``[perception]`` pipeline is built as the app builds it,
   so its detector model loads in onnxruntime and its metadata is checked
   (:mod:`robotapp.perception.detection.model_meta`); then the network runs once on a dummy
   input (a zero image, one ROI) and must give finite class scores that sum to 1.

The simulated world (camera and base kind "sim") is built once, with both together
(:func:`robotapp.drivers.factory.make_sim_world`), and the camera and base checks use it.
Doctor runs on the real monotonic clock, also when ``[service] clock`` is "virtual".

Each result is printed as soon as it is known, one line each:
``OK   camera (playback): ...`` or ``FAIL base (robotino_rest): <what> -> <how to fix>``.
The exit status is 0 when every check passed, 1 otherwise (2: configuration or usage
error). Driver logs (warnings and worse) go to stderr.
"""

from __future__ import annotations

import asyncio
import math
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from robotapp.common.stopping import SpeedRatio, profile_for_ratio
from robotapp.common.types import depth_problem
from robotapp.drivers import factory
from robotapp.drivers.base import MobileBase
from robotapp.drivers.camera import DepthCamera
from robotapp.drivers.clock import Clock, MonotonicClock
from robotapp.drivers.errors import DriverError
from robotapp.drivers.speaker import Speaker
from robotapp.runtime.config import AppConfig

EXIT_OK, EXIT_FAILURE, EXIT_USAGE = 0, 1, 2

#: What doctor says through the speaker.
TEST_PHRASE = "Robot check. Speech works."

#: The longest a driver's stop or close may take after a check.
CLOSE_TIMEOUT_S = 3.0

#: The speed-profile check: the speed commanded, how long it settles (the daemon's ramp
#: to 0.1 m/s takes 0.25 s), the window measured, the ratio under which it fails, and
#: how often it commands and reads the odometry.
SPEED_CHECK_MPS = 0.1
SPEED_CHECK_SETTLE_S = 0.5
SPEED_CHECK_WINDOW_S = 1.0
SPEED_CHECK_RATIO = 0.9
SPEED_CHECK_PERIOD_S = 0.05

SPEED_PROFILE_FIX = (
    "set `speed = normal` in the [omnidrive] section of the drive daemon controld3's "
    "configuration on the robot and restart controld3 (docs/robotino.md, stopping distance); "
    "if it is normal, look for a load, a wheel that slips or a wrong robot model"
)

GENERIC_FIX = (
    "check its section in the configuration (robotapp check-config --config FILE shows every "
    "option)"
)

CAMERA_FIX = {
    "playback": "check [camera] path: a recording folder in the project's format "
    "(docs/recording-format.md)",
    "kinect2": "check the Kinect's power supply, that it is on a USB 3 port and the udev rule; "
    "try libfreenect2's Protonect (docs/hardware.md, Kinect v2)",
    "sim": "check the [camera] scenario file (robotapp simulate SCENARIO runs it)",
}

BASE_FIX = {
    "robotino_rest": "check [base] url, that the Robotino is switched on and reachable from "
    "this computer (ping its address) and its REST server runs (docs/hardware.md)",
    "robotino_serial": "check [base] port (the I/O board's serial device, e.g. /dev/robotino-io), "
    "the udev rule, the dialout group, and that controld3 is stopped (docs/hardware.md)",
    "kinematic": "the simulated base should not fail: report it with the configuration",
    "sim": "check the [camera] scenario file (robotapp simulate SCENARIO runs it)",
}

SPEECH_FIX = {
    "pyttsx3": "check that espeak-ng is installed, the sound card ([speech] player, `aplay -l`) "
    "and [speech] voice; --quiet-speech skips this check",
    "log": "check [speech] record (a file that can be written)",
}

MODEL_FIX = (
    "[perception] model must be a detector model of this project (ONNX with its metadata: "
    "models/README.md); train one with robotapp train or use models/detector.onnx"
)


@dataclass(frozen=True)
class CheckResult:
    """One check's outcome: ``name`` such as "camera (playback)", whether it passed, what
    was found, and (when it failed) how to fix it."""

    name: str
    ok: bool
    message: str
    fix: str = ""

    def line(self) -> str:
        """One line (a multi-line message, e.g. a player's stderr, is joined)."""
        message, fix = " ".join(self.message.split()), " ".join(self.fix.split())
        if self.ok:
            return f"OK   {self.name}: {message}"
        return f"FAIL {self.name}: {message}" + (f" -> {fix}" if fix else "")


def _problem(exc: BaseException) -> str:
    """The message of an expected error (a driver's, a model's: they say what and where),
    else the exception's type too (a bug)."""
    if isinstance(exc, DriverError | ValueError | OSError) and str(exc):
        return str(exc)
    return f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__


async def _bounded(awaitable: Any, seconds: float) -> str | None:
    """Await a stop/close for at most ``seconds``; the problem, or None."""
    try:
        async with asyncio.timeout(seconds):
            await awaitable
    except TimeoutError:
        return f"did not finish within {seconds:g} s"
    except Exception as exc:
        return _problem(exc)
    return None


# -- the checks --------------------------------------------------------------------------
async def check_camera(kind: str, camera: DepthCamera, timeout_s: float) -> CheckResult:
    """Start ``camera``, wait for one frame that passes depth_problem, stop it."""
    name, fix = f"camera ({kind})", CAMERA_FIX.get(kind, GENERIC_FIX)
    t0 = time.monotonic()
    bad, last_problem = 0, ""
    result: CheckResult | None = None
    started = False
    try:
        async with asyncio.timeout(timeout_s):
            await camera.start()
            started = True
            frames = camera.frames()
            try:
                async for frame in frames:
                    problem = depth_problem(frame.depth, frame.intrinsics)
                    if problem is not None:
                        bad, last_problem = bad + 1, problem
                        continue
                    depth = np.asarray(frame.depth)
                    valid = depth[depth > 0]
                    extra = getattr(camera, "pipeline_name", "")
                    result = CheckResult(
                        name,
                        True,
                        f"valid {frame.intrinsics.width}x{frame.intrinsics.height} frame after "
                        f"{time.monotonic() - t0:.2f} s: {100.0 * valid.size / depth.size:.0f}% "
                        f"of pixels with depth, median {float(np.median(valid)):.2f} m"
                        + (f", packet pipeline {extra}" if extra else "")
                        + (f" ({bad} bad frames before it)" if bad else ""),
                    )
                    break
            finally:
                aclose = getattr(frames, "aclose", None)  # an async generator's
                if aclose is not None:
                    await aclose()
        if result is None:
            result = CheckResult(
                name,
                False,
                "the stream ended without a valid frame"
                + (f" ({bad} bad, the last: {last_problem})" if bad else ""),
                fix,
            )
    except TimeoutError:
        what = "no valid frame" if started else "the camera did not start"
        result = CheckResult(
            name,
            False,
            f"{what} within {timeout_s:g} s"
            + (f" ({bad} bad frames, the last: {last_problem})" if bad else ""),
            fix,
        )
    except Exception as exc:
        result = CheckResult(name, False, _problem(exc), fix)
    stop_problem = await _bounded(camera.stop(), CLOSE_TIMEOUT_S)
    if stop_problem and result.ok:
        result = CheckResult(name, False, f"stopping the camera failed: {stop_problem}", fix)
    return result


async def check_base(
    kind: str,
    base: MobileBase,
    timeout_s: float,
    speed_check: Callable[[MobileBase], Any] | None = None,
) -> CheckResult:
    """Open ``base``, read its state, send zero velocity, close it (which sends zero).
    ``speed_check`` (e.g. :func:`check_speed_profile` with its arguments bound) runs on
    the open base before it is closed when the base answered; its result goes to the
    caller its own way."""
    result = await _base_answers(kind, base, timeout_s)
    if speed_check is not None and result.ok:
        await speed_check(base)
    fix = BASE_FIX.get(kind, GENERIC_FIX)
    close_problem = await _bounded(base.close(), CLOSE_TIMEOUT_S)
    if close_problem and result.ok:
        result = CheckResult(result.name, False, f"closing the base failed: {close_problem}", fix)
    return result


async def _base_answers(kind: str, base: MobileBase, timeout_s: float) -> CheckResult:
    """Open ``base``, read its state, send zero velocity (it stays open)."""
    name, fix = f"base ({kind})", BASE_FIX.get(kind, GENERIC_FIX)
    result: CheckResult
    try:
        async with asyncio.timeout(timeout_s):
            await base.open()
            state = await base.state()
            await base.set_velocity(0.0, 0.0, 0.0)
        pose = state.pose
        if not all(math.isfinite(v) for v in (pose.x, pose.y, pose.yaw)):
            result = CheckResult(name, False, f"odometry is not finite: {pose}", fix)
        else:
            result = CheckResult(
                name,
                True,
                f"answered: odometry x {pose.x:.3f} m, y {pose.y:.3f} m, yaw "
                f"{math.degrees(pose.yaw):.1f} deg, bumper "
                f"{'PRESSED' if state.bumper else 'free'}; zero velocity sent",
            )
    except TimeoutError:
        link = base.status_text  # a real base's own account of its link
        why = f" ({link})" if isinstance(link, str) and link and link != "ok" else ""
        result = CheckResult(name, False, f"no answer within {timeout_s:g} s{why}", fix)
    except Exception as exc:
        result = CheckResult(name, False, _problem(exc), fix)
    return result


async def check_speed_profile(
    kind: str,
    base: MobileBase,
    clock: Clock,
    speed_mps: float = SPEED_CHECK_MPS,
    settle_s: float = SPEED_CHECK_SETTLE_S,
    window_s: float = SPEED_CHECK_WINDOW_S,
) -> CheckResult:
    """On the open ``base``: ``speed_mps`` straight ahead until the odometry's speed ratio
    (:class:`~robotapp.common.stopping.SpeedRatio`) is measured, then zero. Fails under
    :data:`SPEED_CHECK_RATIO`, naming the speed profile the ratio matches; fails too on
    bumper contact or a base error (after the zero)."""
    name = f"speed profile ({kind})"
    ratio = SpeedRatio(window_s, settle_s)
    start = clock.now()
    ratio.command(start, speed_mps)
    first = last = None
    problem = ""
    try:
        async with asyncio.timeout(settle_s + window_s + 3.0):
            while ratio.ratio is None:
                await base.set_velocity(speed_mps, 0.0, 0.0)
                state = await base.state()
                if state.bumper:
                    problem = "bumper contact: stopped"
                    break
                ratio.odometry(state.stamp, state.pose.x, state.pose.y)
                first = first or state.pose
                last = state.pose
                await clock.sleep(SPEED_CHECK_PERIOD_S)
    except TimeoutError:
        problem = f"no steady odometry within {settle_s + window_s + 3.0:g} s"
    except Exception as exc:
        problem = _problem(exc)
    zero_problem = await _bounded(base.set_velocity(0.0, 0.0, 0.0), CLOSE_TIMEOUT_S)
    if problem or zero_problem:
        return CheckResult(name, False, problem or f"zero failed: {zero_problem}", GENERIC_FIX)
    r = ratio.ratio
    assert r is not None and first is not None and last is not None
    drove = math.hypot(last.x - first.x, last.y - first.y)
    what = (
        f"odometry shows {r:.2f} of the commanded {speed_mps:g} m/s (steady {window_s:g} s, "
        f"{drove:.2f} m driven; zero sent)"
    )
    if r >= SPEED_CHECK_RATIO:
        return CheckResult(name, True, f"{what}: the base drives at the speed commanded")
    profile = profile_for_ratio(r)
    guess = (
        f"the drive daemon's speed profile is probably {profile!r} ([omnidrive] speed)"
        if profile is not None
        else "the base scales or loses speed"
    )
    return CheckResult(name, False, f"{what}: {guess}", SPEED_PROFILE_FIX)


async def check_speech(
    kind: str, speaker: Speaker, timeout_s: float, quiet: bool = False, plays: bool = True
) -> CheckResult:
    """Say :data:`TEST_PHRASE` (unless ``quiet``), then close the speaker. ``plays``: the
    speaker is configured to play sound (the pyttsx3 speaker's ``play``)."""
    name, fix = f"speech ({kind})", SPEECH_FIX.get(kind, GENERIC_FIX)
    result: CheckResult
    if quiet:
        result = CheckResult(name, True, "not spoken (--quiet-speech)")
    else:
        try:
            async with asyncio.timeout(timeout_s):
                await speaker.say(TEST_PHRASE)
            how = "logged" if kind == "log" else "said" if plays else "synthesised, not played"
            result = CheckResult(name, True, f'{how}: "{TEST_PHRASE}"')
        except TimeoutError:
            result = CheckResult(name, False, f"not spoken within {timeout_s:g} s", fix)
        except Exception as exc:
            result = CheckResult(name, False, _problem(exc), fix)
    close_problem = await _bounded(speaker.close(), CLOSE_TIMEOUT_S)
    if close_problem and result.ok:
        result = CheckResult(name, False, f"closing the speaker failed: {close_problem}", fix)
    return result


def check_model(config: AppConfig) -> CheckResult:
    """Build the perception pipeline as the app does, run its detector once (blocking:
    call it in a worker thread)."""
    from robotapp.runtime.build import build_pipeline

    kind = config.perception.kind
    name = f"model ({kind})"
    model = str(getattr(config.perception.options, "model", "") or "")

    def named(text: str) -> str:
        return text if not model or model in text else f"{model}: {text}"

    try:
        pipeline = build_pipeline(config)
    except Exception as exc:  # ModelError, a tracking parameter file, onnxruntime's own
        return CheckResult(name, False, named(_problem(exc)), MODEL_FIX)
    detector = getattr(pipeline, "detector", None)
    if detector is None:
        return CheckResult(name, True, "this pipeline uses no detector model")
    meta = detector.meta
    h, w = meta.input_height, meta.input_width
    image = np.zeros((1, 3, h, w), np.float32)
    rois = np.array([[0.0, w / 4, h / 4, 3 * w / 4, 3 * h / 4]], np.float32)
    t0 = time.perf_counter()
    try:
        scores, deltas = detector.session.run(["scores", "deltas"], {"image": image, "rois": rois})
    except Exception as exc:
        return CheckResult(name, False, named(f"the dummy run failed: {_problem(exc)}"), MODEL_FIX)
    ms = (time.perf_counter() - t0) * 1e3
    scores, deltas = np.asarray(scores), np.asarray(deltas)
    n = len(meta.classes)
    if scores.shape != (1, n) or deltas.shape != (1, 4 * n):
        return CheckResult(
            name,
            False,
            named(
                f"the dummy run gave shapes {scores.shape}, {deltas.shape}, expected "
                f"(1, {n}), (1, {4 * n})"
            ),
            MODEL_FIX,
        )
    if not (np.isfinite(scores).all() and np.isfinite(deltas).all()):
        return CheckResult(
            name, False, named("the dummy run gave NaN or infinite values"), MODEL_FIX
        )
    if abs(float(scores.sum()) - 1.0) > 1e-3:
        return CheckResult(
            name, False, named(f"class scores sum to {float(scores.sum()):.4f}, not 1"), MODEL_FIX
        )
    encoding = meta.encoding + (
        f" {meta.encoding_range_m[0]:g}-{meta.encoding_range_m[1]:g} m"
        if meta.encoding_range_m
        else ""
    )
    return CheckResult(
        name,
        True,
        f"{Path(model).name} loaded: {meta.format}, input {w}x{h}, encoding {encoding}, "
        f"{'trained' if meta.trained else 'UNTRAINED (detects nothing useful)'}; dummy run "
        f"{ms:.0f} ms",
    )


# -- running them ------------------------------------------------------------------------
def _device_timeout(timeout_s: float, choice: Any) -> float:
    """``timeout_s``, or longer when the driver's own open (and first frame) timeout is
    longer: then its own, more telling error arrives first."""
    options = choice.options
    own = float(getattr(options, "open_timeout_s", 0.0)) + float(
        getattr(options, "frame_timeout_s", 0.0)
    )
    return max(timeout_s, own + 1.0) if own > 0 else timeout_s


async def run_checks(
    config: AppConfig,
    *,
    timeout_s: float = 10.0,
    quiet_speech: bool = False,
    report: Callable[[CheckResult], None] = lambda r: None,
    clock: Clock | None = None,
    motion_check: bool = False,
) -> list[CheckResult]:
    """Build the configured devices and run every check; ``report`` sees each result as
    soon as it is known. Never raises for a device problem: it is a failed check.
    ``motion_check``: also :func:`check_speed_profile` (the robot moves)."""
    from robotapp.runtime.build import resolve_camera_options

    clock = clock or MonotonicClock()
    results: list[CheckResult] = []

    def done(result: CheckResult) -> None:
        results.append(result)
        report(result)

    cam_kind, base_kind = config.camera.kind, config.base.kind
    camera: DepthCamera | None = None
    base: MobileBase | None = None
    camera_error = base_error = ""
    if factory.CAMERAS.get(cam_kind) is not None and factory.CAMERAS[cam_kind].world:
        try:
            camera, base = factory.make_sim_world(config.camera.options, config.base.options, clock)
        except Exception as exc:  # a scenario that does not parse
            camera_error = base_error = f"the simulated world cannot be built: {_problem(exc)}"
    else:
        try:
            options = await asyncio.to_thread(resolve_camera_options, config)
            camera = factory.make_camera(cam_kind, options, clock)
        except Exception as exc:
            camera_error = _problem(exc)
        try:
            base = factory.make_base(base_kind, config.base.options, clock)
        except Exception as exc:
            base_error = _problem(exc)

    if camera is None:
        done(
            CheckResult(
                f"camera ({cam_kind})", False, camera_error, CAMERA_FIX.get(cam_kind, GENERIC_FIX)
            )
        )
    else:
        done(await check_camera(cam_kind, camera, _device_timeout(timeout_s, config.camera)))
    if base is None:
        done(
            CheckResult(
                f"base ({base_kind})", False, base_error, BASE_FIX.get(base_kind, GENERIC_FIX)
            )
        )
    else:
        speed_results: list[CheckResult] = []

        async def speed_check(opened: MobileBase) -> None:
            speed_results.append(await check_speed_profile(base_kind, opened, clock))

        check = speed_check if motion_check else None
        done(await check_base(base_kind, base, _device_timeout(timeout_s, config.base), check))
        for result in speed_results:
            done(result)

    speech_kind = config.speech.kind
    try:
        speaker = factory.make_speaker(speech_kind, config.speech.options, clock)
    except Exception as exc:
        done(
            CheckResult(
                f"speech ({speech_kind})",
                False,
                _problem(exc),
                SPEECH_FIX.get(speech_kind, GENERIC_FIX),
            )
        )
    else:
        speech_timeout = max(
            timeout_s, float(getattr(config.speech.options, "timeout_s", 0.0)) + 1.0
        )
        plays = bool(getattr(config.speech.options, "play", True))
        done(await check_speech(speech_kind, speaker, speech_timeout, quiet_speech, plays))

    done(await asyncio.to_thread(check_model, config))
    return results


def run_doctor(
    config: AppConfig,
    *,
    timeout_s: float = 10.0,
    quiet_speech: bool = False,
    out: TextIO | None = None,
    motion_check: bool = False,
) -> int:
    """Print the config line and every check's line to ``out``; the exit status.
    ``motion_check``: also the speed-profile check (the robot moves about 0.15 m)."""
    stream = out or sys.stdout

    def report(result: CheckResult) -> None:
        print(result.line(), file=stream, flush=True)

    report(CheckResult("config", True, f"{config.source} validates"))
    results = asyncio.run(
        run_checks(
            config,
            timeout_s=timeout_s,
            quiet_speech=quiet_speech,
            report=report,
            motion_check=motion_check,
        )
    )
    failed = [r.name for r in results if not r.ok]
    print(
        f"{len(results) - len(failed)} of {len(results)} device checks passed"
        + (f"; failed: {', '.join(failed)}" if failed else ""),
        file=stream,
    )
    return EXIT_FAILURE if failed else EXIT_OK
