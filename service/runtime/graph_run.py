"""A configuration's whole graph in one process, on one simulated clock: what ``eval --sim``, the
benchmarks, ``export --sim`` and the tests run (real processes on the bus are service/evaluate/live.py).

Each process's step is built as the supervisor builds it (through the registry) and runs on a
test node, so every message goes through the wire codec and the step's core as in production:
schema checks, staleness, ticks, ``prepare``, decode errors. The sensors tick at their own rates,
earliest first, and each message goes to every step the graph has an edge to, as the bus would
carry it (with no transport time).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Iterator, Mapping

from schemas import Message
from service import keys
from service.config.kinds import build_step
from service.config.models import FusewatchConfig
from service.graph import build_graph
from service.runtime.step import Step
from service.runtime.testnode import START_S, TestNode


class GraphRun:
    """Every enabled process of ``cfg`` as a step on one clock that starts at ``START_S``.

    ``steps`` puts a step of the caller's in place of a process's own (a detector under test).
    The scene's truth is wanted by every node: a simulator renders it as it would for a scorer.
    """

    def __init__(self, cfg: FusewatchConfig, steps: Mapping[str, Step] | None = None) -> None:
        self.cfg, self.graph = cfg, build_graph(cfg)
        self.nodes: dict[str, TestNode] = {}
        for node in self.graph.nodes:
            step = (steps or {}).get(node.name) or build_step(node.name, cfg)
            if step is None:
                raise KeyError(f"no step for process {node.name!r}")
            self.nodes[node.name] = TestNode(step, name=node.name, robot=cfg.robot, now_s=START_S)
            self.nodes[node.name].subscribed.add(keys.SIM_TRUTH)
        self.routes: dict[str, list[TestNode]] = {}
        for edge in self.graph.edges:
            reader = self.nodes[edge.reader]
            if reader not in self.routes.setdefault(edge.key, []):
                self.routes[edge.key].append(reader)
        self.sensors = [n for n in self.nodes.values() if n.core.ticker is not None]
        self.until_ns = round(START_S * 1e9)  # where the last run of the clock stopped

    def step(self, name: str) -> Step:
        return self.nodes[name].step

    def messages(self, seconds: float) -> Iterator[tuple[str, Message, int]]:
        """(key, message, capture stamp) of every message any step publishes over the next
        ``seconds`` of the clock, in the order the bus would carry them."""
        end_ns = self.until_ns = self.until_ns + round(seconds * 1e9)
        while self.sensors:
            sensor = min(self.sensors, key=lambda n: n.core.ticker.next_ns)  # type: ignore[union-attr]
            now_ns = sensor.core.ticker.next_ns  # type: ignore[union-attr]
            if now_ns >= end_ns:
                return
            for n in self.nodes.values():
                n.now_s = now_ns / 1e9
            queue: deque[tuple[str, Message, int]] = deque((e.key, e.body, e.stamp_ns) for e in sensor.tick())
            while queue:
                key, body, stamp = queue.popleft()
                yield key, body, stamp
                for n in self.routes.get(key, []):
                    queue.extend((e.key, e.body, e.stamp_ns) for e in n.feed(key, body, stamp))
