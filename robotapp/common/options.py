"""Declaring the options of a config dataclass: default, documentation, allowed values.

Every driver's config dataclass (and every section of the application config)
declares its fields with :func:`option`, so the validator in ``robotapp.runtime.config``
can say, for any bad value, what is allowed, and ``check-config`` can print the
documentation.
"""

from __future__ import annotations

from dataclasses import MISSING, field
from typing import Any


def option(
    default: Any = MISSING,
    doc: str = "",
    *,
    min: float | None = None,
    max: float | None = None,
    min_exclusive: bool = False,
    choices: tuple[Any, ...] | None = None,
    path: str | None = None,
    length: int | None = None,
    required: bool = False,
    shipped: str | None = None,
) -> Any:
    """A dataclass field with validation metadata.

    min/max bound numbers (inclusive unless ``min_exclusive``), and every element
    of a list; ``choices`` lists the allowed values; ``path`` is ``"file"`` or
    ``"dir"`` for a path that must exist when not empty (relative paths are taken
    from the config file's folder), or ``"out"`` for one that will be written (only
    resolved: its folder is created when it is written); ``length`` fixes a list's
    length; ``shipped`` names a file the package ships that the value ``"shipped"`` of a
    path option stands for (``"detector"``, ``"tracking-params"``: resolved by the
    configuration loader, so a configuration file works wherever it is copied);
    ``required`` options must be given, not empty (their default is only what
    ``check-config`` shows).
    """
    meta = {
        "doc": doc,
        "min": min,
        "max": max,
        "min_exclusive": min_exclusive,
        "choices": choices,
        "path": path,
        "length": length,
        "required": required,
        "shipped": shipped,
    }
    if isinstance(default, list):
        value = list(default)
        return field(default_factory=lambda: list(value), metadata=meta)
    return field(default=default, metadata=meta)
