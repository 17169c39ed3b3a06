"""Run a step without Zenoh: feed it messages, read what it publishes (in the spirit of dora's
test node). Every message goes through the wire codec both ways, as it would on the bus, and
the clock is the test's own, so staleness and ticks are exact."""

from __future__ import annotations

from collections.abc import Iterable

from schemas import Header, Health, Message, SchemaError, decode, encode
from service.runtime.core import StepCore
from service.runtime.step import Emit, Sample, Step


def zenoh_match(expr: str, key: str) -> bool:
    """Whether a key expression whose only wildcard is a last ``*`` chunk takes ``key``."""
    head, _, last = expr.rpartition("/")
    return key == expr or (last == "*" and key.rpartition("/")[0] == head)


START_S = 1_000.0  # a test node's clock starts here (seconds); simulated scenes run on it start there too
SESSION_ID = "1f" * 16  # the Zenoh id a test node's step is told it has


class TestNode:
    """``feed`` an input message, ``tick`` a periodic or polling step, ``query`` its queryables.

    ``now_s`` is the test's clock (seconds); ``advance`` moves it. Published messages are
    returned from each call and also kept in ``published``; the foreign samples the step sends
    (ROS 2) are kept in ``samples``.
    """

    __test__ = False  # not a pytest test class

    def __init__(self, step: Step, name: str = "step", robot: str = "test", now_s: float = START_S) -> None:
        self.step, self.robot, self.now_s = step, robot, now_s
        self.core = StepCore(name, step, monotonic=lambda: self.now_s, wall_ns=self.now_ns)
        self.foreign = self.core.join(SESSION_ID)
        self.subscribed: set[str] = {o.key for o in step.outputs} | set(self.foreign.publishes)
        self.core.wanted = lambda key: key in self.subscribed
        self.published: list[Emit] = []
        self.samples: list[Sample] = []
        self._seq = 0

    def now_ns(self) -> int:
        """The clock in nanoseconds, rounded: a clock set to a tick's time (``next_ns / 1e9``)
        reads that tick's nanosecond, where truncating could read one before and leave it not due."""
        return round(self.now_s * 1e9)

    def advance(self, seconds: float) -> None:
        self.now_s += seconds

    def feed(self, key: str, body: Message, stamp_ns: int | None = None, frame_id: str = "") -> list[Emit]:
        """Deliver ``body`` on input ``key`` (as received from the wire) and return what is published."""
        if key not in self.core.inputs:
            raise KeyError(f"{key!r} is not an input of this step; inputs: {sorted(self.core.inputs)}")
        self._seq += 1
        header = Header(robot=self.robot, source="test", frame_id=frame_id, seq=self._seq,
                        stamp_ns=stamp_ns if stamp_ns is not None else self.now_ns())
        env = decode(encode(body, header))
        return self._out(self.core.message(key, env.header, env.body))

    def feed_payload(self, key: str, payload: bytes, stamp_ns: int | None = None) -> list[Emit]:
        """Deliver raw bytes: what does not decode is counted and dropped, as the bus does.
        ``stamp_ns`` in place of the payload's (the same bytes fed again later, as a loop)."""
        inp = self.core.inputs[key]
        try:
            env = decode(payload, inp.schemas[0] if len(inp.schemas) == 1 else None)
        except SchemaError as exc:
            self.core.counters.bad(key, str(exc))
            return []
        header = env.header if stamp_ns is None else env.header.model_copy(update={"stamp_ns": stamp_ns})
        return self._out(self.core.message(key, header, env.body))

    def tick(self, times: int = 1) -> list[Emit]:
        """Call the step's periodic tick (moving the clock one period each) or its poll."""
        out: list[Emit] = []
        for _ in range(times):
            if self.core.ticker is not None:
                self.now_s = max(self.now_s, self.core.ticker.next_ns / 1e9)
            out += self._out(self.core.tick())
            self.core.prepare()
        return out

    def query(self, suffix: str, params: str = "") -> list[Emit]:
        answer = self.step.queries()[suffix]
        return [self._roundtrip(e) for e in answer(params)]

    def health(self) -> Health:
        return self.core.health()

    def _roundtrip(self, e: Emit) -> Emit:
        header = Header(robot=self.robot, source="step", frame_id=e.frame_id, stamp_ns=e.stamp_ns,
                        stages=dict(e.stages or {}))
        body = decode(encode(e.body, header)).body
        return Emit(e.key, body, e.stamp_ns, e.frame_id, e.stages)

    def feed_sample(self, key: str, payload: bytes, attachment: bytes | None) -> list[Emit]:
        """Deliver bytes on a key of one of the step's foreign subscriptions, as the bus hands them over."""
        name = next((e for e in self.foreign.subscribes if zenoh_match(e, key)), key)
        return self._out(self.core.sample(name, key, payload, attachment))

    def _out(self, emits: Iterable[Emit]) -> list[Emit]:
        out = [self._roundtrip(e) for e in emits]
        self.published += out
        self.samples += self.core.samples()
        return out
