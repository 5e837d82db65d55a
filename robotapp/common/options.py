"""Declaring the options of a config dataclass: default, documentation, allowed values.

Every driver's config dataclass (and every section of the application config)
declares its fields with :func:`option`, so the validator in ``robotapp.runtime.config``
can say, for any bad value, what is allowed, and ``check-config`` can print the
documentation.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import MISSING, field
from typing import Any

#: ``option(check=...)``: the value after its type, range and path checks (a path resolved,
#: never empty) -> what is wrong with it (a phrase that follows ``key = value``), or None
Check = Callable[[Any], "str | None"]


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
    check: Check | None = None,
) -> Any:
    """A dataclass field with validation metadata.

    min/max bound numbers (inclusive unless ``min_exclusive``), and every element
    of a list; ``choices`` lists the allowed values; ``path`` is ``"file"`` or
    ``"dir"`` for a path that must exist when not empty (relative paths are taken
    from the config file's folder), ``"out"`` for a file that will be written or
    ``"out-dir"`` for a folder that will be written into (resolved and checked, nothing
    created: it must be of that kind where it exists, else its nearest existing folder
    must be a writable folder on a filesystem that takes new files; the writer creates
    the folders when it writes); ``length`` fixes a list's
    length; ``shipped`` names a file the package ships that the value ``"shipped"`` of a
    path option stands for (``"detector"``, ``"tracking-params"``: resolved by the
    configuration loader, so a configuration file works wherever it is copied);
    ``required`` options must be given, not empty (their default is only what
    ``check-config`` shows); ``check`` is run by the validator on every value that is not
    empty, given or default, after the other checks (a path resolved): it returns what is
    wrong with the value (e.g. a model file that does not load, a command that does not
    parse), or None (an exception it raises is reported as the problem). A check across
    options belongs in the dataclass's ``__post_init__`` (a ``ValueError`` whose message
    starts with the key).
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
        "check": check,
    }
    if isinstance(default, list):
        value = list(default)
        return field(default_factory=lambda: list(value), metadata=meta)
    return field(default=default, metadata=meta)
