"""Where the supervisor's children come from: a process forked from the supervisor before it opens
Zenoh, that forks each child when asked.

A forked child shares, page for page, everything imported before the fork (numpy, OpenCV, Zenoh,
every driver and worker module) with the supervisor, the zygote and its siblings, instead of
holding a copy of its own. The supervisor cannot fork children itself once its Zenoh session runs
(the session's threads do not survive a fork), hence the zygote. multiprocessing's fork server
works the same way but starts from a fresh interpreter, so the supervisor's own copy of those
modules (about 40 MB) was shared with nobody.

The zygote answers each request with the child's pid and reports each child's exit code; the
supervisor signals children directly. When the supervisor goes (its socket closes), the zygote
stops the children that are left and exits, so none outlives the service.
"""

from __future__ import annotations

import gc
import itertools
import os
import signal
import socket
import sys
import time
import traceback
from collections.abc import Callable
from multiprocessing.connection import Connection
from typing import Any, NoReturn

POLL_S = 0.05  # how often the zygote reaps children between requests
STOP_GRACE_S = 3.0


class Zygote:
    """Forks the zygote now; ``spawn(args)`` then runs ``target(*args)`` in a new child."""

    def __init__(self, target: Callable[..., None]) -> None:
        ours, theirs = socket.socketpair()
        pid = os.fork()
        if pid == 0:  # the zygote
            ours.close()
            os._exit(_serve(Connection(theirs.detach()), target))
        theirs.close()
        self.pid = pid
        self.conn = Connection(ours.detach())
        self._tokens = itertools.count()
        self._started: dict[int, int] = {}  # request token -> child pid
        self._exits: dict[int, int] = {}  # child pid -> exit code (negative: killed by that signal)
        self._gone = False

    def spawn(self, args: tuple[Any, ...], timeout: float = 10.0) -> ForkedChild:
        token = next(self._tokens)
        self.conn.send((token, args))
        deadline = time.monotonic() + timeout
        while token not in self._started:
            if time.monotonic() > deadline or not self._read(deadline - time.monotonic()):
                raise RuntimeError("the zygote did not start a child (has it died?)")
        return ForkedChild(self, self._started.pop(token))

    def exitcode(self, pid: int, wait_s: float = 0.0) -> int | None:
        deadline = time.monotonic() + wait_s
        while pid not in self._exits and self._read(max(0.0, deadline - time.monotonic())):
            pass
        return self._exits.get(pid)

    def _read(self, timeout: float) -> bool:
        """Take in one report, if one comes within ``timeout``."""
        try:
            if not self.conn.poll(timeout):
                return False
            kind, a, b = self.conn.recv()
        except (EOFError, OSError):
            return False
        if kind == "started":
            self._started[a] = b
        else:
            self._exits[a] = b
        return True

    def alive(self) -> bool:
        if self._gone:
            return False
        try:
            self._gone = os.waitpid(self.pid, os.WNOHANG)[0] != 0
        except ChildProcessError:
            self._gone = True
        return not self._gone

    def close(self) -> None:
        self.conn.close()
        if not self._gone:
            try:
                os.waitpid(self.pid, 0)
            except ChildProcessError:
                pass


class ForkedChild:
    """A child of the zygote, as the supervisor sees it (the part of multiprocessing's Process it uses)."""

    def __init__(self, zygote: Zygote, pid: int) -> None:
        self.zygote, self.pid = zygote, pid

    @property
    def exitcode(self) -> int | None:
        code = self.zygote.exitcode(self.pid)
        if code is None and not self.zygote.alive() and not _exists(self.pid):
            return -signal.SIGKILL  # its parent is gone, and so is it: how it ended is not known
        return code

    def is_alive(self) -> bool:
        return self.exitcode is None

    def join(self, timeout: float | None = None) -> None:
        deadline = time.monotonic() + (1e9 if timeout is None else timeout)
        self.zygote.exitcode(self.pid, wait_s=deadline - time.monotonic())
        while self.exitcode is None and time.monotonic() < deadline:  # no zygote to tell us
            time.sleep(POLL_S)

    def terminate(self) -> None:
        self._signal(signal.SIGTERM)

    def kill(self) -> None:
        self._signal(signal.SIGKILL)

    def _signal(self, sig: int) -> None:
        if self.exitcode is None:
            try:
                os.kill(self.pid, sig)
            except ProcessLookupError:
                pass


def _exists(pid: int) -> bool:
    """Whether ``pid`` still runs (a zombie no one reaps has ended)."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except (FileNotFoundError, IndexError):
        return False
    except OSError:  # no /proc: ask the kernel
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return False
        return True


def _serve(conn: Connection, target: Callable[..., None]) -> int:
    """The zygote's loop: fork on each request, reap and report exits, until the supervisor goes."""
    signal.signal(signal.SIGTERM, signal.SIG_IGN)  # the supervisor stops the service, then us
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    # what the children inherit is never collected: their collector neither scans it (time) nor
    # writes to its pages (which would copy them into each child)
    gc.freeze()
    children: set[int] = set()
    while True:
        try:
            if conn.poll(POLL_S):
                token, args = conn.recv()
                pid = os.fork()
                if pid == 0:
                    conn.close()
                    _child(target, args)
                children.add(pid)
                conn.send(("started", token, pid))
            for pid, code in _reap(children):
                conn.send(("exited", pid, code))
        except (EOFError, OSError):  # the supervisor is gone
            break
    _stop(children)
    return 0


def _child(target: Callable[..., None], args: tuple[Any, ...]) -> NoReturn:
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    code = 1
    try:
        target(*args)
        code = 0
    except SystemExit as exc:
        code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
    except BaseException:
        traceback.print_exc()
    finally:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)


def _reap(children: set[int]) -> list[tuple[int, int]]:
    done = []
    while children:
        try:
            pid, status = os.waitpid(-1, os.WNOHANG)
        except ChildProcessError:
            break
        if pid == 0:
            break
        children.discard(pid)
        done.append((pid, os.waitstatus_to_exitcode(status)))
    return done


def _stop(children: set[int]) -> None:
    for sig in (signal.SIGTERM, signal.SIGKILL):
        for pid in children:
            try:
                os.kill(pid, sig)
            except ProcessLookupError:
                pass
        deadline = time.monotonic() + STOP_GRACE_S
        while children and time.monotonic() < deadline:
            _reap(children)
            time.sleep(POLL_S)
        if not children:
            return
