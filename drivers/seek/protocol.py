"""The Seek Thermal Compact and Compact Pro USB protocol: ids, vendor requests, the initialisation
sequences, frame sizes and the frame-type word (../shared/HARDWARE.md; checked against
maartenvds/libseek-thermal src/SeekThermal.cpp, SeekThermalPro.cpp, SeekCam.cpp)."""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

VENDOR_ID = 0x289D
INTERFACE = 0
BULK_IN = 0x81
REQUEST_OUT = 0x41  # vendor request to the interface, host to device
REQUEST_IN = 0xC1  # the same, device to host
FLAT_FIELD_OFFSET = 0x4000  # image + offset - shutter: the corrected counts sit around this value


class Request(IntEnum):
    READ_CHIP_ID = 0x36
    SET_OPERATION_MODE = 0x3C
    GET_OPERATION_MODE = 0x3D
    SET_IMAGE_PROCESSING_MODE = 0x3E
    GET_FIRMWARE_INFO = 0x4E
    START_GET_IMAGE_TRANSFER = 0x53
    TARGET_PLATFORM = 0x54
    SET_FIRMWARE_INFO_FEATURES = 0x55
    SET_FACTORY_SETTINGS_FEATURES = 0x56
    GET_FACTORY_SETTINGS = 0x58


class FrameType(IntEnum):
    SHUTTER = 1  # the closed shutter: the flat field
    IMAGE = 3
    FIRST = 4  # the first frame after initialisation: the dead-pixel map comes from it
    OTHER = 6  # pre-calibration frames


# One initialisation step: (request, data sent) for OUT, (request, length read) for IN.
Out = tuple[Request, bytes]
In = tuple[Request, int]
InitStep = Out | In


@dataclass(frozen=True)
class Model:
    """One camera model: its raw frame, the active area in it, and how a frame is fetched."""

    name: str
    product_id: int
    raw_width: int
    raw_height: int
    active: tuple[int, int, int, int]  # x, y, w, h of the image in the raw frame
    chunk_bytes: int  # each bulk read asks for this much
    type_word: int  # index of the frame-type word in the raw frame
    counter_word: int
    init: tuple[InitStep, ...]

    @property
    def words(self) -> int:
        return self.raw_width * self.raw_height

    @property
    def frame_bytes(self) -> int:
        return 2 * self.words

    @property
    def size(self) -> tuple[int, int]:
        """(width, height) of the published image."""
        return self.active[2], self.active[3]


def _factory_reads_pro() -> tuple[InitStep, ...]:
    steps: list[InitStep] = []
    for addr in range(0, 2560, 32):
        steps += [(Request.SET_FACTORY_SETTINGS_FEATURES, b"\x20\x00" + addr.to_bytes(2, "little") + b"\x00\x00"),
                  (Request.GET_FACTORY_SETTINGS, 64)]
    return tuple(steps)


_COMMON_START: tuple[InitStep, ...] = (
    (Request.SET_OPERATION_MODE, b"\x00\x00"),
    (Request.GET_FIRMWARE_INFO, 4),
    (Request.READ_CHIP_ID, 12),
)

COMPACT = Model(
    name="compact", product_id=0x0010, raw_width=208, raw_height=156, active=(0, 1, 207, 154),
    chunk_bytes=16224, type_word=10, counter_word=40,
    init=_COMMON_START + (
        (Request.SET_FACTORY_SETTINGS_FEATURES, bytes.fromhex("200030000000")), (Request.GET_FACTORY_SETTINGS, 64),
        (Request.SET_FACTORY_SETTINGS_FEATURES, bytes.fromhex("200050000000")), (Request.GET_FACTORY_SETTINGS, 64),
        (Request.SET_FACTORY_SETTINGS_FEATURES, bytes.fromhex("0C0070000000")), (Request.GET_FACTORY_SETTINGS, 24),
        (Request.SET_FACTORY_SETTINGS_FEATURES, bytes.fromhex("060008000000")), (Request.GET_FACTORY_SETTINGS, 12),
        (Request.SET_IMAGE_PROCESSING_MODE, b"\x08\x00"), (Request.GET_OPERATION_MODE, 2),
        (Request.SET_IMAGE_PROCESSING_MODE, b"\x08\x00"), (Request.SET_OPERATION_MODE, b"\x01\x00"),
        (Request.GET_OPERATION_MODE, 2),
    ),
)

COMPACT_PRO = Model(
    name="compact_pro", product_id=0x0011, raw_width=342, raw_height=260, active=(1, 4, 320, 240),
    chunk_bytes=13680, type_word=2, counter_word=1,
    init=_COMMON_START + (
        (Request.SET_FACTORY_SETTINGS_FEATURES, bytes.fromhex("060008000000")), (Request.GET_FACTORY_SETTINGS, 12),
        (Request.SET_FIRMWARE_INFO_FEATURES, b"\x17\x00"), (Request.GET_FIRMWARE_INFO, 64),
        (Request.SET_FACTORY_SETTINGS_FEATURES, bytes.fromhex("010000060000")), (Request.GET_FACTORY_SETTINGS, 2),
        (Request.SET_FACTORY_SETTINGS_FEATURES, bytes.fromhex("010001060000")), (Request.GET_FACTORY_SETTINGS, 2),
    ) + _factory_reads_pro() + (
        (Request.SET_FIRMWARE_INFO_FEATURES, b"\x15\x00"), (Request.GET_FIRMWARE_INFO, 64),
        (Request.SET_IMAGE_PROCESSING_MODE, b"\x08\x00"), (Request.SET_OPERATION_MODE, b"\x01\x00"),
    ),
)

MODELS = {m.name: m for m in (COMPACT, COMPACT_PRO)}
BY_PRODUCT = {m.product_id: m for m in MODELS.values()}
TARGET_PLATFORM = (Request.TARGET_PLATFORM, b"\x01")
STOP = (Request.SET_OPERATION_MODE, b"\x00\x00")  # sent three times on close (and before a retried init)


def frame_request(model: Model) -> bytes:
    """The data of START_GET_IMAGE_TRANSFER: the frame's word count, u32 little-endian."""
    return model.words.to_bytes(4, "little")
