"""USB Video Class cameras as the thermal drivers read them: raw frames through OpenCV's V4L2
backend with its RGB conversion off, the camera's extension-unit controls through the kernel's
UVCIOC_CTRL_QUERY, and the /dev/video node of a camera found by its USB ids.

Why V4L2 and not libusb: the kernel's uvcvideo driver already streams these cameras (isochronous
transfers, which pyusb cannot do), on every Pi and Jetson kernel, without detaching it; the
extension-unit ioctl reaches the same controls libuvc would (docs/HARDWARE.md, "UVC thermal
cameras").

Every failure is a DeviceFault, so DeviceLink reopens the camera after an unplug or a stall.
"""

from __future__ import annotations

import ctypes
import errno
import fcntl
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import cv2
import numpy as np

from drivers.device import DeviceFault

SYS_VIDEO = Path("/sys/class/video4linux")
OPEN_TIMEOUT_MS = 2000
READ_TIMEOUT_MS = 500  # a frame comes within a few frame periods; longer is a stalled camera

# UVC 1.5, A.8: class-specific request codes
UVC_SET_CUR = 0x01
UVC_GET_CUR = 0x81


class UvcCamera(Protocol):
    """What a UVC thermal driver reads: the real camera (V4l2Camera) or an emulator."""

    def read(self) -> np.ndarray | None:
        """The next frame's bytes (uint8, flat), or None when none came in time. Raises DeviceFault."""

    def get_control(self, unit: int, selector: int, size: int) -> bytes:
        """An extension unit's control (GET_CUR). Raises DeviceFault."""

    def set_control(self, unit: int, selector: int, data: bytes) -> None:
        """Set an extension unit's control (SET_CUR). Raises DeviceFault."""

    def close(self) -> None:
        """Release it; never raises."""


class _XuQuery(ctypes.Structure):
    """struct uvc_xu_control_query (linux/uvcvideo.h)."""

    _fields_ = [("unit", ctypes.c_uint8), ("selector", ctypes.c_uint8), ("query", ctypes.c_uint8),
                ("size", ctypes.c_uint16), ("data", ctypes.c_void_p)]


def _iowr(kind: str, nr: int, size: int) -> int:
    return (3 << 30) | (size << 16) | (ord(kind) << 8) | nr  # _IOC(_IOC_READ | _IOC_WRITE, ...)


UVCIOC_CTRL_QUERY = _iowr("u", 0x21, ctypes.sizeof(_XuQuery))


def fourcc(code: str) -> int:
    return int(cv2.VideoWriter.fourcc(*code))


class V4l2Camera:
    """One UVC camera opened through OpenCV's V4L2 backend in a raw format at a size."""

    def __init__(self, node: str, fmt: str, size: tuple[int, int], rate_hz: float) -> None:
        self.node = node
        params = [cv2.CAP_PROP_OPEN_TIMEOUT_MSEC, OPEN_TIMEOUT_MS, cv2.CAP_PROP_READ_TIMEOUT_MSEC, READ_TIMEOUT_MS]
        self.cap = cv2.VideoCapture(node, cv2.CAP_V4L2, params)
        if not self.cap.isOpened():
            self.cap.release()
            raise DeviceFault("usb-unplugged", f"{node}: no such camera, or it is busy")
        for prop, value in ((cv2.CAP_PROP_FOURCC, fourcc(fmt)), (cv2.CAP_PROP_FRAME_WIDTH, size[0]),
                            (cv2.CAP_PROP_FRAME_HEIGHT, size[1]), (cv2.CAP_PROP_FPS, rate_hz),
                            (cv2.CAP_PROP_CONVERT_RGB, 0), (cv2.CAP_PROP_BUFFERSIZE, 1)):
            self.cap.set(prop, float(value))
        self.fd: int | None = None

    def read(self) -> np.ndarray | None:
        ok, frame = self.cap.read()
        if not ok or frame is None:
            if not os.path.exists(self.node):
                raise DeviceFault("usb-unplugged", f"{self.node}: the camera is gone")
            raise DeviceFault("usb-timeout", f"{self.node}: no frame within {READ_TIMEOUT_MS} ms")
        # with the conversion off OpenCV hands back the driver's buffer (1 x N bytes, or H x W x 2)
        return np.ascontiguousarray(frame).reshape(-1).view(np.uint8)

    def _query(self, unit: int, selector: int, query: int, data: bytearray) -> None:
        if self.fd is None:
            try:
                self.fd = os.open(self.node, os.O_RDWR | os.O_NONBLOCK)
            except OSError as exc:
                raise DeviceFault("usb-unplugged", f"{self.node}: {exc}") from None
        buf = (ctypes.c_uint8 * len(data)).from_buffer(data)
        q = _XuQuery(unit, selector, query, len(data), ctypes.addressof(buf))
        try:
            fcntl.ioctl(self.fd, UVCIOC_CTRL_QUERY, q)
        except OSError as exc:
            kind = "usb-unplugged" if exc.errno in (errno.ENODEV, errno.ENOENT) else "control-failed"
            raise DeviceFault(kind, f"{self.node}: extension unit {unit} control {selector}: {exc}") from None
        finally:
            del buf

    def get_control(self, unit: int, selector: int, size: int) -> bytes:
        data = bytearray(size)
        self._query(unit, selector, UVC_GET_CUR, data)
        return bytes(data)

    def set_control(self, unit: int, selector: int, data: bytes) -> None:
        self._query(unit, selector, UVC_SET_CUR, bytearray(data))

    def close(self) -> None:
        self.cap.release()
        if self.fd is not None:
            try:
                os.close(self.fd)
            except OSError:
                pass
            self.fd = None


def _read(p: Path) -> str:
    try:
        return p.read_text().strip()
    except OSError:
        return ""


@dataclass(frozen=True)
class CaptureNode:
    node: str  # /dev/videoN
    vid: int | None  # the USB ids of the camera behind it (None: not a USB camera)
    pid: int | None
    serial: str
    name: str


def capture_nodes(root: Path = SYS_VIDEO) -> list[CaptureNode]:
    """The cameras' capture nodes, from sysfs, in node order. A UVC camera's node links to its
    USB interface, whose parent is the device; its second node (index 1) carries metadata and is
    left out."""
    out = []
    for d in sorted(root.glob("video*"), key=lambda p: int(p.name[5:]) if p.name[5:].isdigit() else 1 << 30):
        if _read(d / "index") not in ("", "0"):
            continue
        usb = (d / "device").resolve().parent
        vid, pid = _read(usb / "idVendor"), _read(usb / "idProduct")
        out.append(CaptureNode(f"/dev/{d.name}", int(vid, 16) if vid else None, int(pid, 16) if pid else None,
                               _read(usb / "serial"), _read(d / "name")))
    return out


def video_node(vid: int, pid: int, serial: str | None = None, root: Path = SYS_VIDEO) -> str | None:
    """The capture node of the first camera with these USB ids (and serial)."""
    return next((c.node for c in capture_nodes(root)
                 if (c.vid, c.pid) == (vid, pid) and (serial is None or c.serial == serial)), None)


def frame_problem(raw: np.ndarray, expected: int) -> str | None:
    """Why a frame cannot be decoded (a torn transfer, or the camera in another mode), or None.
    The driver counts it and drops the frame: the stream goes on."""
    return None if raw.size == expected else f"a frame of {raw.size} bytes, expected {expected}"
