"""Time in the runner: when an input has gone quiet, when a periodic step's next tick is due, and
when the wall clock was stepped.

Each takes the current time as an argument, so the runner (host clocks) and the test node (a
clock the test moves) share them. Cadence and staleness run on the monotonic clock; capture
stamps are wall-clock (NTP steps it: a robot's clock set an hour back must not stop a sensor for
an hour, nor an hour forward count an hour of frames as dropped).
"""

from __future__ import annotations

from collections.abc import Mapping


class Staleness:
    """Which watched sources have been quiet longer than their limit.

    A source that has never been heard counts from the start, so a sensor that never comes up is
    reported after its limit, not at once and not never.
    """

    def __init__(self, limits_s: Mapping[str, float], start_s: float) -> None:
        self.limits_s = dict(limits_s)
        self._last = dict.fromkeys(self.limits_s, start_s)

    def seen(self, source: str, now_s: float) -> None:
        if source in self._last:
            self._last[source] = now_s

    def stale(self, now_s: float) -> frozenset[str]:
        return frozenset(s for s, t in self._last.items() if now_s - t > self.limits_s[s])


class Ticker:
    """The ticks of a step that runs at a fixed rate.

    A tick that is late by more than a period is skipped and counted, as a real sensor drops a
    frame its host did not read in time; the tick numbers go on counting the skipped ones.
    """

    def __init__(self, rate_hz: float, start_ns: int) -> None:
        self.period_ns = int(1e9 / rate_hz)
        self.next_ns = start_ns
        self.tick = 0
        self.skipped = 0

    def wait_s(self, now_ns: int) -> float:
        return max(0.0, (self.next_ns - now_ns) / 1e9)

    def due(self, now_ns: int) -> tuple[int, int] | None:
        """(tick number, the time it was due) when a tick is due at ``now_ns``, else None."""
        if now_ns < self.next_ns:
            return None
        behind = now_ns - self.next_ns
        if behind > self.period_ns:
            skipped = behind // self.period_ns
            self.skipped += skipped
            self.tick += skipped
            self.next_ns += skipped * self.period_ns
        out = (self.tick, self.next_ns)
        self.tick += 1
        self.next_ns += self.period_ns
        return out


CLOCK_STEP_S = 0.5  # the wall clock moved this much more (or less) than the monotonic one: a step


class ClockSteps:
    """Steps of the wall clock against the monotonic one (NTP, an operator's `date -s`): each is
    counted and its size kept once, for health; slews of NTP (microseconds a second) are not."""

    def __init__(self, wall_ns: int, mono_ns: int) -> None:
        self._offset = wall_ns - mono_ns
        self.count = 0
        self.last_s = 0.0

    def check(self, wall_ns: int, mono_ns: int) -> float | None:
        """The size of a step since the last check (seconds, negative: back), or None."""
        offset = wall_ns - mono_ns
        step = (offset - self._offset) / 1e9
        self._offset = offset
        if abs(step) < CLOCK_STEP_S:
            return None
        self.count += 1
        self.last_s = step
        return step
