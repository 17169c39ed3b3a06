"""A TI mmWave sensor emulated on two pseudo-terminals, its CLI and data UARTs (for the tests
and demos, as the SICK and RPLIDAR emulators are): the CLI answers each line of the chirp
configuration as the out-of-box demo does ("Done" and its prompt), and once ``sensorStart``
has come (and ``release()``, if it was made with ``hold``) the data UART sends the frames it was
given (drivers/radar/ti_protocol.build_frame), one each frame period, at the sensor's rate."""

from __future__ import annotations

import threading
from collections.abc import Iterator
from pathlib import Path

from drivers.pty_device import PtyDevice

PROMPT = b"mmwDemo:/>"


class TiCli(PtyDevice):
    def __init__(self, path: Path, baud: int) -> None:
        self.commands: list[str] = []
        self.buffer = b""
        super().__init__(path, baud)

    @property
    def started(self) -> bool:
        with self.lock:
            return "sensorStart" in self.commands and self.commands[-1] != "sensorStop"

    def received(self, data: bytes) -> None:
        self.buffer += data
        while b"\n" in self.buffer:
            line, self.buffer = self.buffer.split(b"\n", 1)
            text = line.decode(errors="replace").strip()
            self.commands.append(text)
            self.write(line + b"\r\nDone\r\n" + PROMPT)


class TiData(PtyDevice):
    def __init__(self, path: Path, baud: int, cli: TiCli, frames: Iterator[bytes], period_s: float) -> None:
        self.cli, self.frames, self.period_s = cli, frames, period_s
        self.go = threading.Event()  # frames flow once this is set too (the emulator's hold)
        self.next_due = 0.0
        self.sent = 0
        self.done = False
        super().__init__(path, baud)

    def tick(self, now: float) -> None:
        if self.done or not self.cli.started or not self.go.is_set() or now < self.next_due:
            return
        frame = next(self.frames, None)
        if frame is None:
            self.done = True
            return
        self.write(frame)
        self.sent += 1
        self.next_due = max(self.next_due + self.period_s, now - self.period_s)  # behind: catch up, not burst


class TiMmwaveEmulator:
    """The sensor on CLI_PATH and DATA_PATH (symlinks to the two ptys), sending FRAMES."""

    def __init__(self, cli_path: Path, data_path: Path, frames: Iterator[bytes], period_s: float,
                 cli_baud: int = 115200, data_baud: int = 921600, hold: bool = False) -> None:
        self.cli = TiCli(cli_path, cli_baud)
        self.data = TiData(data_path, data_baud, self.cli, frames, period_s)
        if not hold:
            self.release()

    def release(self) -> None:
        """Let the frames flow (with ``hold``, they wait for this as well as for sensorStart)."""
        self.data.go.set()

    def close(self) -> None:
        self.data.close()
        self.cli.close()
