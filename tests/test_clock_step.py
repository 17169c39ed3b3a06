"""The wall clock stepped an hour back and two forward while a periodic step runs (an injected
pair of clocks: the monotonic one goes on, the wall one jumps, as NTP or `date -s` would): it
ticks on at its rate, its stamps follow the wall clock, no frame is counted dropped, an input
does not go stale, and each step is said once in health."""

from __future__ import annotations

from schemas import Header, Message, People
from service.runtime.core import StepCore
from service.runtime.step import Context, Emit, Input, Output, Step

HOUR_NS = 3600 * 10**9


class Camera(Step):
    """A 10 Hz sensor that also reads one input (its staleness is watched)."""

    inputs = (Input("cmd", (People,), source="cmd", stale_after_s=1.0),)
    outputs = (Output("frames", People),)
    rate_hz = 10.0

    def on_message(self, key: str, header: Header, body: Message, ctx: Context) -> list[Emit]:
        return []

    def on_tick(self, tick: int, ctx: Context) -> list[Emit]:
        return [Emit("frames", People(people=[]), ctx.tick_ns)]


def test_a_stepped_wall_clock_neither_stops_a_sensor_nor_floods_it_with_drops_and_is_said_once() -> None:
    mono = [100.0]
    offset = [1_800_000_000 * 10**9]  # wall = monotonic + offset
    core = StepCore("cam", Camera(), monotonic=lambda: mono[0], wall_ns=lambda: round(mono[0] * 1e9) + offset[0])
    stamps: list[int] = []
    healths = []
    for i in range(60):  # 6 s at 10 Hz; the clock steps at 2 s (back 1 h) and 4 s (forward 2 h)
        if i == 20:
            offset[0] -= HOUR_NS
        if i == 40:
            offset[0] += 2 * HOUR_NS
        core.message("cmd", Header(stamp_ns=0), People(people=[]))  # its input keeps coming
        stamps += [e.stamp_ns for e in core.tick()]
        if i % 10 == 9:
            healths.append(core.health())
        mono[0] += 0.1
    assert len(stamps) == 60  # every tick, across both steps
    gaps = [b - a for a, b in zip(stamps, stamps[1:])]
    assert sorted(set(round(g / 1e6) for g in gaps)) == [-3_599_900, 100, 7_200_100]  # the stamps are wall-clock
    last = healths[-1]
    assert "capture" not in last.drops and last.degraded == []
    assert [h.info.get("clock_steps", 0) for h in healths] == [0, 0, 1, 1, 2, 2]
    assert last.info["clock_step_last_s"] == 7200.0
