"""The view's errors: bad input (a recording, an events file) and a missing optional extra."""

from __future__ import annotations

#: How to install what the view needs.
INSTALL_HINT = "pip install 'robotapp[view]'"


class ViewError(ValueError):
    """Bad input to the view; the message names the file (and line) and what is wrong."""


class MissingExtraError(ImportError):
    """An optional package of the ``view`` extra is not installed; says what to install.

    ``MissingExtraError(package, what)`` words the message itself ("``what`` needs the
    package ``package``: install it with ..."); ``MissingExtraError(message)`` takes a
    whole message."""

    def __init__(self, package_or_message: str, what: str | None = None) -> None:
        if what is None:
            message = package_or_message
        else:
            message = (
                f"{what} needs the package {package_or_message!r}: install it with {INSTALL_HINT}"
            )
        super().__init__(message)


class McapError(OSError):
    """The MCAP file of ``[view] mcap`` cannot be written; the message names the file."""
