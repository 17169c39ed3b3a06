"""What the supervisor does when a child exits or stops responding: plain rules on plain state,
so that they are tested without processes (the supervisor applies them to real ones)."""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field
from typing import Literal

from service.config.supervisor import SupervisorSettings
from service.errors import EXIT_CANNOT_START

STABLE_AFTER_S = 30.0  # a child that ran this long starts again from the first back-off, out of a crash loop

State = Literal["running", "waiting", "failed", "finished"]


@dataclass
class Child:
    """The supervisor's record of one child process (times are the supervisor's monotonic clock)."""

    name: str
    required: bool = False
    state: State = "waiting"
    started: float = 0.0
    pid: int | None = None
    last_heard: float | None = None  # the last health this pid published
    next_start: float = 0.0
    backoff_s: float = 0.0
    restarts: deque[float] = field(default_factory=deque)  # when it was restarted, within the window
    restarts_total: int = 0
    stopped_since: float | None = None  # when it was first seen stopped by a signal (SIGSTOP)
    crashloop: bool = False  # restarted max_restarts times within the window: the long back-off, until stable
    last_exit: int | None = None
    why: str = ""  # the last thing that happened to it, for health and the journal


class RestartPolicy:
    def __init__(self, settings: SupervisorSettings) -> None:
        self.s = settings

    def started(self, c: Child, pid: int, now: float) -> None:
        c.state, c.pid, c.started, c.last_heard, c.stopped_since = "running", pid, now, None, None

    def heard(self, c: Child, pid: int, now: float) -> None:
        if c.state == "running" and pid == c.pid:
            c.last_heard = now

    def stalled(self, c: Child, now: float) -> bool:
        """A running child whose health has gone quiet (or never came) has stopped responding."""
        if c.state != "running":
            return False
        if c.last_heard is None:
            return now - c.started > self.s.start_grace_s
        return now - c.last_heard > self.s.stall_after_s

    def stopped(self, c: Child, is_stopped: bool, now: float) -> bool:
        """A running child the kernel says is stopped (SIGSTOP: state T) will not report health
        until continued: after ``stopped_after_s`` it is handled as stalled, not after stall_after_s."""
        if c.state != "running" or not is_stopped:
            c.stopped_since = None
            return False
        if c.stopped_since is None:
            c.stopped_since = now
        return now - c.stopped_since > self.s.stopped_after_s

    def exited(self, c: Child, code: int, now: float) -> State:
        """A child's process ended with ``code`` (negative: killed by that signal): what next."""
        c.last_exit, c.pid = code, None
        if code == 0:
            c.state, c.why = "finished", "exited 0 on its own: finished, not restarted"
            return c.state
        if code == EXIT_CANNOT_START:
            c.state, c.why = "failed", f"could not start (exit {code}): see its error above; not restarted"
            return c.state
        ran = now - c.started
        if ran > STABLE_AFTER_S:
            c.backoff_s, c.crashloop = self.s.backoff_first_s, False
        elif c.backoff_s == 0.0:
            c.backoff_s = self.s.backoff_first_s
        while c.restarts and now - c.restarts[0] > self.s.restart_window_s:
            c.restarts.popleft()
        if len(c.restarts) >= self.s.max_restarts:
            if c.required:
                c.state = "failed"
                c.why = (f"exited with {code}; {len(c.restarts)} restarts within {self.s.restart_window_s:.0f} s "
                         "already: failed, not restarted (required: the service stops for systemd to restart it)")
                return c.state
            c.crashloop, c.backoff_s = True, max(c.backoff_s, self.s.backoff_max_s)
        c.restarts.append(now)
        c.restarts_total += 1
        c.state, c.next_start = "waiting", now + c.backoff_s
        loop = f"crash loop ({self.s.max_restarts}+ restarts within {self.s.restart_window_s:.0f} s): " \
            if c.crashloop else ""
        c.why = f"{loop}exited with {code} after {ran:.1f} s; restarting in {c.backoff_s:.1f} s"
        c.backoff_s = min(c.backoff_s * 2, self.s.crashloop_max_s if c.crashloop else self.s.backoff_max_s)
        return c.state

    def due(self, c: Child, now: float) -> bool:
        return c.state == "waiting" and now >= c.next_start
