"""A Seek camera over pyusb: find it, initialise it, fetch raw frames; and the image correction
(flat field from the shutter, dead pixels, active area) as plain numpy."""

from __future__ import annotations

import array
import errno
import time
from typing import Any

import cv2
import numpy as np
import usb.core
import usb.util

from drivers.device import DeviceFault
from drivers.seek.protocol import (
    BULK_IN,
    FLAT_FIELD_OFFSET,
    INTERFACE,
    REQUEST_IN,
    REQUEST_OUT,
    STOP,
    TARGET_PLATFORM,
    VENDOR_ID,
    Model,
    Request,
    frame_request,
)

CONTROL_TIMEOUT_MS = 500
BULK_TIMEOUT_MS = 400  # a chunk comes within a frame period (~110 ms); longer is a stalled camera
DEAD_BELOW = 0.3  # a pixel reading less than this share of the first frame's median is dead


def usb_fault(exc: usb.core.USBError) -> DeviceFault:
    """A pyusb error as the fault it means to the driver."""
    code = exc.errno
    if isinstance(exc, usb.core.USBTimeoutError) or code == errno.ETIMEDOUT:
        return DeviceFault("usb-timeout", f"USB timeout: {exc}")
    if code == errno.EPIPE:
        return DeviceFault("usb-pipe", f"LIBUSB_ERROR_PIPE: {exc}")
    if code in (errno.ENODEV, errno.ENOENT):
        return DeviceFault("usb-unplugged", f"device gone: {exc}")
    return DeviceFault("usb-error", f"USB error: {exc}")


class SeekCamera:
    """One opened and initialised camera. Every USB failure is raised as a DeviceFault."""

    def __init__(self, model: Model, backend: Any = None, serial: str | None = None) -> None:
        self.model = model
        found = usb.core.find(find_all=True, idVendor=VENDOR_ID, idProduct=model.product_id, backend=backend)
        devices = [d for d in found if serial is None or _serial(d) == serial] if found is not None else []
        if not devices:
            which = f" with serial {serial}" if serial else ""
            raise DeviceFault("usb-unplugged", f"no Seek {model.name} (289d:{model.product_id:04x}){which} on USB")
        self.dev: Any = devices[0]
        self.chunk = array.array("B", bytes(model.chunk_bytes))
        self.frame = np.zeros(model.frame_bytes, np.uint8)
        try:
            if self.dev.is_kernel_driver_active(INTERFACE):
                self.dev.detach_kernel_driver(INTERFACE)
        except (NotImplementedError, usb.core.USBError):
            pass  # backends without kernel drivers (and permission to ask) have nothing to detach
        try:
            self.dev.set_configuration(1)
            usb.util.claim_interface(self.dev, INTERFACE)
            self._initialise()
        except usb.core.USBError as exc:
            self.close()
            raise usb_fault(exc) from None

    def _initialise(self) -> None:
        try:
            self._out(*TARGET_PLATFORM)
        except usb.core.USBError:  # not closed properly last time: stop it, then try once more
            for _ in range(3):
                self._out(*STOP)
            self._out(*TARGET_PLATFORM)
        for request, arg in self.model.init:
            if isinstance(arg, bytes):
                self._out(request, arg)
            else:
                self._in(request, arg)

    def _out(self, request: Request, data: bytes) -> None:
        self.dev.ctrl_transfer(REQUEST_OUT, int(request), 0, 0, data, CONTROL_TIMEOUT_MS)

    def _in(self, request: Request, length: int) -> bytes:
        return bytes(self.dev.ctrl_transfer(REQUEST_IN, int(request), 0, 0, length, CONTROL_TIMEOUT_MS))

    def read_raw(self) -> tuple[np.ndarray, int]:
        """One raw frame, uint16 [raw_height, raw_width], and its capture stamp (when the camera
        began to send it). A frame cut short or a stalled camera is a DeviceFault (the libseek
        readers loop for ever on a short Pro frame)."""
        m = self.model
        done, stamp = 0, 0
        try:
            self._out(Request.START_GET_IMAGE_TRANSFER, frame_request(m))
            while done < m.frame_bytes:
                n = int(self.dev.read(BULK_IN, self.chunk, BULK_TIMEOUT_MS))
                stamp = stamp or time.time_ns()
                if n <= 0:
                    raise DeviceFault("short-frame", f"frame cut at {done} of {m.frame_bytes} bytes")
                n = min(n, m.frame_bytes - done)
                self.frame[done:done + n] = np.frombuffer(self.chunk, np.uint8, n)
                done += n
        except usb.core.USBError as exc:
            fault = usb_fault(exc)
            if fault.kind == "usb-timeout" and done:
                raise DeviceFault("short-frame", f"frame cut at {done} of {m.frame_bytes} bytes ({exc})") from None
            raise fault from None
        return self.frame.view("<u2").reshape(m.raw_height, m.raw_width).copy(), stamp

    def close(self) -> None:
        """Stop the camera (best effort: it may be gone) and release the device."""
        for _ in range(3):
            try:
                self._out(*STOP)
            except (usb.core.USBError, NotImplementedError):
                break
        try:
            usb.util.dispose_resources(self.dev)
        except usb.core.USBError:
            pass


def _serial(dev: Any) -> str | None:
    try:
        return str(dev.serial_number) if dev.iSerialNumber else None
    except (usb.core.USBError, ValueError, NotImplementedError):
        return None


def frame_type(model: Model, raw: np.ndarray) -> int:
    return int(raw.reshape(-1)[model.type_word])


def frame_counter(model: Model, raw: np.ndarray) -> int:
    return int(raw.reshape(-1)[model.counter_word])


class FrameCorrector:
    """Turns raw frames into images: the latest shutter frame subtracted (flat field), dead pixels
    (from the first frame) filled from their neighbours, cropped to the active area."""

    def __init__(self, model: Model) -> None:
        self.model = model
        x, y, w, h = model.active
        self.crop = (slice(y, y + h), slice(x, x + w))
        self.flat: np.ndarray | None = None
        self.good: np.ndarray | None = None  # float32 [h, w]: 1 = a live pixel
        self.good_count: np.ndarray | None = None

    def first(self, raw: np.ndarray) -> int:
        """The first frame after initialisation: build the dead-pixel map. Returns how many are dead."""
        area = raw[self.crop].astype(np.float32)
        live = area >= DEAD_BELOW * float(np.median(area))
        self.good = live.astype(np.float32)
        self.good_count = cv2.boxFilter(self.good, -1, (3, 3), normalize=False, borderType=cv2.BORDER_REFLECT)
        return int(live.size - np.count_nonzero(live))

    def shutter(self, raw: np.ndarray) -> None:
        self.flat = raw[self.crop].astype(np.int32)

    @property
    def ready(self) -> bool:
        return self.flat is not None

    def image(self, raw: np.ndarray) -> np.ndarray:
        """Corrected counts, uint16 [h, w] around FLAT_FIELD_OFFSET."""
        assert self.flat is not None
        img = (raw[self.crop].astype(np.int32) + FLAT_FIELD_OFFSET - self.flat).astype(np.float32)
        if self.good is not None and self.good_count is not None:
            # Dead pixels: the mean of their live 3x3 neighbours (one box filter over the live ones).
            sums = cv2.boxFilter(img * self.good, -1, (3, 3), normalize=False, borderType=cv2.BORDER_REFLECT)
            fill = sums / np.maximum(self.good_count, 1.0)
            img = np.where(self.good > 0, img, fill)
        out: np.ndarray = np.clip(img, 0, 65535).astype(np.uint16)
        return out

