"""I2C buses as the I2C drivers (the MLX90640) and `fusewatch devices --i2c` use them: the
interface of CircuitPython's busio.I2C (which Adafruit's libraries talk through), on Linux's
i2c-dev by smbus2, with every bus failure a DeviceFault; reads and writes of 16-bit big-endian
word registers; and a probe for a device at an address."""

from __future__ import annotations

import errno
from typing import Any, Protocol

import numpy as np

from drivers.device import DeviceFault


class I2CBus(Protocol):
    """busio.I2C's methods that adafruit_bus_device's I2CDevice calls."""

    def try_lock(self) -> bool: ...

    def unlock(self) -> None: ...

    def writeto(self, address: int, buffer: bytes | bytearray, *, start: int = 0, end: int | None = None) -> None: ...

    def readfrom_into(self, address: int, buffer: bytearray, *, start: int = 0, end: int | None = None) -> None: ...

    def writeto_then_readfrom(self, address: int, out_buffer: bytes | bytearray, in_buffer: bytearray, *,
                              out_start: int = 0, out_end: int | None = None, in_start: int = 0,
                              in_end: int | None = None) -> None: ...


def bus_fault(exc: OSError, what: str) -> DeviceFault:
    if exc.errno in (errno.EREMOTEIO, errno.ENXIO, errno.EIO):  # no ACK: the sensor is not answering
        return DeviceFault("sensor-unplugged", f"{what}: no answer on I2C ({exc})")
    if exc.errno == errno.ETIMEDOUT:
        return DeviceFault("i2c-timeout", f"{what}: I2C timeout ({exc})")
    return DeviceFault("i2c-error", f"{what}: {exc}")


class LinuxI2C:
    """/dev/i2c-N through smbus2: one combined write-then-read (a repeated start, which the
    MLX90640 needs) per register read."""

    def __init__(self, bus: int) -> None:
        from smbus2 import SMBus

        self.path = f"/dev/i2c-{bus}"
        try:
            self.smbus = SMBus(bus)
        except OSError as exc:
            raise DeviceFault("bus-missing", f"cannot open {self.path}: {exc}; on a Pi enable I2C "
                                             "(`sudo raspi-config nonint do_i2c 0`)") from None

    def try_lock(self) -> bool:
        return True

    def unlock(self) -> None:
        pass

    def writeto(self, address: int, buffer: bytes | bytearray, *, start: int = 0, end: int | None = None) -> None:
        from smbus2 import i2c_msg

        try:
            self.smbus.i2c_rdwr(i2c_msg.write(address, bytes(buffer[start:end])))
        except OSError as exc:
            raise bus_fault(exc, self.path) from None

    def readfrom_into(self, address: int, buffer: bytearray, *, start: int = 0, end: int | None = None) -> None:
        from smbus2 import i2c_msg

        stop = len(buffer) if end is None else end
        msg = i2c_msg.read(address, stop - start)
        try:
            self.smbus.i2c_rdwr(msg)
        except OSError as exc:
            raise bus_fault(exc, self.path) from None
        buffer[start:stop] = bytes(msg)

    def writeto_then_readfrom(self, address: int, out_buffer: bytes | bytearray, in_buffer: bytearray, *,
                              out_start: int = 0, out_end: int | None = None, in_start: int = 0,
                              in_end: int | None = None) -> None:
        from smbus2 import i2c_msg

        stop = len(in_buffer) if in_end is None else in_end
        write, read = i2c_msg.write(address, bytes(out_buffer[out_start:out_end])), i2c_msg.read(address, stop - in_start)
        try:
            self.smbus.i2c_rdwr(write, read)
        except OSError as exc:
            raise bus_fault(exc, self.path) from None
        in_buffer[in_start:stop] = bytes(read)

    def close(self) -> None:
        try:
            self.smbus.close()
        except OSError:
            pass


def read_words(bus: I2CBus, address: int, register: int, count: int) -> np.ndarray:
    """COUNT 16-bit words from REGISTER on, as uint16."""
    data = bytearray(2 * count)
    bus.writeto_then_readfrom(address, bytes([register >> 8, register & 0xFF]), data)
    return np.frombuffer(bytes(data), ">u2").astype(np.uint16)


def write_word(bus: I2CBus, address: int, register: int, value: int) -> None:
    bus.writeto(address, bytes([register >> 8, register & 0xFF, (value >> 8) & 0xFF, value & 0xFF]))


def close_bus(bus: I2CBus) -> None:
    """Release a bus: LinuxI2C's file; an emulated bus has nothing to release."""
    close: Any = getattr(bus, "close", None)
    if close is not None:
        close()


def answers(bus: I2CBus, address: int) -> bool:
    """Whether a device acknowledges ADDRESS (a one-byte read, as i2cdetect -r does)."""
    try:
        bus.readfrom_into(address, bytearray(1))
    except (DeviceFault, OSError):
        return False
    return True
