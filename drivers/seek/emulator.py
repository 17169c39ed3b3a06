"""An emulated Seek camera: a pyusb backend that answers the driver as the camera would.

It enumerates as a Compact or Compact Pro, takes the vendor requests of the initialisation, and
serves bulk frames (the first frame, shutter frames every ``shutter_every`` frames, images) at
the camera's rate. What it shows is a scene of temperatures in °C, turned into counts by this
unit's own linear response and fixed-pattern noise, with dead pixels, so the driver's flat
field, dead-pixel fill and radiometric calibration all have real work to do. Faults on demand:
short frames, LIBUSB_ERROR_PIPE, a stalled camera, unplug and replug.

Used by the tests and by ``kind = "seek"`` with ``emulate = true``: the simulated scene through
the real driver, on a machine with no camera.
"""

from __future__ import annotations

import array
import errno
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from types import SimpleNamespace
from typing import Any

import numpy as np
import usb.backend
import usb.core

from drivers.seek.protocol import (
    BULK_IN,
    FLAT_FIELD_OFFSET,
    INTERFACE,
    REQUEST_OUT,
    VENDOR_ID,
    FrameType,
    Model,
    Request,
    frame_request,
)

RAW_BASE = 0x2000  # raw counts of a pixel at the shutter's temperature, before fixed-pattern noise
RAW_MAX = 0x3FFF  # 14-bit counts


@dataclass
class Faults:
    """Faults the emulated camera will show; tests set them while the driver runs."""

    short_frames: int = 0  # the next N frames lose their last 512 bytes
    pipe_errors: int = 0  # the next N control transfers fail with LIBUSB_ERROR_PIPE
    stalled_until: float = 0.0  # bulk reads time out until this monotonic time
    served: dict[str, int] = field(default_factory=dict)


class _Device(SimpleNamespace):
    """The token pyusb passes back to the backend for the one device."""


class SeekEmulator(usb.backend.IBackend):  # type: ignore[misc]
    """One emulated camera. ``scene_c()`` returns the temperatures it sees now, float32 [h, w]
    of the model's image size. ``unit`` seeds this unit's response, noise and dead pixels."""

    def __init__(self, model: Model, scene_c: Callable[[], np.ndarray], unit: int = 1, rate_hz: float = 9.0,
                 shutter_every: int = 135) -> None:
        self.model, self.scene_c, self.rate_hz, self.shutter_every = model, scene_c, rate_hz, shutter_every
        rng = np.random.default_rng(unit)
        # This unit's response: °C = gain * (corrected counts - 0x4000) + shutter temperature.
        self.gain_c = float(0.018 + 0.004 * rng.random())
        self.shutter_c = float(26.0 + 6.0 * rng.random())
        self.fpn = rng.integers(-300, 300, (model.raw_height, model.raw_width)).astype(np.int32)
        x, y, w, h = model.active
        self.dead = np.zeros((model.raw_height, model.raw_width), bool)
        self.dead[y:y + h, x:x + w] = rng.random((h, w)) < 0.003
        self.serial = f"EMU{unit:05d}"
        self.faults = Faults()
        self.plugged = True
        self.generation = 0  # a replug makes the old handles stale, as a real unplug does
        self.lock = threading.Lock()
        self._reset()

    # --- what a test sees -----------------------------------------------------------------------

    def true_model(self) -> tuple[float, float]:
        """(celsius_per_count, celsius_offset) of this unit: what radiometric calibration should find."""
        return self.gain_c, self.shutter_c - self.gain_c * FLAT_FIELD_OFFSET

    def unplug(self) -> None:
        with self.lock:
            self.plugged = False
            self.generation += 1

    def replug(self) -> None:
        with self.lock:
            self.plugged = True
            self._reset()

    # --- the camera -----------------------------------------------------------------------------

    def _reset(self) -> None:
        self.running = False
        self.frames = 0
        self.requested = False  # a frame asked for and not yet sent
        self.pending = b""
        self.due = 0.0
        self.next_due = time.monotonic()

    def _frame(self) -> bytes:
        m = self.model
        x, y, w, h = m.active
        raw = np.zeros((m.raw_height, m.raw_width), np.int32)
        if self.frames == 0:
            kind = FrameType.FIRST
        elif self.frames == 1 or self.frames % self.shutter_every == 0:
            kind = FrameType.SHUTTER
        else:
            kind = FrameType.IMAGE
        raw[y:y + h, x:x + w] = RAW_BASE
        if kind == FrameType.IMAGE:
            scene = np.asarray(self.scene_c(), np.float32)
            if scene.shape != (h, w):
                raise ValueError(f"the emulated scene is {scene.shape[1]}x{scene.shape[0]}, the camera {w}x{h}")
            raw[y:y + h, x:x + w] += np.round((scene - self.shutter_c) / self.gain_c).astype(np.int32)
        raw += self.fpn
        raw[self.dead] = 20
        raw = np.clip(raw, 0, RAW_MAX)
        flat = raw.reshape(-1)
        flat[m.type_word] = int(kind)
        flat[m.counter_word] = self.frames & 0xFFFF
        self.frames += 1
        data = raw.astype("<u2").tobytes()
        if self.faults.short_frames > 0:
            self.faults.short_frames -= 1
            data = data[:-512]
        self._count(kind.name.lower())
        return data

    def _count(self, what: str) -> None:
        self.faults.served[what] = self.faults.served.get(what, 0) + 1

    def _check(self, handle: Any = None) -> None:
        if not self.plugged or (handle is not None and handle.generation != self.generation):
            raise usb.core.USBError("No such device (it may have been disconnected)", -4, errno.ENODEV)

    # --- the pyusb backend ----------------------------------------------------------------------

    def enumerate_devices(self) -> Any:
        if self.plugged:
            yield _Device(generation=self.generation)

    def get_device_descriptor(self, dev: Any) -> Any:
        return SimpleNamespace(
            bLength=18, bDescriptorType=1, bcdUSB=0x0200, bDeviceClass=0, bDeviceSubClass=0, bDeviceProtocol=0,
            bMaxPacketSize0=64, idVendor=VENDOR_ID, idProduct=self.model.product_id, bcdDevice=0x0100,
            iManufacturer=1, iProduct=2, iSerialNumber=3, bNumConfigurations=1, address=4, bus=1,
            port_number=1, port_numbers=(1,), speed=3)

    def get_configuration_descriptor(self, dev: Any, config: int) -> Any:
        if config != 0:
            raise IndexError("configuration")
        return SimpleNamespace(bLength=9, bDescriptorType=2, wTotalLength=32, bNumInterfaces=1,
                               bConfigurationValue=1, iConfiguration=0, bmAttributes=0x80, bMaxPower=250,
                               extra_descriptors=[])

    def get_interface_descriptor(self, dev: Any, intf: int, alt: int, config: int) -> Any:
        if intf != 0 or alt != 0 or config != 0:
            raise IndexError("interface")
        return SimpleNamespace(bLength=9, bDescriptorType=4, bInterfaceNumber=INTERFACE, bAlternateSetting=0,
                               bNumEndpoints=1, bInterfaceClass=0xFF, bInterfaceSubClass=0xF0, bInterfaceProtocol=0,
                               iInterface=0, extra_descriptors=[])

    def get_endpoint_descriptor(self, dev: Any, ep: int, intf: int, alt: int, config: int) -> Any:
        if ep != 0:
            raise IndexError("endpoint")
        return SimpleNamespace(bLength=7, bDescriptorType=5, bEndpointAddress=BULK_IN, bmAttributes=2,
                               wMaxPacketSize=512, bInterval=0, bRefresh=0, bSynchAddress=0, extra_descriptors=[])

    def get_string_descriptor(self, dev: Any, index: int, langid: int) -> Any:
        return {1: "Seek Thermal (emulated)", 2: f"Seek {self.model.name}", 3: self.serial}.get(index, "")

    def open_device(self, dev: Any) -> Any:
        self._check(dev)
        return SimpleNamespace(generation=self.generation)

    def close_device(self, dev_handle: Any) -> None:
        pass

    def set_configuration(self, dev_handle: Any, config_value: int) -> None:
        self._check(dev_handle)

    def get_configuration(self, dev_handle: Any) -> int:
        self._check(dev_handle)
        return 1

    def claim_interface(self, dev_handle: Any, intf: int) -> None:
        self._check(dev_handle)

    def release_interface(self, dev_handle: Any, intf: int) -> None:
        pass

    def is_kernel_driver_active(self, dev_handle: Any, intf: int) -> bool:
        return False

    def ctrl_transfer(self, dev_handle: Any, bmRequestType: int, bRequest: int, wValue: int, wIndex: int,
                      data: array.array[int], timeout: int) -> int:
        with self.lock:
            self._check(dev_handle)
            if self.faults.pipe_errors > 0:
                self.faults.pipe_errors -= 1
                raise usb.core.USBError("Pipe error", -9, errno.EPIPE)
            if bmRequestType != REQUEST_OUT:
                for i in range(len(data)):  # IN: firmware info, chip id, factory settings
                    data[i] = (bRequest + i) & 0xFF
                return len(data)
            sent = bytes(data)
            if bRequest == Request.TARGET_PLATFORM:
                self._reset()
            elif bRequest == Request.SET_OPERATION_MODE:
                self.running = sent == b"\x01\x00"
                if self.running:
                    self.frames = 0
            elif bRequest == Request.START_GET_IMAGE_TRANSFER:
                if not self.running:
                    raise usb.core.USBError("Pipe error", -9, errno.EPIPE)  # not initialised: the camera stalls
                if sent != frame_request(self.model):
                    raise usb.core.USBError("Pipe error", -9, errno.EPIPE)
                self.requested, self.pending = True, b""
                self.due = self.next_due
                self.next_due = max(self.next_due + 1.0 / self.rate_hz, time.monotonic())
            return len(data)

    def bulk_read(self, dev_handle: Any, ep: int, intf: int, buff: array.array[int], timeout: int) -> int:
        with self.lock:
            self._check(dev_handle)
            stalled = time.monotonic() < self.faults.stalled_until
            starting = self.requested
            wait = max(0.0, self.due - time.monotonic()) if starting else 0.0
        if stalled or not (starting or self.pending) or wait > timeout / 1000:
            time.sleep(timeout / 1000)
            raise usb.core.USBTimeoutError("Operation timed out", -7, errno.ETIMEDOUT)
        if wait > 0:
            time.sleep(wait)  # the camera sends a frame when it has one: the scene is seen now
        with self.lock:
            self._check(dev_handle)
            if self.requested:
                self.requested, self.pending = False, self._frame()
            n = min(len(buff), len(self.pending))
            buff[:n] = array.array("B", self.pending[:n])
            self.pending = self.pending[n:]
            return n
