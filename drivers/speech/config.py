"""Configuration of the speakers (``[speech] kind = "log" | "pyttsx3"``)."""

from __future__ import annotations

from dataclasses import dataclass

from robotapp.common.options import option


@dataclass
class LogSpeakerConfig:
    record: str = option(
        "",
        "JSON-lines file receiving every utterance with its stamp (empty = log only)",
        path="out",
    )


@dataclass
class Pyttsx3SpeakerConfig:
    voice: str = option("", "pyttsx3 voice id (empty = the engine's default voice)")
    rate_wpm: int = option(150, "speaking rate in words per minute", min=60, max=400)
    volume: float = option(1.0, "volume 0-1", min=0.0, max=1.0)
    play: bool = option(True, "play each utterance on the sound card with the player")
    player: str = option("aplay -q", "command that plays a WAV file given as last argument")
    save_dir: str = option(
        "", "folder receiving each utterance as a WAV file (empty = none)", path="out"
    )
    timeout_s: float = option(
        10.0,
        "an utterance not synthesised and played within this time is abandoned",
        min=0.1,
        max=120.0,
    )
