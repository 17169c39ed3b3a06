"""The wire format: a msgpack map {schema, header, body} that any msgpack client can read."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Generic, TypeVar, overload

import msgpack
from pydantic import ValidationError

from schemas.base import Header, Message, SchemaError
from schemas.messages import message_class

M = TypeVar("M", bound=Message)


@dataclass(frozen=True)
class Envelope(Generic[M]):
    schema: str
    header: Header
    body: M


def encode(body: Message, header: Header) -> bytes:
    """Pack a message; arrays become {dtype, shape, data} maps with raw bytes."""
    doc = {"schema": body.SCHEMA, "header": header.model_dump(), "body": body.model_dump()}
    try:
        result: bytes = msgpack.packb(doc, use_bin_type=True)
        return result
    except (OverflowError, TypeError, ValueError) as exc:  # e.g. an integer wider than 64 bits
        raise SchemaError(f"{body.SCHEMA}: cannot encode: {exc}") from None


@overload
def decode(payload: bytes | bytearray | memoryview, expect: type[M]) -> Envelope[M]: ...
@overload
def decode(payload: bytes | bytearray | memoryview, expect: None = None) -> Envelope[Message]: ...
def decode(payload: bytes | bytearray | memoryview, expect: type[Message] | None = None) -> Envelope[Any]:
    """Unpack and validate a payload.

    Raises
    ------
    SchemaError
        with the reason, for anything that is not a valid message (of ``expect``, when given).
    """
    try:
        doc = msgpack.unpackb(payload, raw=False, strict_map_key=True)
    except Exception as exc:  # msgpack raises several unrelated types for bad input
        raise SchemaError(f"not msgpack: {type(exc).__name__}: {exc}") from None
    if not isinstance(doc, dict):
        raise SchemaError(f"payload is a msgpack {type(doc).__name__}, not a map")
    schema = doc.get("schema")
    if not isinstance(schema, str):
        raise SchemaError("payload has no 'schema' string")
    cls = message_class(schema)
    if expect is not None and cls is not expect:
        raise SchemaError(f"schema {schema!r} where {expect.SCHEMA!r} was expected")
    try:
        header = Header.model_validate(doc.get("header", {}))
        body = cls.model_validate(doc.get("body"))
    except ValidationError as exc:
        first = exc.errors()[0]
        where = ".".join(str(p) for p in first["loc"]) or "body"
        raise SchemaError(f"{schema}: {where}: {first['msg']}") from None
    return Envelope(schema, header, body)


def to_jsonable(value: Any) -> Any:
    """A JSON-friendly copy of a dumped message: arrays become {dtype, shape, bytes} summaries."""
    if isinstance(value, dict):
        if set(value) == {"dtype", "shape", "data"} and isinstance(value["data"], (bytes, memoryview)):
            return {"dtype": value["dtype"], "shape": value["shape"], "bytes": len(bytes(value["data"]))}
        return {k: to_jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [to_jsonable(v) for v in value]
    if isinstance(value, (bytes, memoryview)):
        return {"bytes": len(bytes(value))}
    return value
