"""The pyttsx3 speaker: espeak-ng synthesis in one worker thread, then a WAV player.

Contract (see also :mod:`robotapp.drivers.speaker`):

- One dedicated daemon thread owns the engine: it creates it, sets its rate,
  volume and voice once, and is the only thread that ever calls it, so
  ``runAndWait`` never runs twice at once. ``say`` hands the worker a request
  through a queue and awaits its future under ``config.timeout_s``; nothing
  blocking runs on the event loop's thread.
- Every utterance is synthesised with ``save_to_file`` + ``runAndWait`` into a
  WAV file, never with ``engine.say``: in pyttsx3 2.99 the espeak driver keeps
  the last ``save_to_file`` target, so a later ``say`` overwrites that file
  instead of speaking. The WAV goes to ``save_dir/NNNN-<slug>.wav`` when
  ``save_dir`` is set, else to a temporary file deleted after playing. A missing
  or empty WAV fails the utterance.
- With ``play`` the worker then runs ``player <wav>`` for the time left. A
  failing player (no sound card, missing binary) is logged (a warning the first
  time, then at debug level). It fails the utterance only when ``save_dir`` is
  empty, since then the utterance went nowhere; with ``save_dir`` the WAV is the
  record and the utterance counts as spoken.
- An engine that raises: the error is logged, ``say`` raises ``DriverError``
  naming the cause, and the worker serves the next request (it calls
  ``engine.endLoop()`` first, so pyttsx3 does not stay in "run loop already
  started"). An engine that cannot be created: every ``say`` raises
  ``DriverError``, and creation is retried at most every 30 s.
- An engine that hangs: ``say`` raises ``TimeoutError`` after ``timeout_s``.
  While the worker is still stuck on a request whose time is up, a new ``say``
  fails at once with ``DriverError("speech engine busy/hung since ...")``
  instead of queueing; when the stuck call returns, the worker goes on.
- ``close()`` fails requests still queued, stops the worker and waits at most
  0.5 s for it (a hung daemon thread is left behind); it is idempotent.

Timeouts are real (monotonic) time, whatever ``clock`` is: the engine runs in
real time. :attr:`Pyttsx3Speaker.stats` counts spoken, failed and timed-out
utterances as the callers saw them.
"""

from __future__ import annotations

import asyncio
import atexit
import contextlib
import logging
import os
import queue
import re
import shlex
import subprocess
import tempfile
import threading
import time
import wave
from collections.abc import Callable
from concurrent.futures import Future
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from robotapp.drivers.clock import Clock
from robotapp.drivers.errors import DriverError, DriverUnavailable
from robotapp.drivers.speaker import Speaker
from robotapp.drivers.speech.config import Pyttsx3SpeakerConfig

log = logging.getLogger("robotapp.drivers.speech")

ENGINE_RETRY_S = 30.0
"""Engine creation that failed is tried again at most this often."""

SYNTH_RETRIES = 1
"""pyttsx3 2.99's espeak driver now and then hands back a WAV with no samples (seen
in this project's tests, not reproducible on demand): a synthesis that gives an
empty WAV is tried once more before the utterance fails."""

JOIN_TIMEOUT_S = 0.5
"""close() waits at most this long for the worker thread."""

_STOP = object()

_ENGINES: list[Any] = []
"""Every pyttsx3 engine this process made, kept alive for good: freeing an espeak
driver clears espeak's one global synthesis callback, so an old engine collected
after a new one was made would leave the new one writing empty WAVs. pyttsx3.init
then hands later speakers the same engine (used by one worker thread at a time)."""


# Let the engines go while the interpreter is still whole (their __del__ needs it).
atexit.register(_ENGINES.clear)


def _lasting_engine_factory(init: Callable[[], Any]) -> Callable[[], Any]:
    def make() -> Any:
        engine = init()
        if not any(engine is kept for kept in _ENGINES):
            _ENGINES.append(engine)
        return engine

    return make


@dataclass
class SpeakerStats:
    """Utterances as the callers of ``say`` saw them end."""

    spoken: int = 0
    failed: int = 0
    timed_out: int = 0


@dataclass
class _Request:
    text: str
    deadline: float  # time.monotonic() by which the caller stops waiting
    future: Future[None]


class Pyttsx3Speaker(Speaker):
    """Speaks through pyttsx3 (espeak-ng on Linux) in one worker thread; see the module doc."""

    def __init__(
        self,
        config: Pyttsx3SpeakerConfig,
        clock: Clock,
        engine_factory: Callable[[], Any] | None = None,
    ) -> None:
        if engine_factory is None:
            try:
                import pyttsx3
            except ImportError as exc:
                raise DriverUnavailable(
                    "the pyttsx3 speaker needs pyttsx3 and espeak-ng: "
                    "pip install pyttsx3 && apt-get install espeak-ng"
                ) from exc
            engine_factory = _lasting_engine_factory(pyttsx3.init)
        try:
            self._player = shlex.split(config.player)
        except ValueError as exc:
            raise DriverError(f"speech player {config.player!r} cannot be parsed: {exc}") from exc
        if config.play and not self._player:
            raise DriverError("speech play is on but the player command is empty")
        self.config = config
        self.clock = clock
        self.stats = SpeakerStats()
        self._engine_factory = engine_factory
        self._queue: queue.Queue[Any] = queue.Queue()
        self._lock = threading.Lock()
        self._current: _Request | None = None
        self._busy_since: float | None = None
        self._closed = False
        self._player_warned = False
        self._counter = 0
        self._thread = threading.Thread(target=self._run, name="pyttsx3-speaker", daemon=True)
        self._thread.start()

    # ---- event loop side -------------------------------------------------

    @property
    def busy_since(self) -> float | None:
        """time.monotonic() at which the worker took its current request; None when idle."""
        with self._lock:
            return self._busy_since

    async def say(self, text: str) -> None:
        """Synthesise (and play) one utterance; raise DriverError or TimeoutError on failure."""
        if self._closed:
            raise DriverError("speaker is closed")
        text = " ".join(text.split())
        if not text:
            return
        timeout = self.config.timeout_s
        now = time.monotonic()
        with self._lock:
            current, since = self._current, self._busy_since
        if current is not None and since is not None and now > current.deadline:
            self.stats.failed += 1
            raise DriverError(
                f"speech engine busy/hung since {now - since:.1f} s on {current.text!r}; "
                f"not queueing {text!r}"
            )
        future: Future[None] = Future()
        self._queue.put(_Request(text, now + timeout, future))
        try:
            async with asyncio.timeout(timeout):  # not wait_for: 3.11's can lose a cancel
                await asyncio.wrap_future(future)
        except TimeoutError:
            self.stats.timed_out += 1
            raise TimeoutError(
                f"speech engine did not finish {text!r} within {timeout} s"
            ) from None
        except DriverError:
            self.stats.failed += 1
            raise
        self.stats.spoken += 1

    async def close(self) -> None:
        """Stop the worker, waiting at most JOIN_TIMEOUT_S for it. Idempotent."""
        if self._closed:
            return
        self._closed = True
        self._queue.put(_STOP)
        await asyncio.to_thread(self._thread.join, JOIN_TIMEOUT_S)
        if self._thread.is_alive():
            log.warning("speech worker still busy at close; leaving its daemon thread behind")

    # ---- worker thread ---------------------------------------------------

    def _run(self) -> None:
        self._counter = self._last_saved_number()
        tried_at = time.monotonic()
        engine, error = self._create_engine()  # at once, so the first utterance is not late
        while True:
            item = self._queue.get()
            if item is _STOP:
                break
            request: _Request = item
            if not request.future.set_running_or_notify_cancel():
                continue  # the caller stopped waiting before its turn came
            with self._lock:
                self._current, self._busy_since = request, time.monotonic()
            outcome: BaseException | None = None
            try:
                if self._closed:
                    raise DriverError("speaker is closed")
                if engine is None and time.monotonic() - tried_at >= ENGINE_RETRY_S:
                    tried_at = time.monotonic()
                    engine, error = self._create_engine()
                if engine is None:
                    raise DriverError(f"speech engine unavailable: {error}")
                self._speak(engine, request)
            except DriverError as exc:
                outcome = exc
            except Exception as exc:  # a bug of ours: still answer the caller
                log.exception("speech worker failed on %r", request.text)
                outcome = DriverError(f"speech worker failed: {exc!r}")
            with self._lock:
                self._current, self._busy_since = None, None
            if outcome is None:
                request.future.set_result(None)
            else:
                request.future.set_exception(outcome)

    def _create_engine(self) -> tuple[Any, str]:
        """Create the engine and set its properties; (engine, "") or (None, why)."""
        try:
            engine = self._engine_factory()
            connect = getattr(engine, "connect", None)
            if connect is not None:  # pyttsx3 reports queued-command errors only this way
                connect("error", self._on_engine_error)
            engine.setProperty("rate", self.config.rate_wpm)
            engine.setProperty("volume", self.config.volume)
            if self.config.voice:
                engine.setProperty("voice", self.config.voice)
        except Exception as exc:
            log.error(
                "speech engine could not be created (retry in %.0f s): %r", ENGINE_RETRY_S, exc
            )
            return None, repr(exc)
        return engine, ""

    @staticmethod
    def _on_engine_error(name: object = None, exception: object = None, **_: object) -> None:
        log.warning("speech engine reported an error: %r", exception)

    def _speak(self, engine: Any, request: _Request) -> None:
        path, keep = self._wav_path(request.text)
        try:
            for attempt in range(1 + SYNTH_RETRIES):
                self._synthesise(engine, request.text, path)
                try:
                    self._check_wav(path)
                    break
                except DriverError as exc:
                    if attempt == SYNTH_RETRIES or time.monotonic() > request.deadline:
                        raise
                    log.warning("%s; synthesising %r again", exc, request.text)
            if self.config.play:
                self._play(path, request)
        finally:
            if not keep:
                path.unlink(missing_ok=True)

    @staticmethod
    def _synthesise(engine: Any, text: str, path: Path) -> None:
        try:
            engine.save_to_file(text, str(path))
            engine.runAndWait()
        except Exception as exc:
            log.error("speech engine failed on %r: %r", text, exc, exc_info=True)
            with contextlib.suppress(Exception):
                engine.endLoop()  # clears pyttsx3's "run loop already started"
            raise DriverError(f"speech engine failed on {text!r}: {exc!r}") from exc

    def _wav_path(self, text: str) -> tuple[Path, bool]:
        """Where to synthesise ``text``, and whether the file is kept."""
        if not self.config.save_dir:
            fd, name = tempfile.mkstemp(prefix="robotapp-say-", suffix=".wav")
            os.close(fd)
            return Path(name), False
        folder = Path(self.config.save_dir)
        try:
            folder.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise DriverError(f"cannot create speech save_dir {folder}: {exc}") from exc
        self._counter += 1
        slug = re.sub(r"[^a-z0-9]+", "-", text.lower()).strip("-")[:32].rstrip("-")
        return folder / f"{self._counter:04d}-{slug or 'utterance'}.wav", True

    def _last_saved_number(self) -> int:
        """The highest NNNN already in save_dir, so a new run does not overwrite old files."""
        if not self.config.save_dir:
            return 0
        numbers = [0]
        with contextlib.suppress(OSError):
            for entry in Path(self.config.save_dir).glob("*.wav"):
                match = re.match(r"(\d+)-", entry.name)
                if match:
                    numbers.append(int(match.group(1)))
        return max(numbers)

    @staticmethod
    def _check_wav(path: Path) -> None:
        try:
            with wave.open(str(path), "rb") as wav:
                frames = wav.getnframes()
        except (OSError, EOFError, wave.Error) as exc:
            raise DriverError(f"speech engine wrote no valid WAV to {path}: {exc!r}") from exc
        if frames <= 0:
            raise DriverError(f"speech engine wrote an empty WAV to {path}")

    def _play(self, path: Path, request: _Request) -> None:
        command = [*self._player, str(path)]
        remaining = request.deadline - time.monotonic()
        problem = ""
        try:
            done = subprocess.run(
                command, capture_output=True, timeout=max(remaining, 0.01), check=False
            )
        except subprocess.TimeoutExpired:
            problem = f"did not finish within the {self.config.timeout_s} s timeout"
        except OSError as exc:
            problem = repr(exc)
        else:
            if done.returncode != 0:
                stderr = done.stderr.decode(errors="replace").strip()[-300:]
                problem = f"exited with status {done.returncode}: {stderr}"
        if not problem:
            return
        message = f"speech player {shlex.join(command)} {problem}"
        if not self.config.save_dir:
            log.debug("%s", message)
            raise DriverError(message)
        if self._player_warned:
            log.debug("%s (the WAV is kept)", message)
        else:
            self._player_warned = True
            log.warning("%s (the WAV is kept; later player failures are logged at debug)", message)
