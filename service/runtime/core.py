"""Running a step, whatever carries its messages: the part the Zenoh runner and the test node share.

It checks each input message against the input's schemas, tracks which watched sources are
stale, ticks periodic steps, keeps the stage timings the step records, and builds the Health of
the process from all of it.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable

import cv2

from schemas import Header, Health, Message
from service.counters import Counters
from service.runtime.clock import ClockSteps, Staleness, Ticker
from service.runtime.health import HealthReport
from service.runtime.step import Context, Emit, Foreign, Input, Sample, Step

logger = logging.getLogger(__name__)


class StepCore:
    """One step and its bookkeeping. ``monotonic`` and ``wall_ns`` are the clocks (tests move them)."""

    def __init__(self, name: str, step: Step, counters: Counters | None = None,
                 monotonic: Callable[[], float] = time.monotonic, wall_ns: Callable[[], int] = time.time_ns) -> None:
        self.name, self.step = name, step
        self.counters = counters if counters is not None else Counters()
        self.monotonic, self.wall_ns = monotonic, wall_ns
        self.report = HealthReport(name, self.counters, monotonic)
        self.inputs: dict[str, Input] = {i.key: i for i in step.inputs}
        self.outputs = {o.key: o for o in step.outputs}
        self.staleness = Staleness({i.source: i.stale_after_s for i in step.inputs if i.source}, monotonic())
        # the cadence on the monotonic clock; each tick's stamp is its wall-clock time
        self.ticker = Ticker(step.rate_hz, self._mono_ns()) if step.rate_hz else None
        self.clock_steps = ClockSteps(wall_ns(), self._mono_ns())
        self.wanted: Callable[[str], bool] = lambda _key: True
        self.foreign = Foreign()
        self._warned: set[str] = set()
        self._ticked = False

    def _mono_ns(self) -> int:
        return round(self.monotonic() * 1e9)

    def _wall_of(self, mono_ns: int) -> int:
        """The wall-clock time of a moment on the monotonic clock (a tick's, due or next)."""
        return self.wall_ns() - (self._mono_ns() - mono_ns)

    def join(self, session_id: str) -> Foreign:
        """The step's foreign topics, once its session's id is known."""
        self.foreign = self.step.join(session_id)
        return self.foreign

    def context(self, tick_ns: int = 0) -> Context:
        return Context(now_ns=self.wall_ns(), stale=self.staleness.stale(self.monotonic()), tick_ns=tick_ns,
                       wanted=self.wanted)

    def _done(self, ctx: Context, out: list[Emit]) -> list[Emit]:
        self.report.observe(ctx.timings)
        for e in out:
            if e.key not in self.outputs:
                raise KeyError(f"step {self.name} emitted on {e.key!r}, which is not one of its outputs")
        return out

    def message(self, key: str, header: Header, body: Message) -> list[Emit]:
        """One input message (already decoded). A body of a type the input does not take, or one
        the step fails on (valid fields that do not fit together: a depth image of another size
        than the colour), is counted as a bad message on that key and dropped; the process goes on."""
        inp = self.inputs[key]
        if inp.schemas and not isinstance(body, inp.schemas):
            self.counters.bad(key, f"unexpected {type(body).__name__}")
            return []
        if inp.source:
            self.staleness.seen(inp.source, self.monotonic())
        ctx = self.context()
        try:
            out = self.step.on_message(key, header, body, ctx)
        except (ValueError, IndexError, cv2.error) as exc:
            logger.warning("%s: dropped a message on %s the step could not use", self.name, key, exc_info=True)
            self.counters.bad(key, f"step failed on it: {type(exc).__name__}: {exc}")
            return []
        return self._done(ctx, out)

    def sample(self, name: str, key: str, payload: bytes, attachment: bytes | None) -> list[Emit]:
        """One sample on a foreign key (``name``: the subscription's expression, where health
        counts it). What the step cannot use is counted as bad there and dropped, with one
        warning line the first time a subscription has one; the process goes on."""
        ctx = self.context()
        try:
            out = self.step.on_sample(key, payload, attachment, ctx)
        except (ValueError, IndexError, cv2.error) as exc:
            if name not in self._warned:
                self._warned.add(name)
                logger.warning("%s: dropped a sample on %s (and will count, not say, any more): %s", self.name, key, exc)
            self.counters.bad(name, f"{type(exc).__name__}: {exc}")
            return []
        return self._done(ctx, out)

    def samples(self) -> list[Sample]:
        """The foreign samples the step sent since last asked."""
        out, self.step.outbox = self.step.outbox, []
        return [self.checked(s) for s in out]

    def checked(self, s: Sample) -> Sample:
        if s.key not in self.foreign.publishes:
            raise KeyError(f"step {self.name} sent on {s.key!r}, which it did not declare")
        return s

    def wait_s(self, cap_s: float) -> float:
        """How long the runner may wait for input before the step needs calling again."""
        if self.step.polls:
            return 0.0
        if self.ticker is None:
            return cap_s
        return min(cap_s, self.ticker.wait_s(self._mono_ns()))

    def tick(self) -> list[Emit]:
        """The periodic call, when one is due; the device poll, for a polling step."""
        out: list[Emit] = []
        if self.ticker is not None:
            due = self.ticker.due(self._mono_ns())
            if due is not None:
                ctx = self.context(tick_ns=self._wall_of(due[1]))
                out += self._done(ctx, self.step.on_tick(due[0], ctx))
                self._ticked = True
        if self.step.polls:
            ctx = self.context()
            out += self._done(ctx, self.step.poll(ctx))
        return out

    def prepare(self) -> None:
        """After a tick's messages are published: the step's work ahead for the next tick."""
        if self._ticked and self.ticker is not None:
            self._ticked = False
            ctx = self.context(tick_ns=self._wall_of(self.ticker.next_ns))
            self.step.prepare(self.ticker.tick, ctx)
            self.report.observe(ctx.timings)

    def degraded(self) -> list[str]:
        stale = self.staleness.stale(self.monotonic())
        return sorted(self.step.degraded | {f"{s}-stale" for s in stale})

    def health(self, alive: bool = True) -> Health:
        drops = {"capture": self.ticker.skipped} if self.ticker is not None and self.ticker.skipped else None
        step = self.clock_steps.check(self.wall_ns(), self._mono_ns())
        if step is not None:
            logger.warning("%s: the wall clock was stepped %+.1f s (capture stamps follow it; cadence, staleness "
                           "and restarts run on the monotonic clock)", self.name, step)
        info = dict(self.step.info)
        if self.clock_steps.count:
            info.update({"clock_steps": self.clock_steps.count, "clock_step_last_s": round(self.clock_steps.last_s, 3)})
        return self.report.health(alive, self.degraded(), info, self.step.decode_errors, drops)
