"""Configuration of the speakers (``[speech] kind = "log" | "pyttsx3"``)."""

from __future__ import annotations

import shlex
from dataclasses import dataclass

from robotapp.common.options import option


def player_problem(command: str) -> str | None:
    """What is wrong with the ``player`` command line (it is split as a shell would,
    :func:`shlex.split`, as the speaker does), or None. The check of ``[speech] player``
    (``option(check=...)``); an empty one with ``play`` is refused by the dataclass. A
    program missing from PATH is not refused: the speaker logs a failing player (and, with
    ``save_dir``, still keeps each utterance), as it does a missing sound card."""
    try:
        shlex.split(command)
    except ValueError as exc:
        return f"cannot be parsed as a command line ({exc}: close the quote or escape it)"
    return None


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
    player: str = option(
        "aplay -q",
        "command that plays a WAV file given as last argument (split as a shell would)",
        check=player_problem,
    )
    save_dir: str = option(
        "", "folder receiving each utterance as a WAV file (empty = none)", path="out-dir"
    )
    timeout_s: float = option(
        10.0,
        "an utterance not synthesised and played within this time is abandoned",
        min=0.1,
        max=120.0,
    )

    def __post_init__(self) -> None:
        """Checks across options; each message starts with the option it is about."""
        if self.play and not str(self.player).strip():
            raise ValueError('player = "" names no program, but play = true needs one')
