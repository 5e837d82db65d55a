"""Speakers: the log speaker and the pyttsx3 + espeak-ng speaker."""
