"""TI mmWave sensor (IWR1443, IWR6843 and kin) over pyserial: configure, read, publish RadarPoints."""

from __future__ import annotations

import logging
import time
from pathlib import Path

import numpy as np

from drivers.radar.ti_protocol import FrameParser
from schemas import RadarPoints
from service import keys
from service.config.sensors import TIMmWave
from service.errors import DriverError
from service.node import Node

logger = logging.getLogger(__name__)


def open_port(path: str, baud: int, timeout: float):
    import serial

    try:
        return serial.Serial(path, baud, timeout=timeout)
    except (serial.SerialException, OSError) as exc:
        from serial.tools import list_ports

        found = [p.device for p in list_ports.comports()]
        raise DriverError(f"cannot open {path}: {exc}; serial ports found: {found or 'none'}") from None


def send_config(cli, cfg_file: str, timeout_s: float = 2.0) -> None:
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
        if b"Error" in reply:
            raise DriverError(f"{cfg_file}: the sensor rejected {line!r}: {reply.decode(errors='replace').strip()}")
        if b"Done" not in reply:
            raise DriverError(f"{cfg_file}: no answer to {line!r} within {timeout_s} s (is {cli.port} the CLI port?)")


def run(node: Node, spec: TIMmWave) -> None:
    cli = open_port(spec.cli_port, spec.cli_baud, 0.1)
    data = open_port(spec.data_port, spec.data_baud, 0.05)
    if spec.cfg_file:
        send_config(cli, spec.cfg_file)
    parser = FrameParser()
    pub = node.bus.publisher(keys.raw("radar", spec.name), RadarPoints)
    last_frame = time.monotonic()
    try:
        while not node.stop.is_set():
            chunk = data.read(4096)
            now = time.monotonic()
            for frame in parser.feed(chunk) if chunk else []:
                last_frame = now
                pub.put(RadarPoints(xyz_m=frame.xyz_m.astype(np.float32), radial_velocity_mps=frame.velocity_mps.astype(np.float32),
                                    snr_db=frame.snr_db.astype(np.float32), frame_number=frame.frame_number),
                        time.time_ns(), frame_id=spec.name)
            node.bus.counters.decode_errors["uart"] = parser.bad_frames
            node.info["frames"] = parser.frames
            node.info["skipped_bytes"] = parser.skipped_bytes
            if now - last_frame > 1.0:
                node.degraded.add("no-frames")
            else:
                node.degraded.discard("no-frames")
    finally:
        cli.close()
        data.close()
