"""A command of fusewatch that a tool starts (`eval --live`, `bench pipeline`, `demo`, the fleet's
bench): it must not outlive the tool. In its own session (so a Ctrl-C at the tool's terminal is
the tool's to handle, and the tool stops it in order), with a parent-death signal: if the tool
dies, by any signal, SIGKILL included, the kernel sends the child SIGTERM, and the supervisor
stops the rest as on any SIGTERM. (After `make eval` was stopped by a timeout, the service its
`eval --live` had started ran on with no parent for 18 minutes.) The tool's pid is also in the
child's environment, so the supervisor sees the tool gone by its parent changing even if that
signal is not acted on (once in CI a killed tool's service was still up 20 s later).
"""

from __future__ import annotations

import ctypes
import functools
import os
import signal
import subprocess
import sys
from pathlib import Path
from typing import Any

PR_SET_PDEATHSIG = 1  # linux/prctl.h
TIED_TO = "FUSEWATCH_TIED_TO"  # the pid of the tool a command must not outlive
ROOT = Path(__file__).resolve().parents[2]


def _die_with(parent: int) -> None:
    """In the child, before exec: SIGTERM when the parent goes (and at once if it went already)."""
    ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0)
    if os.getppid() != parent:
        os._exit(1)


def start_fusewatch(*args: str, **popen: Any) -> subprocess.Popen[Any]:
    """``fusewatch ARGS`` (this interpreter, this checkout), ended when the caller is."""
    parent = os.getpid()
    env = {**popen.pop("env", os.environ), TIED_TO: str(parent)}
    return subprocess.Popen([sys.executable, "-m", "service.cli", *args], cwd=popen.pop("cwd", ROOT), env=env,
                            start_new_session=True, preexec_fn=lambda: _die_with(parent), **popen)


@functools.cache
def _tool_pid() -> int | None:
    tied = os.environ.get(TIED_TO, "")
    return int(tied) if tied.isdigit() else None


def tool_gone() -> bool:
    """Whether this process was started by a tool (``start_fusewatch``) that has ended since: its
    parent is no longer that tool. False for a service started any other way (systemd, a shell)."""
    tool = _tool_pid()  # read once: the supervisor asks ten times a second
    return tool is not None and os.getppid() != tool


def stat_fields(pid: int | None) -> list[str] | None:
    """The fields of /proc/<pid>/stat after the command's name (state first, then the parent's
    pid, ...); None when there is no such process."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            fields = f.read().rsplit(")", 1)[1].split()
    except (OSError, IndexError):
        return None
    return fields or None


def process_state(pid: int | None) -> str | None:
    """The kernel's one-letter state of ``pid`` (R, S, T stopped by a signal, Z a zombie ...)."""
    fields = stat_fields(pid)
    return fields[0] if fields else None


def descendants(root: int) -> list[int]:
    """``root`` and every process below it now, from /proc (what must be gone after a stop)."""
    parent: dict[int, int] = {}
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            fields = stat_fields(int(d.name))
            if fields is not None and len(fields) > 1 and fields[1].isdigit():
                parent[int(d.name)] = int(fields[1])
    out, todo = [], [root]
    while todo:
        pid = todo.pop()
        out.append(pid)
        todo.extend(p for p, pp in parent.items() if pp == pid)
    return out
