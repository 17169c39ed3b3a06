"""What a process is: a step. Typed messages in, the messages to publish out; no Zenoh here.

A step declares the keys it reads (``inputs``) and writes (``outputs``). The runner (or the test
node) calls ``on_message`` for every input message, ``on_tick`` at ``rate_hz`` (simulated
sensors, file players), and ``poll`` in a loop for a device the step reads itself (a serial
port, a USB camera; it must return within about 0.1 s). Each call returns the messages to
publish as ``Emit``s and records its stage timings in the ``Context`` it is given.

A step keeps its own state (buffers, tracks) and reports its own conditions in ``degraded``
and ``info``; whether an input has gone quiet is the runner's business (``Context.stale``).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import ClassVar

from schemas import Header, Message

DEFAULT_STALE_AFTER_S = 1.0


@dataclass(frozen=True)
class Input:
    """A key the step reads.

    ``schemas`` are the message types accepted (any registered message when empty); ``depth``
    is how many wait while the step is busy (the oldest are dropped and counted); a ``source``
    name makes the runner watch the input: quiet for ``stale_after_s`` and it is stale, reported
    in health as ``<source>-stale`` and passed to the step in ``Context.stale``.
    """

    key: str
    schemas: tuple[type[Message], ...] = ()
    depth: int = 2
    source: str | None = None
    stale_after_s: float = DEFAULT_STALE_AFTER_S
    optional: bool = False  # the step works without it: a configuration where nothing publishes it is no error
    field: str = ""  # the field of the step's configuration section that asks for it (named in errors)
    # other robots' key, not this robot's: a key expression of robot names (``*``: every robot but
    # this one); the header's ``robot`` is then the one of the key it came on, which the router's
    # access control vouches for
    robots: str | None = None


@dataclass(frozen=True)
class Output:
    """A key the step writes, and the one message type it carries."""

    key: str
    schema: type[Message]


@dataclass(frozen=True)
class Ports:
    """What a step reads and writes, declared by its configuration before the step is built: the
    step takes these as its ``inputs`` and ``outputs``, and the dataflow graph (service/graph.py)
    is made of them, so the wiring is written once."""

    inputs: tuple[Input, ...] = ()
    outputs: tuple[Output, ...] = ()


@dataclass(frozen=True)
class Foreign:
    """Another system's topics a step speaks (ROS 2 over rmw_zenoh): absolute keys that carry
    bytes in that system's format, and the liveliness tokens that announce the step there. The
    runner publishes what the step ``send``s on ``publishes``, hands what arrives on
    ``subscribes`` to ``on_sample`` (the newest ``depth`` waiting, older ones dropped and counted),
    and holds ``tokens`` while the process runs."""

    publishes: tuple[str, ...] = ()
    subscribes: tuple[str, ...] = ()
    tokens: tuple[str, ...] = ()
    depth: int = 2
    # liveliness key expressions watched: each token that exists, comes or goes arrives at
    # ``on_sample`` on its key with payload b"alive" or b"gone" (service.bus.ALIVE, GONE)
    watches: tuple[str, ...] = ()


@dataclass(frozen=True)
class Sample:
    """Bytes for a foreign key: its payload and attachment, in the other system's format."""

    key: str
    payload: bytes
    attachment: bytes | None = None


@dataclass
class Emit:
    """A message to publish: on which output key, its body, and what goes into its header."""

    key: str
    body: Message
    stamp_ns: int
    frame_id: str = ""
    stages: Mapping[str, int] | None = None


@dataclass
class Context:
    """What the runner tells a step on each call, and where the step leaves its timings.

    ``now_ns`` is the host clock; ``tick_ns`` the time a tick was due (``on_tick`` only);
    ``stale`` the watched sources that are quiet now; ``wanted`` says whether anyone subscribes
    to an output key, so a simulator may skip work nobody reads.
    """

    now_ns: int
    stale: frozenset[str] = frozenset()
    tick_ns: int = 0
    timings: dict[str, float] = field(default_factory=dict)
    wanted: Callable[[str], bool] = field(default=lambda _key: True)

    def observe(self, stage: str, seconds: float) -> None:
        self.timings[stage] = self.timings.get(stage, 0.0) + seconds


# A query handler: the query's parameters in, the replies out (a ValueError is the asker's error).
Answer = Callable[[str], Sequence[Emit]]


class Step:
    """Base of every driver and worker step; subclasses override what they use."""

    inputs: Sequence[Input] = ()
    outputs: Sequence[Output] = ()
    rate_hz: float | None = None
    polls: ClassVar[bool] = False
    joins: Sequence[str] = ()  # another network's endpoints the process connects to as well (a ROS 2 router)

    def __init__(self) -> None:
        self.degraded: set[str] = set()
        self.info: dict[str, float | int | str] = {}
        self.decode_errors: dict[str, int] = {}
        self.done = False  # set when the step has nothing more to do (a recording played out): the process ends
        self.outbox: list[Sample] = []  # foreign samples sent, taken by the runner after each call
        self.sink: Callable[[Sample], None] | None = None  # or handed to the runner as they are sent

    def on_message(self, key: str, header: Header, body: Message, ctx: Context) -> list[Emit]:
        return []

    def on_tick(self, tick: int, ctx: Context) -> list[Emit]:
        return []

    def poll(self, ctx: Context) -> list[Emit]:
        return []

    def join(self, session_id: str) -> Foreign:
        """Called once the process is on the bus, with its session's id (the tokens of another
        system may name it): the foreign topics the step speaks. None by default."""
        return Foreign()

    def on_sample(self, key: str, payload: bytes, attachment: bytes | None, ctx: Context) -> list[Emit]:
        """A sample on one of the foreign keys subscribed (bytes as they came)."""
        return []

    def send(self, sample: Sample) -> None:
        """Publish bytes on one of the foreign keys (they are not fusewatch messages, so they do
        not travel as ``Emit``s): at once where the runner takes them so (one message may make
        several, the first need not wait for the last), else after the call."""
        if self.sink is not None:
            self.sink(sample)
        else:
            self.outbox.append(sample)

    def prepare(self, tick: int, ctx: Context) -> None:
        """Called once a tick's messages are out, with the next tick's number (``ctx.tick_ns``
        when it is due): work done ahead for it, so it is ready the moment it is due (a simulator
        renders its next frame)."""

    def queries(self) -> Mapping[str, Answer]:
        return {}

    def flag(self, name: str, on: bool) -> None:
        """Set or clear one of the step's own degraded conditions."""
        if on:
            self.degraded.add(name)
        else:
            self.degraded.discard(name)

    def close(self) -> None:
        """Release devices and files; called once when the process stops."""
