"""Serial ports as the serial drivers use them: opened, read and closed with every failure a
DeviceFault (so DeviceLink reopens), and the ports there are named when one cannot be opened."""

from __future__ import annotations

import serial
from serial.tools import list_ports

from drivers.device import DeviceFault

FAILURES = (serial.SerialException, OSError)


def open_port(path: str, baud: int, timeout: float) -> serial.Serial:
    try:
        return serial.Serial(path, baud, timeout=timeout)
    except FAILURES as exc:
        found = [p.device for p in list_ports.comports()]
        raise DeviceFault("port-missing", f"cannot open {path}: {exc}; serial ports found: {found or 'none'}") from None


def read_port(port: serial.Serial, size: int | None = None) -> bytes:
    """Up to SIZE bytes (default: what is waiting, at least one), within the port's timeout."""
    try:
        return bytes(port.read(size if size is not None else max(1, port.in_waiting)))
    except FAILURES as exc:
        raise DeviceFault("port-gone", f"{port.port}: {exc}") from None


def close_port(port: serial.Serial | None) -> None:
    """Close it, whatever state it is in (it may be gone)."""
    if port is None:
        return
    try:
        port.close()
    except FAILURES:
        pass
