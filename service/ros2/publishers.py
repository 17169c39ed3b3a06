"""A ROS node's publishers and subscriptions as rmw_zenoh has them: each topic's key, token, GID,
sequence and rate limit, the sample (CDR payload, 33-byte attachment) of each message sent, and
each sample received checked and decoded. No Zenoh here: the runner carries the samples and
holds the tokens."""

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

    def sample(self, payload: bytes, now_ns: int) -> Sample:
        """The CDR ``payload`` as this topic's next sample."""
        self.sequence += 1
        self.last_ns = now_ns
        return Sample(self.key, payload, wire.attachment(self.sequence, now_ns, self.endpoint.gid))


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


class RosSubscriptions:
    """A node's subscriptions: each a key expression under any type hash (so another distro's
    message is said, not silently missed), and the samples that arrive decoded."""

    def __init__(self, node: RosNode) -> None:
        self.node = node
        self.roles: dict[str, tuple[str, str, str, str]] = {}  # key expression -> role, topic, type, hash

    def add(self, role: str, topic: str, msgtype: str, qos: wire.Qos) -> str:
        ep = self.node.endpoint("MS", topic, msgtype, qos)
        expr = ep.key.rsplit("/", 1)[0] + "/*"
        self.roles[expr] = (role, ep.topic, msgtype, ep.type_hash)
        return expr

    def decode(self, key: str, payload: bytes, attachment: bytes | None) -> tuple[str, Any]:
        """(role, message) of a sample; ValueError naming the topic when it is another type's
        (both hashes), has no attachment, or does not decode."""
        expr, theirs = key.rsplit("/", 1)
        role, topic, msgtype, ours = self.roles[expr + "/*"]
        if theirs != ours:
            raise ValueError(f"topic {topic}: type hash {theirs} is not {msgtype}'s {ours} (another ROS distro's message?)")
        try:
            wire.parse_attachment(attachment)
        except ValueError as exc:
            raise ValueError(f"topic {topic}: {exc}") from None
        try:
            return role, types.from_cdr(payload, msgtype)
        except Exception as exc:  # rosbags raises what the bytes make it (struct, index, unicode errors)
            raise ValueError(f"topic {topic}: does not decode as {msgtype}: {type(exc).__name__}: {exc}") from None
