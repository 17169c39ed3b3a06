"""rmw_zenoh's wire format, in one place: the data key of a topic, the liveliness tokens that make
the ROS graph, the QoS string in them, the publisher's GID and the 33-byte attachment every
sample carries. The facts and where they were read are in docs/ROS2.md."""

from __future__ import annotations

import struct
from dataclasses import dataclass
from typing import Literal

import xxhash

ADMIN = "@ros2_lv"
NODE, PUBLISHER, SUBSCRIPTION = "NN", "MP", "MS"
ATTACHMENT = struct.Struct("<qqB16s")  # sequence, source time (ns since the epoch), GID length (16), GID
GID_LEN = 16
UNSET = "%"  # an unset enclave or namespace: a chunk of a token is never empty

RELIABILITY = {"reliable": 1, "best_effort": 2}
DURABILITY_VOLATILE = 2  # transient local needs zenoh-ext's advanced publisher: not offered
HISTORY_KEEP_LAST = 1


def dds_type_name(msgtype: str) -> str:
    """``vision_msgs/msg/Detection3DArray`` -> ``vision_msgs::msg::dds_::Detection3DArray_``."""
    package, kind, name = msgtype.split("/")
    return f"{package}::{kind}::dds_::{name}_"


def topic_key(domain_id: int, topic: str, msgtype: str, type_hash: str) -> str:
    """The key a topic's samples travel on: ``<domain>/<topic>/<DDS type>/<hash>`` (inner slashes stay)."""
    return f"{domain_id}/{topic.strip('/')}/{dds_type_name(msgtype)}/{type_hash}"


def mangle(name: str) -> str:
    """A name as one chunk of a token: every ``/`` becomes ``%``; empty is unset (``%``)."""
    return name.replace("/", "%") or UNSET


def qualified(namespace: str, name: str) -> str:
    """A topic name resolved as ROS resolves a relative one: ``people`` in ``/robot1`` is
    ``/robot1/people``; an absolute name (``/tf_static``) stays."""
    if name.startswith("/"):
        return name
    return f"{namespace.rstrip('/')}/{name}"


@dataclass(frozen=True)
class Qos:
    """A topic's quality of service, as rmw_zenoh writes it in a token. Every field is written
    out, not left to a version's defaults (which changed across releases)."""

    reliability: Literal["reliable", "best_effort"] = "reliable"
    depth: int = 10

    def token(self) -> str:
        # rel:dur:hist,depth:deadline s,ns:lifespan s,ns:liveliness,lease s,ns (empty: infinite)
        return f"{RELIABILITY[self.reliability]}:{DURABILITY_VOLATILE}:{HISTORY_KEEP_LAST},{self.depth}:,:,:,,"


@dataclass(frozen=True)
class Node:
    """A ROS node this process declares: its name, namespace and domain, and the session's id."""

    domain_id: int
    zid: str
    node_id: int
    namespace: str
    name: str

    def _prefix(self, entity_id: int, kind: str) -> str:
        return (f"{ADMIN}/{self.domain_id}/{self.zid}/{self.node_id}/{entity_id}/{kind}/{UNSET}/"
                f"{mangle(self.namespace.rstrip('/'))}/{mangle(self.name)}")

    def token(self) -> str:
        return self._prefix(self.node_id, NODE)


@dataclass(frozen=True)
class Endpoint:
    """A publisher or subscription of a node: its topic (fully qualified), type and QoS."""

    node: Node
    entity_id: int
    kind: Literal["MP", "MS"]
    topic: str
    msgtype: str
    type_hash: str
    qos: Qos

    @property
    def key(self) -> str:
        return topic_key(self.node.domain_id, self.topic, self.msgtype, self.type_hash)

    def token(self) -> str:
        return (f"{self.node._prefix(self.entity_id, self.kind)}/{mangle(self.topic)}/{dds_type_name(self.msgtype)}/"
                f"{self.type_hash}/{self.qos.token()}")

    @property
    def gid(self) -> bytes:
        """XXH3-128 of the token, its low 64 bits first, each half little-endian."""
        return gid_of(self.token())


def gid_of(token: str) -> bytes:
    return xxhash.xxh3_128_intdigest(token.encode()).to_bytes(GID_LEN, "little")


def attachment(sequence: int, source_ns: int, gid: bytes) -> bytes:
    """The 33 bytes every sample carries: sequence (1 for the first), source time, the GID."""
    return ATTACHMENT.pack(sequence, source_ns, GID_LEN, gid)


@dataclass(frozen=True)
class Attachment:
    sequence: int
    source_ns: int
    gid: bytes


def parse_attachment(raw: bytes | None) -> Attachment:
    """An attachment read back; ValueError when it is missing or not rmw_zenoh's layout."""
    if raw is None:
        raise ValueError("no attachment (rmw_zenoh's publishers send one with every sample)")
    if len(raw) != ATTACHMENT.size:
        raise ValueError(f"attachment of {len(raw)} bytes, not {ATTACHMENT.size}")
    seq, ts, n, gid = ATTACHMENT.unpack(raw)
    if n != GID_LEN:
        raise ValueError(f"attachment's GID length is {n}, not {GID_LEN}")
    return Attachment(seq, ts, gid)


@dataclass(frozen=True)
class ParsedToken:
    """A liveliness token read back by the rules rmw_zenoh's parser applies."""

    domain_id: int
    zid: str
    node_id: int
    entity_id: int
    kind: str
    namespace: str
    node: str
    topic: str = ""
    dds_type: str = ""
    type_hash: str = ""
    qos: str = ""


def parse_token(token: str) -> ParsedToken:
    """ValueError when rmw_zenoh would reject the token: too few chunks, an empty one, a bad id."""
    parts = token.split("/")
    if parts[0] != ADMIN:
        raise ValueError(f"not under {ADMIN}: {token}")
    if any(p == "" for p in parts):
        raise ValueError(f"an empty chunk: {token}")
    if len(parts) < 9:
        raise ValueError(f"a node token needs 9 chunks, this has {len(parts)}: {token}")
    kind = parts[5]
    if kind != NODE and len(parts) < 13:
        raise ValueError(f"an endpoint token needs 13 chunks, this has {len(parts)}: {token}")
    got = ParsedToken(int(parts[1]), parts[2], int(parts[3]), int(parts[4]), kind, _unmangle(parts[7]),
                      _unmangle(parts[8]))
    if kind == NODE:
        return got
    return ParsedToken(got.domain_id, got.zid, got.node_id, got.entity_id, kind, got.namespace, got.node,
                       _unmangle(parts[9]), parts[10], parts[11], "/".join(parts[12:]))


def _unmangle(chunk: str) -> str:
    return chunk.replace("%", "/")
