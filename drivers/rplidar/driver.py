"""Slamtec RPLIDAR A1 / A2 over pyserial: health and info, motor on, SCAN, and each revolution of
scan nodes published as a LaserScan binned at ``resolution_deg`` (NaN where no node fell)."""

from __future__ import annotations

import errno
import math
import time
from typing import TYPE_CHECKING, ClassVar, Literal

import numpy as np
from pydantic import Field

from drivers.device import DeviceFault, DeviceLink
from drivers.rplidar.protocol import (
    DESCRIPTOR_BYTES,
    GET_HEALTH,
    GET_INFO,
    HEALTH_NAMES,
    NODE_BYTES,
    SCAN,
    SCAN_DESCRIPTOR,
    SET_MOTOR_PWM,
    STOP,
    TYPE_HEALTH,
    TYPE_INFO,
    Descriptor,
    node_valid,
    parse_descriptor,
    parse_nodes,
    request,
)
from drivers.serial_port import FAILURES as SERIAL_FAILURES
from drivers.serial_port import close_port, open_port, read_port
from schemas import LaserScan
from service.config.kinds import SensorSpec, UsbIds, absent_device, device_problem, driver
from service.runtime import Context, Emit, Step

if TYPE_CHECKING:
    from service.config.models import FusewatchConfig

REPLY_WAIT_S = 0.5
STOP_SETTLE_S = 0.02  # the SDK waits after STOP before it talks again


@driver(sensor="laser")
class Rplidar(SensorSpec):
    """A Slamtec RPLIDAR A1 or A2 on a serial port (its USB adapter: CP2102)."""

    serial_ids: ClassVar[UsbIds] = {(0x10C4, 0xEA60): {}}  # the CP2102 adapter on the A1 and A2

    kind: Literal["rplidar"] = "rplidar"
    port: str = Field(description="serial port, e.g. /dev/ttyUSB0 or /dev/fusewatch/rplidar")
    baud: Literal[115200, 256000] = Field(115200, description="A1 and A2M8: 115200; A2M7/A2M12: 256000")
    model: Literal["a1", "a2"] = Field("a1", description="a1: motor on DTR; a2: motor speed by PWM")
    motor_pwm: int = Field(660, ge=0, le=1023)
    resolution_deg: float = Field(1.0, gt=0, le=5)
    range_max_m: float = Field(12.0, gt=0)

    def absent(self) -> list[str]:
        found = absent_device(self.port, "port", self.name)
        return [found] if found else []

    def make_step(self, cfg: FusewatchConfig) -> Step:
        return RplidarStep(self)

    def problems(self) -> list[str]:
        found = device_problem(self.port, "port", self.name)
        return [found] if found else []  # a lidar not plugged in yet is waited for


class RplidarLink:
    """The open port, the lidar stopped, checked, its motor on and its scan started."""

    def __init__(self, spec: Rplidar) -> None:
        self.spec = spec
        self.buf = bytearray()
        self.port = open_port(spec.port, spec.baud, 0.02)
        try:
            self._start()
        except BaseException:
            self.close()
            raise

    def _start(self) -> None:
        self.stop_and_flush()
        health = self.ask(GET_HEALTH, TYPE_HEALTH, 3)
        self.health = HEALTH_NAMES.get(health[0], str(health[0]))
        if health[0] == 2:
            raise DeviceFault("lidar-error", f"{self.spec.port}: the lidar reports error {int.from_bytes(health[1:3], 'little')}")
        info = self.ask(GET_INFO, TYPE_INFO, 20)
        self.model, self.firmware = info[0], f"{info[2]}.{info[1]:02d}"
        self.serial_number = info[4:20].hex().upper()
        self.motor(True)
        self.port.write(request(SCAN))
        got = self._read_exactly(DESCRIPTOR_BYTES)
        if got != SCAN_DESCRIPTOR:
            raise DeviceFault("bad-descriptor", f"{self.spec.port}: scan answered {got.hex() or 'nothing'}")

    def stop_and_flush(self) -> None:
        self.port.write(request(STOP))
        time.sleep(STOP_SETTLE_S)
        self.port.reset_input_buffer()

    def motor(self, on: bool) -> None:
        if self.spec.model == "a2":
            self.port.write(request(SET_MOTOR_PWM, (self.spec.motor_pwm if on else 0).to_bytes(2, "little")))
            return
        try:
            self.port.dtr = not on  # the A1's motor runs with DTR low
        except OSError as exc:
            if exc.errno != errno.ENOTTY:  # a pty (the emulator) has no DTR line
                raise

    def ask(self, command: int, kind: int, length: int) -> bytes:
        self.port.write(request(command))
        d = parse_or_fault(self._read_exactly(DESCRIPTOR_BYTES), self.spec.port)
        if d.type != kind or d.length != length:
            raise DeviceFault("bad-descriptor", f"{self.spec.port}: asked {command:#x}, got type {d.type:#x} length {d.length}")
        return self._read_exactly(length)

    def _read_exactly(self, n: int) -> bytes:
        deadline = time.monotonic() + REPLY_WAIT_S
        while len(self.buf) < n and time.monotonic() < deadline:
            self.buf += self.read()
        got, self.buf[:] = bytes(self.buf[:n]), self.buf[n:]
        return got

    def read(self) -> bytes:
        return read_port(self.port)

    def close(self) -> None:
        try:
            self.motor(False)
            self.port.write(request(STOP))
        except SERIAL_FAILURES:
            pass
        close_port(self.port)


def parse_or_fault(data: bytes, port: str) -> Descriptor:
    try:
        return parse_descriptor(data)
    except ValueError as exc:
        raise DeviceFault("bad-descriptor", f"{port}: {exc}") from None


class Revolution:
    """Scan nodes gathered until the next start flag, then binned into one LaserScan."""

    def __init__(self, resolution_deg: float) -> None:
        self.bins = int(round(360.0 / resolution_deg))
        self.increment = 2 * math.pi / self.bins
        self.angles: list[np.ndarray] = []
        self.dists: list[np.ndarray] = []

    def add(self, angle_deg: np.ndarray, dist_m: np.ndarray) -> None:
        self.angles.append(angle_deg)
        self.dists.append(dist_m)

    def ranges(self) -> np.ndarray:
        """float32 [bins]: bin i is the angle -pi + i * increment, counter-clockwise (the lidar's
        angles are clockwise); where several nodes fall, the last counts."""
        out = np.full(self.bins, np.nan, np.float32)
        if self.angles:
            ccw = np.radians(-np.concatenate(self.angles).astype(np.float64))
            i = np.round((ccw + math.pi) / self.increment).astype(np.int64) % self.bins
            out[i] = np.concatenate(self.dists)
        self.angles, self.dists = [], []
        return out


class RplidarStep(Step):
    polls = True

    def __init__(self, spec: Rplidar) -> None:
        super().__init__()
        self.spec = spec
        self.key = spec.key
        self.outputs = spec.outputs()
        self.link: DeviceLink[RplidarLink] = DeviceLink(self, spec.name, "lidar", self._open, RplidarLink.close)
        self.revolution = Revolution(spec.resolution_deg)
        self.started = False  # the first (partial) revolution after a start is not published
        self.info.update(scans=0)
        self.decode_errors["skipped-bytes"] = 0

    def _open(self) -> RplidarLink:
        link = RplidarLink(self.spec)
        self.info.update(health=link.health, model=link.model, firmware=link.firmware, serial=link.serial_number)
        self.revolution, self.started = Revolution(self.spec.resolution_deg), False
        return link

    def poll(self, ctx: Context) -> list[Emit]:
        got = self.link.read(RplidarLink.read)
        if got is None:
            return []
        link, chunk = got
        link.buf += chunk
        out: list[Emit] = []
        now = time.time_ns()
        while len(link.buf) >= NODE_BYTES:
            n = len(link.buf) // NODE_BYTES
            raw = np.frombuffer(bytes(link.buf[: n * NODE_BYTES]), np.uint8).reshape(n, NODE_BYTES)
            ok = node_valid(raw)
            good = n if ok.all() else int(np.argmin(ok))  # nodes up to the first bad one
            if good:
                out += self._nodes(raw[:good], now)
                del link.buf[: good * NODE_BYTES]
            if good < n:  # out of step (noise on the line): slide one byte and look again
                del link.buf[0]
                self.decode_errors["skipped-bytes"] += 1
        return out

    def _nodes(self, raw: np.ndarray, now: int) -> list[Emit]:
        nodes = parse_nodes(raw)
        self.link.data()
        out = []
        edges = np.unique(np.concatenate([[0], np.flatnonzero(nodes.start), [len(raw)]]))
        for a, b in zip(edges[:-1].tolist(), edges[1:].tolist()):
            if nodes.start[a]:  # a start flag closes the revolution before it
                if self.started:
                    out.append(self._scan(now))
                self.started = True
            if self.started:
                self.revolution.add(nodes.angle_deg[a:b], nodes.distance_m[a:b])
        return out

    def _scan(self, now: int) -> Emit:
        self.info["scans"] = int(self.info["scans"]) + 1
        scan = LaserScan(angle_min_rad=-math.pi, angle_increment_rad=self.revolution.increment, range_min_m=0.15,
                         range_max_m=self.spec.range_max_m, ranges_m=self.revolution.ranges())
        return Emit(self.key, scan, now, frame_id=self.spec.name)

    def close(self) -> None:
        self.link.drop()
