"""SICK LMS200 / LMS291 over pyserial: set up at power-on 9600 baud, switch to the configured rate,
choose the scan variant, start continuous output, publish each B0 scan as a LaserScan."""

from __future__ import annotations

import math
import time
from typing import TYPE_CHECKING, ClassVar, Literal

from pydantic import Field

from drivers.device import DeviceFault, DeviceLink
from drivers.serial_port import close_port, open_port, read_port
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
    REPLY_SCAN,
    Telegram,
    TelegramReader,
    parse_scan,
    telegram,
)
from schemas import LaserScan
from service.config.kinds import SensorSpec, UsbIds, absent_device, device_problem, driver
from service.runtime import Context, Emit, Step

if TYPE_CHECKING:
    from service.config.models import FusewatchConfig

ACK_WAIT_S = 0.1  # the scanner ACKs within 60 ms; then the request is sent again
REPLY_WAIT_S = 1.0
TRIES = 3
BAUD_SETTLE_S = 0.25  # after a baud switch, before the next request (sicktoolbox waits this long)


@driver(sensor="laser")
class SickLMS(SensorSpec):
    """A SICK LMS200 / LMS291 on a serial port (RS-232, or RS-422 through an adapter)."""

    # the scanner has no USB of its own: the RS-232/422 adapters it is usually on (FTDI, Prolific)
    serial_ids: ClassVar[UsbIds] = {(0x0403, 0x6001): {}, (0x067B, 0x2303): {}}
    id_note: ClassVar[str] = "an RS-232/422 adapter: a SICK scanner is the usual thing on it; check before you use it"

    kind: Literal["sick_lms"] = "sick_lms"
    port: str = Field(description="serial port, e.g. /dev/ttyUSB0 or /dev/fusewatch/lms")
    baud: Literal[38400, 500000] = Field(38400, description="500000 needs an RS-422 adapter")
    angle_deg: Literal[100, 180] = 180
    resolution_deg: float = Field(0.5, description="1, 0.5 or 0.25 (0.25 with angle_deg = 100 only)")
    range_max_m: float = Field(8.0, gt=0, le=80, description="the scanner's range mode (8 m: mm values)")

    def absent(self) -> list[str]:
        found = absent_device(self.port, "port", self.name)
        return [found] if found else []

    def make_step(self, cfg: FusewatchConfig) -> Step:
        return SickStep(self)

    def problems(self) -> list[str]:
        if self.resolution_deg not in (1.0, 0.5, 0.25):
            return [f"sensors.{self.name}: resolution_deg: must be 1, 0.5 or 0.25 (got {self.resolution_deg})"]
        if self.angle_deg == 180 and self.resolution_deg == 0.25:
            return [f"sensors.{self.name}: resolution_deg: 0.25 needs angle_deg = 100 (the LMS200 has no 180°/0.25° variant)"]
        found = device_problem(self.port, "port", self.name)
        return [found] if found else []  # a scanner not plugged in yet is waited for


class SickLink:
    """The open port and the protocol state on it."""

    def __init__(self, spec: SickLMS, reader: TelegramReader) -> None:
        self.spec, self.reader = spec, reader
        reader.buf.clear()  # nothing of the last connection is parsed on this one
        self.port = open_port(spec.port, POWER_ON_BAUD, 0.02)
        try:
            self._set_up()
        except BaseException:
            self.close()
            raise

    def _set_up(self) -> None:
        s = self.spec
        if self.request(CMD_MODE, bytes([BAUD_MODES[s.baud]]), tries=2) is not None:
            self.port.baudrate = s.baud
            time.sleep(BAUD_SETTLE_S)
            self.port.reset_input_buffer()
        else:  # no answer at power-on speed: maybe still at our rate from a previous run
            self.port.baudrate = s.baud
            self.port.reset_input_buffer()
            self.request(CMD_MODE, bytes([MODE_ON_REQUEST]))  # quiet a scanner that streams, then ask
            if self.request(CMD_STATUS, b"") is None:
                raise DeviceFault("no-answer", f"{s.port}: no answer at {POWER_ON_BAUD} or {s.baud} baud; "
                                               "is it an LMS200/291, powered, on this port?")
        res = round(s.resolution_deg * 100)
        reply = self.request(CMD_VARIANT, s.angle_deg.to_bytes(2, "little") + res.to_bytes(2, "little"))
        if reply is None or not reply.data or reply.data[0] != 1:
            raise DeviceFault("rejected", f"{s.port}: the scanner refused the {s.angle_deg}°/{s.resolution_deg}° variant")
        reply = self.request(CMD_MODE, bytes([MODE_CONTINUOUS]))
        if reply is None or not reply.data or reply.data[0] != 0:
            raise DeviceFault("rejected", f"{s.port}: the scanner refused continuous output")

    def request(self, command: int, data: bytes, tries: int = TRIES) -> Telegram | None:
        """Send a request until it is ACKed (resent on NAK or silence), and return its reply."""
        msg = telegram(command, data)
        for _ in range(tries):
            self.port.write(msg)
            acked = False
            deadline = time.monotonic() + ACK_WAIT_S
            while time.monotonic() < deadline:
                for item in self.reader.feed(self.read()):
                    if item == ACK:
                        acked, deadline = True, time.monotonic() + REPLY_WAIT_S
                    elif item == NAK:
                        deadline = 0.0  # resend now
                        break
                    elif isinstance(item, Telegram) and item.command == command | 0x80:
                        return item
                    # anything else (scans of a scanner still streaming) is skipped
            if acked:
                return None  # ACKed but no reply: resending would not help
        return None

    def read(self) -> bytes:
        return read_port(self.port)

    def close(self) -> None:
        close_port(self.port)


class SickStep(Step):
    polls = True

    def __init__(self, spec: SickLMS) -> None:
        super().__init__()
        self.spec = spec
        self.key = spec.key
        self.outputs = spec.outputs()
        self.link: DeviceLink[SickLink] = DeviceLink(self, spec.name, "scanner", lambda: SickLink(spec, self.reader),
                                                       SickLink.close)
        self.reader = TelegramReader()  # one for the life of the step: its counts add up over reconnects
        self.angle_min = -math.radians(spec.angle_deg / 2)  # the scan runs right to left, forward in the middle
        self.info.update(scans=0)

    def poll(self, ctx: Context) -> list[Emit]:
        got = self.link.read(SickLink.read)
        if got is None:
            return []
        link, chunk = got
        now = time.time_ns()
        out = []
        for item in link.reader.feed(chunk):
            if not isinstance(item, Telegram) or item.command != REPLY_SCAN:
                continue
            try:
                scan = parse_scan(item.data)
            except ValueError:
                self.decode_errors["bad-scan"] = self.decode_errors.get("bad-scan", 0) + 1
                continue
            self.link.data()
            # Stamped when the scan was taken: its telegram took len * 10 bits to come down the line.
            sent_ns = int((len(item.data) + 8) * 10 / link.port.baudrate * 1e9)
            n = len(scan.ranges_m)
            inc = math.radians(self.spec.angle_deg / max(n - 1, 1))
            out.append(Emit(self.key, LaserScan(angle_min_rad=self.angle_min, angle_increment_rad=inc,
                                                range_min_m=0.01, range_max_m=self.spec.range_max_m, ranges_m=scan.ranges_m),
                            now - sent_ns, frame_id=self.spec.name))
            self.info["scans"] = int(self.info["scans"]) + 1
        self.decode_errors["skipped-bytes"] = link.reader.skipped
        self.decode_errors["bad-crc"] = link.reader.bad_crc
        return out

    def close(self) -> None:
        self.link.drop()
