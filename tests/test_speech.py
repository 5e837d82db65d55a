"""Tests of the speakers: the log speaker, and the pyttsx3 speaker with the real
espeak-ng engine (WAV content) and with fake engines (failures, hangs)."""

from __future__ import annotations

import asyncio
import json
import logging
import threading
import time
import wave
from pathlib import Path

import numpy as np
import pytest

from robotapp.drivers.errors import DriverError
from robotapp.drivers.speech.config import LogSpeakerConfig, Pyttsx3SpeakerConfig
from robotapp.drivers.speech.log_speaker import LogSpeaker
from robotapp.drivers.speech.pyttsx3_speaker import Pyttsx3Speaker


class StepClock:
    """A clock that advances 0.5 s at every now()."""

    def __init__(self) -> None:
        self.t = 100.0

    def now(self) -> float:
        self.t += 0.5
        return self.t

    async def sleep(self, seconds: float) -> None:
        await asyncio.sleep(0)


SENTENCE = "Please follow me to the elevator, it is just around the corner."  # 12 words


def read_wav(path: Path) -> tuple[float, int, float]:
    """(duration s, sample rate, RMS of the int16 samples)."""
    with wave.open(str(path), "rb") as wav:
        assert wav.getsampwidth() == 2
        rate = wav.getframerate()
        samples = np.frombuffer(wav.readframes(wav.getnframes()), dtype=np.int16)
    rms = float(np.sqrt(np.mean(samples.astype(np.float64) ** 2))) if samples.size else 0.0
    return samples.size / wav.getnchannels() / rate, rate, rms


def write_wav(path: str, seconds: float = 0.2) -> None:
    t = np.arange(int(16000 * seconds)) / 16000
    tone = (8000 * np.sin(2 * np.pi * 440 * t)).astype(np.int16)
    with wave.open(path, "wb") as wav:
        wav.setnchannels(1)
        wav.setsampwidth(2)
        wav.setframerate(16000)
        wav.writeframes(tone.tobytes())


class FakeEngine:
    """A pyttsx3-like engine that writes a tone; it can raise or hang on chosen calls."""

    def __init__(self, fail_calls: int = 0, hang: threading.Event | None = None) -> None:
        self.fail_calls = fail_calls
        self.hang = hang
        self.calls = 0
        self.properties: dict[str, object] = {}
        self.threads: set[int] = set()
        self.active = 0
        self.max_active = 0
        self._path = ""

    def setProperty(self, name: str, value: object) -> None:
        self.properties[name] = value

    def save_to_file(self, text: str, path: str) -> None:
        self._path = path

    def runAndWait(self) -> None:
        self.threads.add(threading.get_ident())
        self.calls += 1
        self.active += 1
        self.max_active = max(self.max_active, self.active)
        try:
            if self.calls <= self.fail_calls:
                raise RuntimeError("boom: engine broke")
            if self.hang is not None and self.calls == 1:
                self.hang.wait(10.0)
            write_wav(self._path)
        finally:
            self.active -= 1


def fake_config(tmp_path: Path, **kw: object) -> Pyttsx3SpeakerConfig:
    values: dict[str, object] = {"play": False, "save_dir": str(tmp_path / "wav"), "timeout_s": 5}
    values.update(kw)
    return Pyttsx3SpeakerConfig(**values)  # type: ignore[arg-type]


# ---- log speaker ---------------------------------------------------------


async def test_log_speaker_records_in_memory_and_jsonl(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    record = tmp_path / "out" / "speech.jsonl"
    speaker = LogSpeaker(LogSpeakerConfig(record=str(record)), StepClock())
    with caplog.at_level(logging.INFO, logger="robotapp.drivers.speech"):
        await speaker.say("Hello, I will guide you.")
        await speaker.say("Please follow me — to the lift.")
    assert speaker.utterances == [
        (100.5, "Hello, I will guide you."),
        (101.0, "Please follow me — to the lift."),
    ]
    # flushed per line: readable before close
    lines = [json.loads(line) for line in record.read_text(encoding="utf-8").splitlines()]
    assert lines == [
        {"t": 100.5, "text": "Hello, I will guide you."},
        {"t": 101.0, "text": "Please follow me — to the lift."},
    ]
    assert "say: Hello, I will guide you." in caplog.text
    await speaker.close()
    await speaker.close()  # idempotent


async def test_log_speaker_without_record_writes_nothing(tmp_path: Path) -> None:
    speaker = LogSpeaker(LogSpeakerConfig(), StepClock())
    await speaker.say("hi")
    assert [text for _, text in speaker.utterances] == ["hi"]
    assert list(tmp_path.iterdir()) == []
    await speaker.close()


# ---- pyttsx3 speaker with the real engine --------------------------------


async def test_real_engine_writes_one_plausible_wav_per_utterance(tmp_path: Path) -> None:
    config = Pyttsx3SpeakerConfig(play=False, save_dir=str(tmp_path), rate_wpm=150, timeout_s=30)
    speaker = Pyttsx3Speaker(config, StepClock())
    try:
        await speaker.say(SENTENCE)
        await speaker.say("Hello.")
    finally:
        await speaker.close()
    files = sorted(tmp_path.glob("*.wav"))
    assert [f.name for f in files] == [
        "0001-please-follow-me-to-the-elevator.wav",
        "0002-hello.wav",
    ]
    long_s, rate, long_rms = read_wav(files[0])
    short_s, short_rate, short_rms = read_wav(files[1])
    assert rate > 0 and short_rate > 0
    assert 1.0 < long_s < 10.0  # 12 words at 150 wpm: about 4-5 s
    assert 0.2 < short_s < long_s / 2  # not the first file overwritten, nor a copy
    assert long_rms > 300 and short_rms > 300  # int16 full scale is 32767
    assert speaker.stats.spoken == 2 and speaker.stats.failed == 0


async def test_real_engine_numbering_continues_after_existing_files(tmp_path: Path) -> None:
    write_wav(str(tmp_path / "0041-old.wav"))
    speaker = Pyttsx3Speaker(Pyttsx3SpeakerConfig(play=False, save_dir=str(tmp_path)), StepClock())
    try:
        await speaker.say("Next one")
    finally:
        await speaker.close()
    assert (tmp_path / "0042-next-one.wav").exists()


async def test_real_engine_with_working_player(tmp_path: Path) -> None:
    config = Pyttsx3SpeakerConfig(play=True, player="true", save_dir=str(tmp_path), timeout_s=30)
    speaker = Pyttsx3Speaker(config, StepClock())
    try:
        await speaker.say("The elevator is here.")
    finally:
        await speaker.close()
    assert len(list(tmp_path.glob("*.wav"))) == 1
    assert speaker.stats.spoken == 1


async def test_real_engine_failing_player_keeps_wav_and_warns_once(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    config = Pyttsx3SpeakerConfig(play=True, player="false", save_dir=str(tmp_path), timeout_s=30)
    speaker = Pyttsx3Speaker(config, StepClock())
    try:
        with caplog.at_level(logging.DEBUG, logger="robotapp.drivers.speech"):
            await speaker.say("First prompt.")
            await speaker.say("Second prompt.")
    finally:
        await speaker.close()
    files = sorted(tmp_path.glob("*.wav"))
    assert len(files) == 2 and all(read_wav(f)[2] > 300 for f in files)
    player_logs = [r for r in caplog.records if "speech player" in r.getMessage()]
    assert [r.levelno for r in player_logs] == [logging.WARNING, logging.DEBUG]
    assert speaker.stats.spoken == 2


async def test_real_engine_failing_player_without_save_dir_fails(tmp_path: Path) -> None:
    config = Pyttsx3SpeakerConfig(play=True, player="false", save_dir="", timeout_s=30)
    speaker = Pyttsx3Speaker(config, StepClock())
    try:
        with pytest.raises(DriverError, match="speech player false"):
            await speaker.say("Nobody hears this.")
    finally:
        await speaker.close()
    assert speaker.stats.failed == 1


# ---- pyttsx3 speaker with fake engines -----------------------------------


async def test_engine_properties_set_once_on_the_worker_thread(tmp_path: Path) -> None:
    engine = FakeEngine()
    config = fake_config(tmp_path, rate_wpm=120, volume=0.5, voice="gmw/en")
    speaker = Pyttsx3Speaker(config, StepClock(), engine_factory=lambda: engine)
    try:
        await speaker.say("one")
        await speaker.say("two")
    finally:
        await speaker.close()
    assert engine.properties == {"rate": 120, "volume": 0.5, "voice": "gmw/en"}
    assert len(engine.threads) == 1 and threading.get_ident() not in engine.threads


async def test_engine_that_raises_gives_driver_error_then_serves_again(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    engine = FakeEngine(fail_calls=1)
    speaker = Pyttsx3Speaker(fake_config(tmp_path), StepClock(), engine_factory=lambda: engine)
    try:
        with pytest.raises(DriverError, match="boom: engine broke"):
            await speaker.say("first")
        await speaker.say("second")
    finally:
        await speaker.close()
    assert "boom: engine broke" in caplog.text
    assert [p.name for p in (tmp_path / "wav").glob("*.wav")] == ["0002-second.wav"]
    assert (speaker.stats.spoken, speaker.stats.failed) == (1, 1)


async def test_concurrent_says_never_overlap_in_the_engine(tmp_path: Path) -> None:
    engine = FakeEngine()
    speaker = Pyttsx3Speaker(fake_config(tmp_path), StepClock(), engine_factory=lambda: engine)
    try:
        await asyncio.gather(*(speaker.say(f"prompt {i}") for i in range(8)))
    finally:
        await speaker.close()
    assert engine.max_active == 1 and engine.calls == 8
    assert len(list((tmp_path / "wav").glob("*.wav"))) == 8


async def test_engine_creation_failure_fails_each_say_and_is_not_retried_at_once(
    tmp_path: Path,
) -> None:
    attempts = []

    def factory() -> FakeEngine:
        attempts.append(time.monotonic())
        raise OSError("no espeak here")

    speaker = Pyttsx3Speaker(fake_config(tmp_path), StepClock(), engine_factory=factory)
    try:
        for _ in range(2):
            with pytest.raises(DriverError, match="no espeak here"):
                await speaker.say("hello")
    finally:
        await speaker.close()
    assert len(attempts) == 1
    assert speaker.stats.failed == 2


async def test_hung_engine_times_out_without_blocking_the_loop(tmp_path: Path) -> None:
    release = threading.Event()
    engine = FakeEngine(hang=release)
    speaker = Pyttsx3Speaker(
        fake_config(tmp_path, timeout_s=0.3), StepClock(), engine_factory=lambda: engine
    )
    ticks = 0
    stop = asyncio.Event()

    async def ticker() -> None:
        nonlocal ticks
        while not stop.is_set():
            await asyncio.sleep(0.01)
            ticks += 1

    tick_task = asyncio.create_task(ticker())
    try:
        start = time.monotonic()
        with pytest.raises(TimeoutError):
            await speaker.say("this one hangs")
        elapsed = time.monotonic() - start
        assert 0.25 <= elapsed < 1.0
        assert ticks >= 10  # about 30 at 10 ms: the loop kept running

        start = time.monotonic()
        with pytest.raises(DriverError, match="speech engine busy/hung since"):
            await speaker.say("not queued")
        assert time.monotonic() - start < 0.1
        assert engine.calls == 1
    finally:
        release.set()
        stop.set()
        await tick_task

    try:
        deadline = time.monotonic() + 3.0
        while speaker.busy_since is not None and time.monotonic() < deadline:
            await asyncio.sleep(0.01)
        assert speaker.busy_since is None
        await speaker.say("works again")
    finally:
        await speaker.close()
    assert engine.calls == 2 and engine.max_active == 1
    stats = speaker.stats
    assert (stats.spoken, stats.failed, stats.timed_out) == (1, 1, 1)


async def test_close_is_short_with_a_hung_worker_and_idempotent(tmp_path: Path) -> None:
    release = threading.Event()
    engine = FakeEngine(hang=release)
    speaker = Pyttsx3Speaker(
        fake_config(tmp_path, timeout_s=0.2), StepClock(), engine_factory=lambda: engine
    )
    try:
        with pytest.raises(TimeoutError):
            await speaker.say("hangs")
        start = time.monotonic()
        await speaker.close()
        await speaker.close()
        assert time.monotonic() - start < 1.0
        with pytest.raises(DriverError, match="closed"):
            await speaker.say("after close")
    finally:
        release.set()


async def test_empty_text_is_a_no_op(tmp_path: Path) -> None:
    engine = FakeEngine()
    speaker = Pyttsx3Speaker(fake_config(tmp_path), StepClock(), engine_factory=lambda: engine)
    try:
        await speaker.say("   ")
    finally:
        await speaker.close()
    assert engine.calls == 0
