"""An emulated SICK LMS200 on a pseudo-terminal: it answers the driver's requests (ACK, then the
reply telegram), switches its baud rate when told, and in continuous mode streams B0 scans of
the ranges ``scan()`` gives, as fast as the line carries them (75 scans/s at most). Faults on
demand: noise bytes between telegrams, a bad CRC, a cut telegram, a NAK, a power cycle, and a
disconnect (``PtyDevice``)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from drivers.pty_device import PtyDevice
from drivers.sick.protocol import (
    ACK,
    BAUD_MODES,
    CMD_MODE,
    CMD_STATUS,
    CMD_VARIANT,
    MODE_CONTINUOUS,
    MODE_ON_REQUEST,
    NAK,
    POWER_ON_BAUD,
    REPLY,
    REPLY_BAD_COMMAND,
    Telegram,
    TelegramReader,
    encode_scan,
    telegram,
)

SCAN_PERIOD_S = 1 / 75


@dataclass
class SickFaults:
    noise: int = 0  # the next N scans are preceded by noise bytes
    bad_crc: int = 0  # the next N scans carry a wrong CRC
    cut: int = 0  # the next N scans are cut in half
    nak: int = 0  # the next N requests are NAKed (the driver must resend)
    sent_scans: list[np.ndarray] = field(default_factory=list)  # what went out whole, in order


class SickEmulator(PtyDevice):
    def __init__(self, path: Path, scan: Callable[[], np.ndarray]) -> None:
        self.scan = scan
        self.faults = SickFaults()
        self.reader = TelegramReader()
        self._power_on()
        super().__init__(path, POWER_ON_BAUD)

    def _power_on(self) -> None:
        self.baud = POWER_ON_BAUD
        self.continuous = False
        self.variant = (180, 50)  # angle °, resolution 1/100 °
        self.next_scan = 0.0

    def power_cycle(self) -> None:
        with self.lock:
            self._power_on()
            self.reader = TelegramReader()

    def received(self, data: bytes) -> None:
        for t in self.reader.feed(data):
            if isinstance(t, Telegram):
                self._answer(t)

    def _reply(self, command: int, data: bytes) -> None:
        self.write(bytes([ACK]) + telegram(command | 0x80, data + b"\x10", address=REPLY))

    def _answer(self, t: Telegram) -> None:
        if self.faults.nak > 0:
            self.faults.nak -= 1
            self.write(bytes([NAK]))
            return
        if t.command == CMD_MODE and t.data:
            mode = t.data[0]
            rates = {v: k for k, v in BAUD_MODES.items()}
            if mode in rates:
                self._reply(CMD_MODE, b"\x00")
                self.baud = rates[mode]  # the reply goes at the old rate; then the new one
            elif mode in (MODE_CONTINUOUS, MODE_ON_REQUEST):
                self._reply(CMD_MODE, b"\x00")
                self.continuous = mode == MODE_CONTINUOUS
            else:
                self._reply(CMD_MODE, b"\x01")
        elif t.command == CMD_VARIANT and len(t.data) >= 4:
            angle, res = int.from_bytes(t.data[:2], "little"), int.from_bytes(t.data[2:4], "little")
            ok = angle in (100, 180) and res in (100, 50, 25) and not (angle == 180 and res == 25)
            if ok:
                self.variant = (angle, res)
            self._reply(CMD_VARIANT, bytes([int(ok)]) + t.data[:4])
        elif t.command == CMD_STATUS:
            self._reply(CMD_STATUS, b"LMS200;30106 " + bytes(20))
        else:
            self.write(bytes([ACK]) + telegram(REPLY_BAD_COMMAND, b"\x10", address=REPLY))

    def tick(self, now: float) -> None:
        if not self.continuous or now < self.next_scan:
            return
        ranges = np.asarray(self.scan(), np.float32)
        msg = telegram(0xB0, encode_scan(ranges), address=REPLY)
        # The line carries 10 bits a byte: at 38400 baud a 0.5° scan takes 190 ms.
        self.next_scan = now + max(SCAN_PERIOD_S, len(msg) * 10 / self.baud)
        f = self.faults
        if f.noise > 0:
            f.noise -= 1
            self.write(bytes([0x55, 0x02, 0x80, 0xFF, 0x13]))
        if f.bad_crc > 0:
            f.bad_crc -= 1
            msg = msg[:-1] + bytes([msg[-1] ^ 0xFF])
        elif f.cut > 0:
            f.cut -= 1
            msg = msg[: len(msg) // 2]
        else:
            f.sent_scans.append(ranges)
        self.write(msg)
