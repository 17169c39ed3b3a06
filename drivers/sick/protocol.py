"""The SICK LMS200 / LMS291 serial protocol: telegrams, their CRC, the commands fusewatch sends,
and the B0 scan reply (../shared/HARDWARE.md; checked against ros-drivers/sicktoolbox
c++/drivers/lms2xx and roboticslibrary/rl src/rl/hal/SickLms200.cpp)."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

STX = 0x02
ACK = 0x06
NAK = 0x15
HOST = 0x00  # address of telegrams to the scanner
REPLY = 0x80  # address bit of telegrams from it; a reply's command is the request's + 0x80
MAX_DATA = 812  # the longest telegram body (a 0.25° scan and status) the scanner sends

CMD_MODE = 0x20
CMD_STATUS = 0x31
CMD_VARIANT = 0x3B
CMD_READ_CONFIG = 0x74
REPLY_MODE = 0xA0
REPLY_SCAN = 0xB0
REPLY_VARIANT = 0xBB
REPLY_BAD_COMMAND = 0x92

MODE_CONTINUOUS = 0x24
MODE_ON_REQUEST = 0x25
BAUD_MODES = {9600: 0x42, 19200: 0x41, 38400: 0x40, 500000: 0x48}
POWER_ON_BAUD = 9600

VALUE_MASK = 0x1FFF  # 13-bit values: the top three bits are field flags
SPECIAL_MIN = 0x1FF7  # in the 8 m (mm) mode, values from here up are codes, not ranges
UNIT_M = {0: 0.01, 1: 0.001}  # scan header bits 14-15: 0 = cm, 1 = mm


def crc16(data: bytes) -> int:
    """The LMS2xx telegram CRC over STX .. the last data byte."""
    crc, prev = 0, 0
    for b in data:
        crc = (((crc & 0x7FFF) << 1) ^ 0x8005) if crc & 0x8000 else (crc << 1)
        crc = (crc ^ (b | (prev << 8))) & 0xFFFF
        prev = b
    return crc


def telegram(command: int, data: bytes = b"", address: int = HOST) -> bytes:
    body = bytes([command]) + data
    head = bytes([STX, address]) + len(body).to_bytes(2, "little") + body
    return head + crc16(head).to_bytes(2, "little")


@dataclass(frozen=True)
class Telegram:
    address: int
    command: int
    data: bytes  # after the command byte (status byte included, for replies)


class TelegramReader:
    """Splits a byte stream into telegrams, ACK and NAK bytes. Bytes that are none of them
    (noise, a cut telegram) are skipped and counted; a telegram whose CRC fails is counted and
    dropped, and the search goes on one byte after its STX."""

    def __init__(self) -> None:
        self.buf = bytearray()
        self.skipped = 0
        self.bad_crc = 0
        self.telegrams = 0

    def feed(self, chunk: bytes) -> Iterator[Telegram | int]:
        """Telegrams, and ACK / NAK as ints, in the order they came."""
        self.buf += chunk
        while self.buf:
            b = self.buf[0]
            if b in (ACK, NAK):
                del self.buf[0]
                yield b
                continue
            if b != STX or (len(self.buf) > 1 and self.buf[1] not in (HOST, REPLY)):
                del self.buf[0]
                self.skipped += 1
                continue
            if len(self.buf) < 4:
                return
            length = int.from_bytes(self.buf[2:4], "little")
            if length == 0 or length > MAX_DATA:
                del self.buf[0]
                self.skipped += 1
                continue
            end = 4 + length + 2
            if len(self.buf) < end:
                return
            frame = bytes(self.buf[:end])
            if crc16(frame[:-2]) != int.from_bytes(frame[-2:], "little"):
                del self.buf[0]
                self.bad_crc += 1
                continue
            del self.buf[:end]
            self.telegrams += 1
            yield Telegram(frame[1], frame[4], frame[5:-2])


@dataclass(frozen=True)
class Scan:
    ranges_m: np.ndarray  # float32, NaN for the special codes (invalid, dazzle, overflow, ...)
    special: int  # how many values were codes


def parse_scan(data: bytes) -> Scan:
    """The data of a B0 reply: header (count, unit), count values, status."""
    if len(data) < 2:
        raise ValueError("B0 reply without a header")
    header = int.from_bytes(data[:2], "little")
    count, unit = header & 0x3FF, (header >> 14) & 0x3
    if 2 + 2 * count > len(data):
        raise ValueError(f"B0 reply says {count} values, holds {(len(data) - 2) // 2}")
    if unit not in UNIT_M:
        raise ValueError(f"B0 reply in unknown unit {unit}")
    raw = np.frombuffer(data, "<u2", count, 2) & VALUE_MASK
    special = raw >= SPECIAL_MIN if unit == 1 else raw == VALUE_MASK
    ranges = np.where(special, np.nan, raw.astype(np.float32) * np.float32(UNIT_M[unit])).astype(np.float32)
    return Scan(ranges, int(special.sum()))


def encode_scan(ranges_m: np.ndarray, unit: int = 1) -> bytes:
    """A B0 reply's data for RANGES (what the scanner sends; used by the emulator). NaN, inf and
    ranges beyond 8.18 m (mm) become 'beyond maximum range' / 'invalid'."""
    step = UNIT_M[unit]
    values = np.round(np.nan_to_num(ranges_m, nan=-1.0, posinf=-1.0) / step)
    limit = SPECIAL_MIN if unit == 1 else VALUE_MASK
    code = 0x1FF7 if unit == 1 else VALUE_MASK
    raw = np.where((values < 0) | (values >= limit), code, values).astype("<u2")
    header = (len(raw) & 0x3FF) | (unit << 14)
    return header.to_bytes(2, "little") + raw.tobytes() + b"\x10"  # status byte
