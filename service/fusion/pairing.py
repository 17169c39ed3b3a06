"""Pairing each RGB-D frame with the thermal frame captured last at or before it.

Thermal runs at 8-9 Hz and RGB-D at 30 Hz, so most thermal frames serve several RGB-D frames
(reused). A frame farther than the allowed skew is not used; every outcome is counted by reason.
An RGB-D frame is paired as it arrives, so the newest thermal frame can be a whole thermal period
old: the allowed skew is never less than the thermal camera's own period (measured from its
stamps), or a slower camera would be paired with some RGB-D cameras' phases and never with others.

Why at or before, not the nearest either way: a thermal frame captured a little after the RGB-D
frame is there only if it happened to arrive first, so "nearest" paired by arrival order, and a
replay of the same frames (other processes, other timing) paired some differently (18 of 97 people
messages in a CI run). The latest at or before is there in the order the sensors send; on one
clock (``eval --sim``) both rules pair the same. Only when every buffered frame is newer (the RGB-D
frame came late) is the oldest of them taken.
"""

from __future__ import annotations

from collections import Counter, deque
from dataclasses import dataclass, field
from typing import Generic, TypeVar

T = TypeVar("T")
PERIOD_MARGIN = 1.15  # a thermal period and its clock jitter


@dataclass
class Pairing(Generic[T]):
    item: T | None
    stamp_ns: int
    skew_ns: int  # thermal capture minus RGB-D capture
    outcome: str  # paired | reused | no-thermal | skew


@dataclass
class PairingBuffer(Generic[T]):
    max_skew_ns: int
    size: int = 8
    items: deque[tuple[int, T]] = field(default_factory=deque)
    counts: Counter[str] = field(default_factory=Counter)
    _used: set[int] = field(default_factory=set)

    @property
    def period_ns(self) -> int:
        """The median interval between the buffered frames (0 until there are two)."""
        stamps = [s for s, _ in self.items]
        gaps = sorted(b - a for a, b in zip(stamps, stamps[1:]) if b > a)
        return gaps[len(gaps) // 2] if gaps else 0

    @property
    def limit_ns(self) -> int:
        return max(self.max_skew_ns, int(PERIOD_MARGIN * self.period_ns))

    def add(self, stamp_ns: int, item: T) -> None:
        if self.items and stamp_ns <= self.items[-1][0]:
            self.counts["thermal-out-of-order"] += 1
            if any(s == stamp_ns for s, _ in self.items):
                return
        self.items.append((stamp_ns, item))
        self.items = deque(sorted(self.items, key=lambda it: it[0])[-self.size :])

    def pair(self, stamp_ns: int) -> Pairing[T]:
        """The frame for an RGB-D frame captured at ``stamp_ns``: the latest at or before it."""
        if not self.items:
            self.counts["no-thermal"] += 1
            return Pairing(None, 0, 0, "no-thermal")
        before = [it for it in self.items if it[0] <= stamp_ns]
        s, item = before[-1] if before else self.items[0]  # items are in stamp order
        skew = s - stamp_ns
        if abs(skew) > self.limit_ns:
            self.counts["skew"] += 1
            return Pairing(None, s, skew, "skew")
        outcome = "reused" if s in self._used else "paired"
        self._used.add(s)
        if len(self._used) > 4 * self.size:
            live = {st for st, _ in self.items}
            self._used &= live
        self.counts[outcome] += 1
        return Pairing(item, s, skew, outcome)
