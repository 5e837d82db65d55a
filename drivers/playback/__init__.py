"""Playback of recordings in the project's own format (docs/recording-format.md)."""

from robotapp.drivers.playback.config import PlaybackCameraConfig

__all__ = ["PlaybackCameraConfig"]
