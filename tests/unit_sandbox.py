"""Run a command inside the kernel-level restrictions a systemd unit file asks for, without
systemd: `NoNewPrivileges=`, `MemoryDenyWriteExecute=` (prctl PR_SET_MDWE, Linux 6.3+) and
`SystemCallFilter=` / `SystemCallErrorNumber=` (a seccomp filter built with libseccomp from
the syscall sets `systemd-analyze syscall-filter` lists). Tests use it to show that the
service still flies under its own unit's restrictions.

As a program: `python unit_sandbox.py SYSCALL_LIST_FILE ERRNO MDWE(0|1) -- COMMAND...`
applies the restrictions to itself and execs COMMAND.
"""

from __future__ import annotations

import ctypes
import errno
import os
import subprocess
import sys
from pathlib import Path

_PR_SET_NO_NEW_PRIVS = 38
_PR_SET_MDWE = 65
_PR_MDWE_REFUSE_EXEC_GAIN = 1
_SCMP_ACT_ALLOW = 0x7FFF0000
_SCMP_ACT_ERRNO = 0x00050000


def unit_settings(unit: Path, key: str) -> list[str]:
    """The values of every `key=` line in the unit's [Service] section, in order."""
    section = ""
    found = []
    for raw in unit.read_text().splitlines():
        line = raw.strip()
        if line.startswith("[") and line.endswith("]"):
            section = line[1:-1]
        elif section == "Service" and line.startswith(key + "="):
            found.append(line[len(key) + 1 :])
    return found


def _expand(systemd_analyze: str, name: str, seen: set[str]) -> set[str]:
    if not name.startswith("@"):
        return {name}
    if name in seen:
        return set()
    seen.add(name)
    listing = subprocess.run(
        [systemd_analyze, "syscall-filter", name],
        check=True,
        capture_output=True,
        text=True,
        timeout=60,
    ).stdout.splitlines()
    calls: set[str] = set()
    for line in listing[1:]:  # the first line is the set's own name
        entry = line.strip()
        if entry and not entry.startswith("#"):
            calls |= _expand(systemd_analyze, entry, seen)
    return calls


def allowed_syscalls(systemd_analyze: str, unit: Path) -> list[str]:
    """The allow list the unit's SystemCallFilter= lines add up to (systemd.exec(5): the
    first line without `~` starts an allow list, later `~` lines take calls out of it)."""
    allowed: set[str] | None = None
    for setting in unit_settings(unit, "SystemCallFilter"):
        deny = setting.startswith("~")
        names: set[str] = set()
        for word in setting.lstrip("~").split():
            names |= _expand(systemd_analyze, word, set())
        if deny:
            assert allowed is not None, "a deny-list-only filter is not emulated"
            allowed -= names
        else:
            allowed = names if allowed is None else allowed | names
    assert allowed, "the unit sets no SystemCallFilter="
    return sorted(allowed)


def sandboxed(systemd_analyze: str, unit: Path, command: list[str], workdir: Path) -> list[str]:
    """`command`, prefixed to run under the unit's restrictions."""
    syscalls = workdir / "syscalls.txt"
    syscalls.write_text("\n".join(allowed_syscalls(systemd_analyze, unit)))
    (errno_name,) = unit_settings(unit, "SystemCallErrorNumber")
    mdwe = unit_settings(unit, "MemoryDenyWriteExecute") == ["yes"]
    assert unit_settings(unit, "NoNewPrivileges") == ["yes"]
    return [
        sys.executable,
        str(Path(__file__).resolve()),
        str(syscalls),
        errno_name,
        "1" if mdwe else "0",
        "--",
        *command,
    ]


def _apply(syscall_file: str, errno_name: str, mdwe: bool) -> None:
    libc = ctypes.CDLL(None, use_errno=True)
    if libc.prctl(_PR_SET_NO_NEW_PRIVS, 1, 0, 0, 0) != 0:
        raise OSError(ctypes.get_errno(), "PR_SET_NO_NEW_PRIVS")
    if mdwe and libc.prctl(_PR_SET_MDWE, _PR_MDWE_REFUSE_EXEC_GAIN, 0, 0, 0) != 0:
        raise OSError(ctypes.get_errno(), "PR_SET_MDWE (needs Linux 6.3 or newer)")
    seccomp = ctypes.CDLL("libseccomp.so.2")
    seccomp.seccomp_init.restype = ctypes.c_void_p
    seccomp.seccomp_init.argtypes = [ctypes.c_uint32]
    seccomp.seccomp_syscall_resolve_name.argtypes = [ctypes.c_char_p]
    seccomp.seccomp_rule_add_array.argtypes = [
        ctypes.c_void_p,
        ctypes.c_uint32,
        ctypes.c_int,
        ctypes.c_uint,
        ctypes.c_void_p,
    ]
    seccomp.seccomp_load.argtypes = [ctypes.c_void_p]
    context = seccomp.seccomp_init(_SCMP_ACT_ERRNO | getattr(errno, errno_name))
    for name in Path(syscall_file).read_text().split():
        number = seccomp.seccomp_syscall_resolve_name(name.encode())
        if number >= 0:  # names of other architectures do not resolve, as in systemd
            seccomp.seccomp_rule_add_array(context, _SCMP_ACT_ALLOW, number, 0, None)
    if seccomp.seccomp_load(context) != 0:
        raise OSError("seccomp_load failed")


if __name__ == "__main__":
    syscall_file, errno_name, mdwe_flag, separator, *target = sys.argv[1:]
    assert separator == "--" and target, __doc__
    _apply(syscall_file, errno_name, mdwe_flag == "1")
    os.execv(target[0], target)
