"""The one runner: a step on the bus. It subscribes the step's inputs, publishes what the step
emits, serves its queries, ticks or polls it, and reports its health, until the process stops."""

from __future__ import annotations

import contextlib
import logging
import threading
from collections.abc import Callable
from typing import Any

import zenoh

from schemas import Header, Message
from service.bus import Bus, Publisher, RawSample, congestion
from service.config import FusewatchConfig
from service.config.kinds import build_step
from service.errors import ConfigError
from service.runtime.core import StepCore
from service.runtime.process import Process, setup_process
from service.runtime.step import Answer, Emit, Foreign, Sample, Step

logger = logging.getLogger(__name__)

IDLE_WAIT_S = 0.5  # longest wait for input: how soon a stop is noticed


def run_process(name: str, cfg: FusewatchConfig, connect: list[str] | None) -> int:
    """Run configured process NAME (a sensor's driver, a worker, or 'sim', the simulated sensors
    together) until SIGTERM or SIGINT."""
    members = cfg.process_groups().get(name, [name])
    if members != [name]:
        return run_together(name, members, cfg, connect)
    step = build_step(name, cfg)
    if step is None:
        known = [s.name for s in cfg.sensors if s.enabled] + cfg.workers_enabled()
        raise ConfigError([f"no process named {name!r}; configured: {', '.join(known)}"])
    with Process(name, cfg, with_joins(cfg, connect, step), service=True) as process:
        run_step(process, step)
    return 0


def with_joins(cfg: FusewatchConfig, connect: list[str] | None, step: Step) -> list[str] | None:
    """Where the process connects: the supervisor, and the other networks its step joins."""
    if not step.joins:
        return connect
    return list(dict.fromkeys([*(connect or cfg.zenoh.listen + cfg.zenoh.connect), *step.joins]))


def run_together(group: str, names: list[str], cfg: FusewatchConfig, connect: list[str] | None) -> int:
    """Several steps in one operating-system process, each in its own thread with its own session,
    health and liveliness token, as if it were a process of its own. One that fails stops them all
    (and the supervisor restarts the group)."""
    steps = {}
    for name in names:
        step = build_step(name, cfg)
        if step is None:
            raise ConfigError([f"no process named {name!r} in {group}"])
        steps[name] = step
    stop = setup_process(group)
    failed: list[BaseException] = []

    def member(process: Process, step: Step) -> None:
        try:
            run_step(process, step)
        except BaseException as exc:  # handed to the main thread, which raises it
            logger.exception("%s failed; stopping %s", process.name, group)
            failed.append(exc)
        finally:
            stop.set()

    with contextlib.ExitStack() as sessions:
        # every member on the bus before any captures: no sensor starts while another is still connecting
        processes = [sessions.enter_context(Process(name, cfg, with_joins(cfg, connect, steps[name]), stop=stop,
                                                    service=True)) for name in steps]
        threads = [threading.Thread(target=member, args=(p, steps[p.name]), name=p.name) for p in processes]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
    if failed:
        raise failed[0]
    return 0


def run_step(process: Process, step: Step) -> None:
    bus = process.bus
    core = StepCore(process.name, step, bus.counters)
    process.health = core.health
    for inp in step.inputs:
        bus.subscribe(inp.key, inp.schemas[0] if len(inp.schemas) == 1 else None, depth=inp.depth, robots=inp.robots)
    others = {inp.key for inp in step.inputs if inp.robots}
    pubs: dict[str, Publisher[Message]] = {o.key: bus.publisher(o.key, o.schema) for o in step.outputs}
    foreign = ForeignTopics(bus, core.join(str(bus.session.info.zid())))
    step.sink = lambda sample: foreign.send([core.checked(sample)])
    core.wanted = lambda key: pubs[key].has_subscribers if key in pubs else foreign.wanted(key)
    for suffix, answer in step.queries().items():
        bus.queryable(suffix, _replies(bus, answer))
    try:
        while not process.stop.is_set() and not step.done:
            for ev in bus.arrivals(timeout=core.wait_s(IDLE_WAIT_S)):
                if isinstance(ev, RawSample):
                    publish(pubs, core.sample(ev.sub.name, ev.key, ev.payload, ev.attachment))
                elif ev.sub.name not in others:
                    publish(pubs, core.message(ev.sub.name, ev.header, ev.body))
                else:  # another robot's (the bus skips our own): its name from the key, fusewatch/<robot>/...
                    robot = ev.key.split("/", 2)[1]
                    publish(pubs, core.message(ev.sub.name, ev.header.model_copy(update={"robot": robot}), ev.body))
            publish(pubs, core.tick())
            core.prepare()
    finally:
        foreign.close()
        step.close()


class ForeignTopics:
    """The runner's side of a step's foreign topics: raw publishers and subscriptions, and the
    liveliness tokens, on the process's session."""

    def __init__(self, bus: Bus, foreign: Foreign) -> None:
        self.bus = bus
        self.pubs = {k: bus.session.declare_publisher(k, congestion_control=congestion(False)) for k in foreign.publishes}
        for expr in foreign.subscribes:
            bus.subscribe(expr, depth=foreign.depth, absolute=True, raw=True)
        for expr in foreign.watches:  # every token's coming and going is kept: a deep ring
            bus.subscribe(expr, depth=10_000, absolute=True, liveliness=True)
        self.tokens = [bus.session.liveliness().declare_token(t) for t in foreign.tokens]

    def wanted(self, key: str) -> bool:
        pub = self.pubs.get(key)
        if pub is None:
            return False
        try:
            status: Any = pub.matching_status  # as Publisher.has_subscribers reads it
            return bool(status.matching)
        except zenoh.ZError:
            return True

    def send(self, samples: list[Sample]) -> None:
        for s in samples:
            self.pubs[s.key].put(s.payload, attachment=s.attachment)
            self.bus.counters.sent(s.key)

    def close(self) -> None:
        for t in self.tokens:
            with contextlib.suppress(zenoh.ZError):
                t.undeclare()


def publish(pubs: dict[str, Publisher[Message]], emits: list[Emit]) -> None:
    for e in emits:
        pubs[e.key].put(e.body, e.stamp_ns, frame_id=e.frame_id, stages=dict(e.stages or {}))


def _replies(bus: Bus, answer: Answer) -> Callable[[str], list[tuple[Message, Header]]]:
    def on_query(params: str) -> list[tuple[Message, Header]]:
        return [(e.body, Header(robot=bus.robot, source=bus.process, frame_id=e.frame_id, stamp_ns=e.stamp_ns,
                                stages=dict(e.stages or {}))) for e in answer(params)]

    return on_query
