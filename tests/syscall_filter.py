"""Run a command under the unit's system-call filter, as systemd would install it.

``python tests/syscall_filter.py UNIT -- COMMAND...`` reads the unit's ``SystemCallFilter=``
lines (an allow list, then ``~`` lines taking sets away from it, as systemd.exec(5)
evaluates them), expands the ``@set`` names with ``systemd-analyze syscall-filter``,
installs the filter with libseccomp (default action: ``SystemCallErrorNumber=``, EPERM)
and execs the command. Denied calls fail with that errno, so a driver that needs one
fails as it would on the robot. Not installed with the package: it serves the tests.
"""

from __future__ import annotations

import configparser
import ctypes
import ctypes.util
import errno
import os
import shutil
import subprocess
import sys
from pathlib import Path

SCMP_ACT_ALLOW = 0x7FFF0000


def scmp_act_errno(number: int) -> int:
    """libseccomp's SCMP_ACT_ERRNO(x): fail the call with errno x."""
    return 0x00050000 | (number & 0x0000FFFF)


def syscall_sets() -> dict[str, set[str]]:
    """Every ``@set`` systemd knows, its members expanded (sets name other sets)."""
    analyze = shutil.which("systemd-analyze")
    if analyze is None:
        raise SystemExit("systemd-analyze missing: `make setup` installs Debian's systemd")
    text = subprocess.run(
        [analyze, "syscall-filter"], capture_output=True, text=True, check=True
    ).stdout
    raw: dict[str, list[str]] = {}
    current = ""
    for line in text.splitlines():
        word = line.strip()
        if not word or word.startswith("#"):
            continue
        if not line.startswith(" ") and word.startswith("@"):
            current = word
            raw[current] = []
        elif current:
            raw[current].append(word)

    def expand(name: str, seen: frozenset[str] = frozenset()) -> set[str]:
        members: set[str] = set()
        for item in raw.get(name, []):
            if item.startswith("@"):
                if item not in seen:
                    members |= expand(item, seen | {name})
            else:
                members.add(item)
        return members

    return {name: expand(name) for name in raw}


def unit_filter(unit: Path) -> tuple[set[str], int]:
    """(allowed system calls, errno of a denied one) from the unit's [Service] section."""
    parser = configparser.ConfigParser(strict=False, interpolation=None)
    parser.optionxform = str  # type: ignore[assignment,method-assign]
    lines = [
        line.split("=", 1)[1].strip()
        for line in unit.read_text().splitlines()
        if line.startswith("SystemCallFilter=")
    ]
    if not lines or lines[0].startswith("~"):
        raise SystemExit(f"{unit}: the first SystemCallFilter= is not an allow list")
    sets = syscall_sets()

    def names(words: str) -> set[str]:
        out: set[str] = set()
        for word in words.split():
            out |= sets[word] if word.startswith("@") else {word}
        return out

    allowed = set(sets["@default"])  # systemd.exec(5): always permitted
    for line in lines:
        if line.startswith("~"):
            allowed -= names(line[1:])
        else:
            allowed |= names(line)
    number = errno.EPERM
    for line in unit.read_text().splitlines():
        if line.startswith("SystemCallErrorNumber="):
            number = getattr(errno, line.split("=", 1)[1].strip())
    return allowed, number


def install(allowed: set[str], denied_errno: int) -> None:
    """Load the seccomp filter into this process (inherited by what it execs)."""
    path = ctypes.util.find_library("seccomp")
    if path is None:
        raise SystemExit("libseccomp missing")
    lib = ctypes.CDLL(path, use_errno=True)
    lib.seccomp_init.restype = ctypes.c_void_p
    lib.seccomp_init.argtypes = [ctypes.c_uint32]
    lib.seccomp_syscall_resolve_name.argtypes = [ctypes.c_char_p]
    lib.seccomp_rule_add.argtypes = [ctypes.c_void_p, ctypes.c_uint32, ctypes.c_int, ctypes.c_uint]
    lib.seccomp_load.argtypes = [ctypes.c_void_p]
    ctx = lib.seccomp_init(scmp_act_errno(denied_errno))
    if not ctx:
        raise SystemExit("seccomp_init failed")
    for name in sorted(allowed):
        number = lib.seccomp_syscall_resolve_name(name.encode())
        if number < 0:  # not a call of this architecture
            continue
        lib.seccomp_rule_add(ctx, SCMP_ACT_ALLOW, number, 0)
    if lib.seccomp_load(ctx) != 0:
        raise SystemExit("seccomp_load failed")


def main(argv: list[str]) -> int:
    if "--" not in argv or argv.index("--") != 1 or len(argv) < 3:
        print("usage: syscall_filter.py UNIT -- COMMAND...", file=sys.stderr)
        return 2
    allowed, number = unit_filter(Path(argv[0]))
    command = argv[2:]
    install(allowed, number)
    os.execvp(command[0], command)
    return 1  # not reached


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
