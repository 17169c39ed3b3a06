"""An emulated RPLIDAR A1 on a pseudo-terminal: it answers GET_HEALTH and GET_INFO, starts
streaming scan nodes on SCAN (one revolution of ``revolution()`` every 1/``rate_hz`` s, paced
by the line), and stops on STOP. Faults on demand: a corrupt scan descriptor (the known trouble
after an unclean stop), noise bytes in the stream, a disconnect (``PtyDevice``)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from drivers.pty_device import PtyDevice
from drivers.rplidar.protocol import (
    GET_HEALTH,
    GET_INFO,
    RESET,
    SCAN,
    SCAN_DESCRIPTOR,
    SET_MOTOR_PWM,
    STOP,
    SYNC,
    TYPE_HEALTH,
    TYPE_INFO,
    descriptor,
    encode_nodes,
)

Revolution = tuple[np.ndarray, np.ndarray]  # angles ° clockwise, distances m


@dataclass
class RplidarFaults:
    bad_descriptor: int = 0
    noise: int = 0  # the next N revolutions are preceded by noise bytes
    sent: list[Revolution] = field(default_factory=list)


class RplidarEmulator(PtyDevice):
    def __init__(self, path: Path, revolution: Callable[[], Revolution], rate_hz: float = 5.5, baud: int = 115200) -> None:
        self.revolution, self.rate_hz = revolution, rate_hz
        self.faults = RplidarFaults()
        self.scanning = False
        self.pending = b""
        self.next_rev = 0.0
        self.inbuf = bytearray()
        self.pwm = 0
        super().__init__(path, baud)

    def received(self, data: bytes) -> None:
        self.inbuf += data
        while len(self.inbuf) >= 2:
            if self.inbuf[0] != SYNC:
                del self.inbuf[0]
                continue
            cmd = self.inbuf[1]
            if cmd & 0x80 or cmd == SET_MOTOR_PWM:  # requests with a payload: size, payload, checksum
                if len(self.inbuf) < 3 or len(self.inbuf) < 4 + self.inbuf[2]:
                    return
                size = self.inbuf[2]
                payload = bytes(self.inbuf[3:3 + size])
                del self.inbuf[: 4 + size]
                if cmd == SET_MOTOR_PWM:
                    self.pwm = int.from_bytes(payload, "little")
                continue
            del self.inbuf[:2]
            self._command(cmd)

    def _command(self, cmd: int) -> None:
        if cmd in (STOP, RESET):
            self.scanning, self.pending = False, b""
        elif cmd == GET_HEALTH:
            self.write(descriptor(3, 0, TYPE_HEALTH) + b"\x00\x00\x00")
        elif cmd == GET_INFO:
            self.write(descriptor(20, 0, TYPE_INFO) + bytes([0x18, 29, 1, 7]) + bytes(range(16)))
        elif cmd == SCAN:
            if self.faults.bad_descriptor > 0:
                self.faults.bad_descriptor -= 1
                self.write(SCAN_DESCRIPTOR[:3] + b"\x7f\x13")  # cut and wrong: the lidar's state is unknown
                self.scanning = True  # and it streams anyway
            else:
                self.write(SCAN_DESCRIPTOR)
                self.scanning = True
            self.next_rev = 0.0

    def tick(self, now: float) -> None:
        if not self.scanning:
            return
        if not self.pending and now >= self.next_rev:
            angles, dists = self.revolution()
            self.pending = encode_nodes(angles, dists)
            if self.faults.noise > 0:
                self.faults.noise -= 1
                self.pending = bytes([0x00, 0x13, 0x77]) + self.pending
            else:
                self.faults.sent.append((angles, dists))
            self.next_rev = now + 1.0 / self.rate_hz
        if self.pending:  # as fast as the line carries it (10 bits a byte)
            n = max(NODE_CHUNK, int(self.baud / 10 * self.tick_s))
            chunk, self.pending = self.pending[:n], self.pending[n:]
            self.write(chunk)


NODE_CHUNK = 5
