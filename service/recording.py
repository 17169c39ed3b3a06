"""MCAP recordings of fusewatch traffic: one channel per key, msgpack messages, JSON Schema schemas.

Recordings are written without chunking and flushed after every message, so a recorder that is
killed leaves a file that replays up to its last whole message (the reader stops at the cut).
``--compress`` writes zstd chunks instead: smaller, but a kill loses the open chunk.
"""

from __future__ import annotations

import json
import logging
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import IO

from mcap.exceptions import McapError
from mcap.records import Channel, Message, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer

from schemas import MESSAGES

logger = logging.getLogger(__name__)

PROFILE = "fusewatch"
ENCODING = "msgpack"


class Recorder:
    def __init__(self, path: Path, compress: bool = False) -> None:
        self.path = path
        self._f: IO[bytes] = open(path, "wb")
        self._writer = Writer(self._f, use_chunking=compress,
                              compression=CompressionType.ZSTD if compress else CompressionType.NONE)
        self._writer.start(profile=PROFILE, library="fusewatch")
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self.count = 0
        self.bytes = 0
        self.compress = compress

    def _schema_id(self, schema: str) -> int:
        if schema not in self._schemas:
            cls = MESSAGES.get(schema)
            data = json.dumps(cls.model_json_schema()).encode() if cls else b"{}"
            self._schemas[schema] = self._writer.register_schema(schema, "jsonschema", data)
        return self._schemas[schema]

    def add(self, key: str, schema: str, payload: bytes, log_time_ns: int, publish_time_ns: int) -> None:
        if key not in self._channels:
            self._channels[key] = self._writer.register_channel(key, ENCODING, self._schema_id(schema), {"schema": schema})
        self._writer.add_message(self._channels[key], log_time=log_time_ns, data=payload,
                                 publish_time=publish_time_ns, sequence=self.count)
        self.count += 1
        self.bytes += len(payload)
        if not self.compress:
            self._f.flush()

    def close(self) -> None:
        self._writer.finish()  # type: ignore[no-untyped-call]  # mcap's writer is unannotated
        self._f.close()


class RotatingRecorder:
    """Recordings cut into files of at most ``max_bytes`` or ``max_age_s`` each (0: no limit),
    named ``<stem>-0001.mcap``, ``<stem>-0002.mcap``...; each file is closed whole (with its
    footer and index) before the next begins, and only the newest ``keep`` are kept (0: all)."""

    def __init__(self, path: Path, max_bytes: int = 0, max_age_s: float = 0.0, keep: int = 0,
                 compress: bool = False, clock: Callable[[], float] = time.monotonic) -> None:
        self.base, self.max_bytes, self.max_age_s, self.keep = path, max_bytes, max_age_s, keep
        self.compress, self.clock = compress, clock
        self.files: list[Path] = []
        self.count = self.bytes = 0
        self._open_next()

    def _open_next(self) -> None:
        path = self.base.with_name(f"{self.base.stem}-{len(self.files) + 1:04d}{self.base.suffix or '.mcap'}")
        self.current = Recorder(path, compress=self.compress)
        self.opened = self.clock()
        self.files.append(path)
        while self.keep and len([f for f in self.files if f.exists()]) > self.keep:
            oldest = next(f for f in self.files if f.exists())
            oldest.unlink()
            logger.info("removed %s (keeping the newest %d)", oldest, self.keep)

    def add(self, key: str, schema: str, payload: bytes, log_time_ns: int, publish_time_ns: int) -> None:
        full = self.max_bytes and self.current.bytes + len(payload) > self.max_bytes and self.current.count
        old = self.max_age_s and self.clock() - self.opened >= self.max_age_s
        if full or old:
            self.current.close()
            self._open_next()
        self.current.add(key, schema, payload, log_time_ns, publish_time_ns)
        self.count += 1
        self.bytes += len(payload)

    def close(self) -> None:
        self.current.close()


def recover(src: Path, dst: Path) -> int:
    """Rewrite a recording whole: every whole message of ``src`` (one cut by a kill ends where it was
    cut) into ``dst`` with its footer and index, which seeking readers (mcap's, Foxglove) need."""
    tmp = dst.with_name(dst.name + ".tmp")
    rec = Recorder(tmp)
    try:
        for r in read_recording(src):
            rec.add(r.key, r.schema, r.payload, r.log_time_ns, r.publish_time_ns)
    finally:
        rec.close()
    tmp.replace(dst)
    return rec.count


@dataclass
class Recorded:
    key: str
    schema: str
    payload: bytes
    log_time_ns: int
    publish_time_ns: int


def read_recording(path: Path) -> Iterator[Recorded]:
    """Every whole message of a recording, in file order; a cut-off file ends where it was cut."""
    channels: dict[int, Channel] = {}
    schemas: dict[int, Schema] = {}
    with open(path, "rb") as f:
        reader = StreamReader(f, skip_magic=False)
        try:
            for record in reader.records:
                if isinstance(record, Schema):
                    schemas[record.id] = record
                elif isinstance(record, Channel):
                    channels[record.id] = record
                elif isinstance(record, Message):
                    ch = channels.get(record.channel_id)
                    if ch is None:
                        continue
                    schema = schemas[ch.schema_id].name if ch.schema_id in schemas else ch.metadata.get("schema", "")
                    yield Recorded(ch.topic, schema, bytes(record.data), record.log_time, record.publish_time)
        except (McapError, EOFError, ValueError, struct_error()) as exc:
            logger.warning("%s ends early (%s): replaying what came before", path, type(exc).__name__)


def struct_error() -> type[Exception]:
    import struct

    return struct.error
