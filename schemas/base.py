"""Base classes shared by every message: the header, the array field type, the error type."""

from __future__ import annotations

import math
from typing import Any, ClassVar

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, GetCoreSchemaHandler, GetJsonSchemaHandler
from pydantic.json_schema import JsonSchemaValue
from pydantic_core import core_schema


class FusewatchError(Exception):
    """Base of every error fusewatch raises on purpose."""


class SchemaError(FusewatchError):
    """A payload that is not a valid fusewatch message (bad msgpack, unknown schema, bad field)."""


# Only plain numeric kinds may cross the wire: an object dtype would let a payload run pickle.
_ALLOWED_KINDS = frozenset("biufc")


class ArraySpec:
    """Pydantic field type for a numpy array, carried as ``{"dtype", "shape", "data"}``.

    Parameters
    ----------
    dtypes:
        Allowed dtype names (``"uint16"``, ``"float32"``...); empty allows any numeric dtype.
    ndim:
        Allowed numbers of dimensions; empty allows any.

    Decoding uses ``numpy.frombuffer`` on the received bytes, so it makes no copy; the array is
    then read-only. The byte count must match dtype and shape exactly.
    """

    def __init__(self, dtypes: tuple[str, ...] = (), ndim: tuple[int, ...] = ()) -> None:
        self.dtypes = tuple(np.dtype(d) for d in dtypes)
        self.ndim = ndim

    def validate(self, value: Any) -> np.ndarray:
        if isinstance(value, np.ndarray):
            arr = value
        elif isinstance(value, dict):
            arr = _array_from_map(value)
        else:
            raise ValueError(f"expected an array or a map {{dtype, shape, data}}, got {type(value).__name__}")
        if arr.dtype.kind not in _ALLOWED_KINDS:
            raise ValueError(f"dtype {arr.dtype} is not a numeric dtype")
        if self.dtypes and arr.dtype not in self.dtypes:
            want = ", ".join(str(d) for d in self.dtypes)
            raise ValueError(f"dtype {arr.dtype} not allowed here (want {want})")
        if self.ndim and arr.ndim not in self.ndim:
            raise ValueError(f"array has {arr.ndim} dimensions, want {' or '.join(map(str, self.ndim))}")
        return arr

    @staticmethod
    def serialize(arr: np.ndarray) -> dict[str, Any]:
        arr = np.ascontiguousarray(arr)
        # A little-endian dtype string ("<u2") so that any client can decode it unambiguously.
        dtype = arr.dtype.newbyteorder("<") if arr.dtype.byteorder == ">" else arr.dtype
        arr = arr.astype(dtype, copy=False)
        return {"dtype": dtype.str, "shape": list(arr.shape), "data": memoryview(arr.data).cast("B") if arr.size else b""}

    def __get_pydantic_core_schema__(self, source: Any, handler: GetCoreSchemaHandler) -> core_schema.CoreSchema:
        return core_schema.no_info_plain_validator_function(
            self.validate,
            serialization=core_schema.plain_serializer_function_ser_schema(self.serialize),
        )

    def __get_pydantic_json_schema__(
        self, schema: core_schema.CoreSchema, handler: GetJsonSchemaHandler
    ) -> JsonSchemaValue:
        dtype_schema: dict[str, Any] = {"type": "string", "description": "numpy dtype string, e.g. '<u2'"}
        if self.dtypes:
            dtype_schema["enum"] = sorted({d.newbyteorder("<").str if d.itemsize > 1 else d.str for d in self.dtypes})
        return {
            "type": "object",
            "description": "numpy array: raw little-endian bytes in C order",
            "properties": {
                "dtype": dtype_schema,
                "shape": {"type": "array", "items": {"type": "integer", "minimum": 0}},
                "data": {"type": "string", "contentEncoding": "binary", "description": "msgpack bin"},
            },
            "required": ["dtype", "shape", "data"],
        }


def _array_from_map(value: dict[str, Any]) -> np.ndarray:
    try:
        dtype = np.dtype(value["dtype"])
        shape = tuple(int(s) for s in value["shape"])
        data = value["data"]
    except KeyError as exc:
        raise ValueError(f"array map lacks {exc.args[0]!r}") from None
    except (TypeError, ValueError) as exc:
        raise ValueError(f"bad array map: {exc}") from None
    if dtype.kind not in _ALLOWED_KINDS:
        raise ValueError(f"dtype {dtype} is not a numeric dtype")
    if any(s < 0 for s in shape):
        raise ValueError(f"negative dimension in shape {list(shape)}")
    if not isinstance(data, (bytes, bytearray, memoryview)):
        raise ValueError(f"array data must be bytes, got {type(data).__name__}")
    need = math.prod(shape) * dtype.itemsize
    if len(data) != need:
        raise ValueError(f"shape {list(shape)} of {dtype} needs {need} bytes, got {len(data)}")
    return np.frombuffer(data, dtype=dtype).reshape(shape)


class Model(BaseModel):
    """Strict base: an unknown field is an error, so a typo never passes silently."""

    model_config = ConfigDict(extra="forbid", arbitrary_types_allowed=True)


class Header(Model):
    """Envelope header carried by every message.

    ``stamp_ns`` is the capture time of the sensor data the message derives from (ns since the
    epoch, host clock); ``stages`` maps each stage the data passed to the ns time it passed it,
    so any subscriber can measure end-to-end latency.
    """

    robot: str = Field(default="robot1", description="robot name, the second element of every key")
    source: str = Field(default="", description="process that published the message")
    frame_id: str = Field(default="", description="sensor or coordinate frame the data is in")
    seq: int = Field(default=0, ge=0, description="per-publisher sequence number")
    stamp_ns: int = Field(default=0, ge=0, description="capture time, ns since the epoch")
    stages: dict[str, int] = Field(default_factory=dict, description="stage name -> ns time it was passed")


class Message(Model):
    """A message body. ``SCHEMA`` is its wire name and version, e.g. ``"People/1"``."""

    SCHEMA: ClassVar[str] = ""
