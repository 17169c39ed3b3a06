"""TI mmWave sensor (IWR1443, IWR6843 and kin) over pyserial: configure, read, publish RadarPoints."""

from __future__ import annotations

import logging
import time
from pathlib import Path
from typing import TYPE_CHECKING, ClassVar, Literal

import numpy as np
import serial
from pydantic import Field

from drivers.device import DeviceFault, DeviceLink
from drivers.radar.ti_protocol import FrameParser
from drivers.serial_port import close_port, open_port, read_port
from schemas import Message, RadarPoints
from service.config.kinds import SensorSpec, UsbIds, absent_device, device_problem, driver, missing_file
from service.errors import DriverError
from service.runtime import Context, Emit, Step

if TYPE_CHECKING:
    from service.config.models import FusewatchConfig

logger = logging.getLogger(__name__)

NO_FRAMES_AFTER_S = 1.0  # no frame for this long: the sensor is degraded


@driver(sensor="radar")
class TIMmWave(SensorSpec):
    """A TI mmWave sensor (IWR1443, IWR6843 ...) over its two serial ports."""

    serial_ids: ClassVar[UsbIds] = {(0x0451, 0xBEF3): {}, (0x10C4, 0xEA70): {}}  # XDS110 and CP2105 bridges
    message: ClassVar[type[Message] | None] = RadarPoints  # the chip's own chain: points, not ADC cubes

    kind: Literal["ti_mmwave"] = "ti_mmwave"
    cli_port: str = Field(description="CLI UART, e.g. /dev/ttyACM0")
    data_port: str = Field(description="data UART, e.g. /dev/ttyACM1")
    cli_baud: int = Field(115200, gt=0)
    data_baud: int = Field(921600, gt=0)
    cfg_file: str | None = Field(None, description="chirp .cfg sent to the CLI port at start")

    def make_step(self, cfg: FusewatchConfig) -> Step:
        return TIMmWaveStep(self)

    def problems(self) -> list[str]:
        found = [device_problem(self.cli_port, "cli_port", self.name), device_problem(self.data_port, "data_port", self.name),
                 missing_file(self.cfg_file, "cfg_file", self.name) if self.cfg_file else None]
        return [p for p in found if p]

    def absent(self) -> list[str]:
        found = [absent_device(self.cli_port, "cli_port", self.name), absent_device(self.data_port, "data_port", self.name)]
        return [p for p in found if p]


def send_config(cli: serial.Serial, cfg_file: str, timeout_s: float = 2.0) -> None:
    """Send the chirp configuration line by line; the sensor answers each with 'Done' or an error."""
    lines = [ln.strip() for ln in Path(cfg_file).read_text().splitlines()]
    for line in lines:
        if not line or line.startswith("%"):
            continue
        cli.write((line + "\n").encode())
        deadline = time.monotonic() + timeout_s
        reply = b""
        while time.monotonic() < deadline and b"Done" not in reply and b"Error" not in reply:
            reply += cli.read(64)
        if b"Error" in reply:  # the file is wrong: reopening will not help
            raise DriverError(f"{cfg_file}: the sensor rejected {line!r}: {reply.decode(errors='replace').strip()}")
        if b"Done" not in reply:
            raise DeviceFault("no-answer", f"{cfg_file}: no answer to {line!r} within {timeout_s} s "
                                           f"(is {cli.port} the CLI port?)")


class TIPorts:
    """Both UARTs open, and the chirp configuration sent."""

    def __init__(self, spec: TIMmWave) -> None:
        self.cli = open_port(spec.cli_port, spec.cli_baud, 0.1)
        try:
            self.data = open_port(spec.data_port, spec.data_baud, 0.05)
            if spec.cfg_file:
                send_config(self.cli, spec.cfg_file)
        except BaseException:
            self.close()
            raise

    def read(self) -> bytes:
        return read_port(self.data, 4096)

    def close(self) -> None:
        close_port(getattr(self, "cli", None))
        close_port(getattr(self, "data", None))


class TIMmWaveStep(Step):
    """Reads the data UART (50 ms at a time) and publishes each whole frame as RadarPoints."""

    polls = True

    def __init__(self, spec: TIMmWave) -> None:
        super().__init__()
        self.spec = spec
        self.key = spec.key
        self.outputs = spec.outputs()
        self.parser = FrameParser()
        self.link: DeviceLink[TIPorts] = DeviceLink(self, spec.name, "radar", self._open, TIPorts.close,
                                                    silent_after_s=NO_FRAMES_AFTER_S)

    def _open(self) -> TIPorts:
        ports = TIPorts(self.spec)
        self.parser.reset()
        return ports

    def poll(self, ctx: Context) -> list[Emit]:
        got = self.link.read(TIPorts.read)
        if got is None:
            return []
        chunk = got[1]
        out = []
        for frame in self.parser.feed(chunk) if chunk else []:
            self.link.data()
            points = RadarPoints(xyz_m=frame.xyz_m.astype(np.float32), radial_velocity_mps=frame.velocity_mps.astype(np.float32),
                                 snr_db=frame.snr_db.astype(np.float32), frame_number=frame.frame_number)
            out.append(Emit(self.key, points, time.time_ns(), frame_id=self.spec.name))
        self.decode_errors["uart"] = self.parser.bad_frames
        self.info["frames"] = self.parser.frames
        self.info["skipped_bytes"] = self.parser.skipped_bytes
        return out

    def close(self) -> None:
        self.link.drop()
