"""A serial device emulated on a pseudo-terminal, for the serial drivers' tests and demos.

The emulator holds the master side; the driver opens ``path`` (a symlink to the slave, so that
a reconnect can bring the device back at the same path, as udev's by-id links do) with pyserial
like a real port. The emulator sees the baud rate the driver set on its side: bytes sent at
another rate than the device's own arrive as noise, as on a real line. ``disconnect()`` closes
the pty (the driver's reads fail as on an unplugged USB adapter); ``reconnect()`` makes a new one.
"""

from __future__ import annotations

import os
import select
import termios
import threading
import time
import tty
from pathlib import Path

BAUD_CONSTANTS = {getattr(termios, f"B{b}"): b for b in (9600, 19200, 38400, 57600, 115200, 230400, 460800, 500000, 921600)
                  if hasattr(termios, f"B{b}")}


class PtyDevice:
    """Base of an emulated serial device: subclasses override ``received`` and ``tick``."""

    tick_s = 0.005

    def __init__(self, path: Path, baud: int) -> None:
        self.path, self.baud = path, baud
        self.lock = threading.RLock()
        self.noise_in = 0  # bytes that arrived at the wrong baud rate
        self.stop = threading.Event()
        self._open_pty()
        self.thread = threading.Thread(target=self._loop, daemon=True, name=type(self).__name__)
        self.thread.start()

    def _open_pty(self) -> None:
        self.master, self.slave = os.openpty()
        os.set_blocking(self.master, False)  # a driver that does not read must not wedge the device
        tty.setraw(self.slave)  # no echo, no line discipline until the driver sets its own
        tmp = self.path.with_suffix(".new")
        tmp.unlink(missing_ok=True)
        tmp.symlink_to(os.ttyname(self.slave))
        tmp.replace(self.path)
        self.connected = True

    def host_baud(self) -> int:
        """The rate the driver's side of the line is set to."""
        try:
            return BAUD_CONSTANTS.get(termios.tcgetattr(self.slave)[5], 0)
        except (termios.error, OSError):
            return 0

    def write(self, data: bytes) -> None:
        """Send to the driver; at a rate it is not set to, it gets noise of the same length."""
        if not self.connected:
            return
        if self.host_baud() != self.baud:
            data = bytes((b * 37 + 11) & 0xFF for b in data)
        deadline = time.monotonic() + 0.2
        while data and time.monotonic() < deadline:
            try:
                data = data[os.write(self.master, data):]
            except BlockingIOError:
                time.sleep(0.002)  # the driver is behind: the line waits, as a UART's FIFO does
            except OSError:
                return

    def received(self, data: bytes) -> None:
        """Bytes from the driver, at the right rate."""

    def tick(self, now: float) -> None:
        """Called every ``tick_s``: stream what the device streams."""

    def disconnect(self) -> None:
        with self.lock:
            self.connected = False
            os.close(self.master)
            os.close(self.slave)

    def reconnect(self) -> None:
        with self.lock:
            self._open_pty()

    def close(self) -> None:
        self.stop.set()
        self.thread.join(2)
        with self.lock:
            if self.connected:
                self.disconnect()
        self.path.unlink(missing_ok=True)

    def _loop(self) -> None:
        while not self.stop.is_set():
            with self.lock:
                connected, master = self.connected, self.master
            if not connected:
                time.sleep(self.tick_s)
                continue
            try:
                ready, _, _ = select.select([master], [], [], self.tick_s)
                data = os.read(master, 4096) if ready else b""
            except OSError:
                data = b""
            with self.lock:
                if not self.connected:
                    continue
                if data:
                    if self.host_baud() == self.baud:
                        self.received(data)
                    else:
                        self.noise_in += len(data)
                self.tick(time.monotonic())
