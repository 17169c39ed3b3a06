"""A ROS node's publishers as rmw_zenoh has them: each topic's key, token, GID, sequence and rate
limit, and the sample (CDR payload, 33-byte attachment) of each message. No Zenoh here: the
runner publishes the samples and holds the tokens."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from service.config.ros2 import Ros2Topic
from service.ros2 import types, wire
from service.runtime.step import Sample


@dataclass
class RosPublisher:
    """One topic of one node: ``sample`` numbers each message from 1 (a gap reads as a lost
    message to a ROS subscriber, so only messages sent are numbered)."""

    endpoint: wire.Endpoint
    rate_hz: float | None = None
    sequence: int = 0
    last_ns: int | None = field(default=None, repr=False)

    @property
    def key(self) -> str:
        return self.endpoint.key

    def due(self, now_ns: int) -> bool:
        """Whether the rate limit lets a message go now."""
        return self.rate_hz is None or self.last_ns is None or now_ns - self.last_ns >= 1e9 / self.rate_hz * 0.95

    def sample(self, msg: Any, now_ns: int) -> Sample:
        self.sequence += 1
        self.last_ns = now_ns
        return Sample(self.key, types.cdr(msg, self.endpoint.msgtype),
                      wire.attachment(self.sequence, now_ns, self.endpoint.gid))


class RosNode:
    """A node's tokens and endpoints; ids count from 1 within the session (the node is 0)."""

    def __init__(self, domain_id: int, zid: str, namespace: str, name: str) -> None:
        self.node = wire.Node(domain_id, zid, 0, namespace, name)
        self.endpoints: list[wire.Endpoint] = []

    def endpoint(self, kind: str, topic: str, msgtype: str, qos: wire.Qos) -> wire.Endpoint:
        ep = wire.Endpoint(self.node, len(self.endpoints) + 1, "MP" if kind == "MP" else "MS",
                           wire.qualified(self.node.namespace, topic), msgtype, types.type_hash(msgtype), qos)
        self.endpoints.append(ep)
        return ep

    def publisher(self, topic: Ros2Topic, msgtype: str, name: str | None = None) -> RosPublisher:
        qos = wire.Qos(topic.reliability, topic.depth)
        return RosPublisher(self.endpoint("MP", name or topic.name, msgtype, qos), topic.rate_hz)

    def tokens(self) -> tuple[str, ...]:
        return (self.node.token(), *(ep.token() for ep in self.endpoints))
