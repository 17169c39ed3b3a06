"""The facts the Lepton driver relies on (docs/HARDWARE.md, "FLIR Lepton on PureThermal", with
where each was read): the board's USB ids, its Y16 stream, and the Lepton SDK commands its
firmware exposes as UVC extension-unit controls."""

from __future__ import annotations

import struct
from dataclasses import dataclass
from enum import IntEnum

VENDOR_ID, PRODUCT_ID = 0x1E4E, 0x0100  # GroupGets PureThermal 1 / 2 / 3 / Mini
FORMAT = "Y16 "  # V4L2_PIX_FMT_Y16: one little-endian uint16 a pixel
RATE_HZ = 8.7  # the export-free Lepton's frame rate


@dataclass(frozen=True)
class Model:
    name: str
    size: tuple[int, int]  # (w, h)


MODELS = {m.name: m for m in (Model("3.5", (160, 120)), Model("2.5", (80, 60)))}

# The firmware maps each Lepton SDK module to an extension unit, and a command to a control:
# selector = (command id & 0xff) / 4 + 1; attributes are the SDK's little-endian words.
MODULE_UNITS = {0x0100: 3, 0x0800: 4, 0x0E00: 5, 0x0200: 6, 0x0300: 7}  # AGC, OEM, RAD, SYS, VID


@dataclass(frozen=True)
class Command:
    command_id: int
    words: int  # the attribute's size in 16-bit words

    @property
    def unit(self) -> int:
        return MODULE_UNITS[self.command_id & 0x3F00]

    @property
    def selector(self) -> int:
        return ((self.command_id & 0x00FF) >> 2) + 1

    @property
    def size(self) -> int:
        return 2 * self.words


SYS_FFC_STATUS = Command(0x0244, 2)  # LEP_CID_SYS_FFC_STATUS: an int32 LEP_SYS_STATUS_E
RAD_TLINEAR_ENABLE = Command(0x0EC0, 2)  # LEP_CID_RAD_TLINEAR_ENABLE_STATE: 0 off, 1 on
RAD_TLINEAR_RESOLUTION = Command(0x0EC4, 2)  # LEP_CID_RAD_TLINEAR_RESOLUTION: 0 = 0.1 K, 1 = 0.01 K a count

KELVIN_PER_COUNT = {0: 0.1, 1: 0.01}


class FfcStatus(IntEnum):
    WRITE_ERROR = -2
    ERROR = -1
    READY = 0
    BUSY = 1  # the shutter is closed: frames are frozen until it opens
    COLLECTING = 2  # LEP_SYS_FRAME_AVERAGE_COLLECTING_FRAMES: the FFC is averaging frames


def pack(value: int) -> bytes:
    return struct.pack("<i", value)


def unpack(data: bytes) -> int:
    return int(struct.unpack("<i", data)[0])
