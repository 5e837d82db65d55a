"""Errors raised by drivers."""


class DriverError(RuntimeError):
    """A device failed: it did not answer, answered nonsense, or was lost."""


class DriverUnavailable(DriverError):
    """A driver cannot be built here: an optional dependency or the device is missing.

    The message says what to install or connect.
    """
