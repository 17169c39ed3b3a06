"""A device that comes and goes: what every hardware driver shares.

A sensor can be missing at start, unplugged, or stop answering. The driver keeps running through
all of it: the device is opened when the step first polls, closed on a fault, and reopened with
back-off; while it is away the step says so in health (``<what>-unplugged``), a device that is
open but sends nothing for ``silent_after_s`` is ``no-frames``, and after ``reopen_after_s`` it
is closed and opened again (a scanner that was power-cycled needs its set-up again). Nothing here blocks for long,
so a poll returns within about 0.1 s whatever the device does.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from typing import Generic, TypeVar

from service.errors import DriverError
from service.runtime import Step

logger = logging.getLogger(__name__)

D = TypeVar("D")
T = TypeVar("T")

FIRST_RETRY_S = 0.2
LONGEST_RETRY_S = 5.0
LONGEST_NAP_S = 0.1  # a poll with nothing to do waits this long at most, so stops are noticed


class DeviceFault(Exception):
    """The device failed in a way a reopen may cure (unplugged, timed out, corrupt data).
    ``kind`` names it in the step's counts (``usb-timeout``, ``short-frame`` ...)."""

    def __init__(self, kind: str, message: str) -> None:
        super().__init__(message)
        self.kind = kind


class DeviceLink(Generic[D]):
    """Opens a device on demand and reopens it after a fault, with back-off.

    ``open_device`` returns the device or raises: a DriverError (the configuration is wrong) ends
    the process; any other failure (DeviceFault, OSError, whatever the device library raises) is
    a reason to wait and try again. ``close_device`` must not raise. Counts go into the step's ``decode_errors`` and ``info``.
    """

    def __init__(self, step: Step, sensor: str, what: str, open_device: Callable[[], D], close_device: Callable[[D], None],
                 silent_after_s: float = 1.0, reopen_after_s: float = 3.0, clock: Callable[[], float] = time.monotonic) -> None:
        self.step, self.sensor, self.what = step, sensor, what
        self.open_device, self.close_device = open_device, close_device
        self.silent_after_s, self.reopen_after_s, self.clock = silent_after_s, reopen_after_s, clock
        self.device: D | None = None
        self.retry_s = FIRST_RETRY_S
        self.next_try = clock()
        self.last_data = clock()
        self.opens = 0
        self.last_problem = ""
        step.info[f"{what}_opens"] = 0
        self._mark(False)

    def get(self) -> D | None:
        """The open device; opened now if it is away and its retry is due; None while away (after a
        nap of at most LONGEST_NAP_S, so a polling loop does not spin)."""
        if self.device is not None:
            quiet = self.clock() - self.last_data
            if quiet > self.reopen_after_s:  # open but mute (power-cycled, wedged): start it again
                self.fault(DeviceFault("silent", f"nothing for {quiet:.1f} s"))
                return None
            self.step.flag("no-frames", quiet > self.silent_after_s)
            return self.device
        now = self.clock()
        if now < self.next_try:
            time.sleep(min(LONGEST_NAP_S, self.next_try - now))
            return None
        try:
            self.device = self.open_device()
        except DriverError:
            raise  # the configuration is wrong (a file the device rejects): reopening will not help
        except Exception as exc:  # noqa: BLE001 - any failure to open is "not there yet": wait and retry
            self._problem(exc.kind if isinstance(exc, DeviceFault) else "open-failed", f"cannot open: {exc}")
            self._back_off()
            return None
        self.opens += 1
        self.step.info[f"{self.what}_opens"] = self.opens
        self.retry_s = FIRST_RETRY_S
        self.last_data = self.clock()
        self._mark(True)
        logger.info("%s: %s open", self.sensor, self.what)
        return self.device

    def read(self, fn: Callable[[D], T]) -> tuple[D, T] | None:
        """(device, fn(device)) while the device is open; None while it is away, or when fn raised
        a DeviceFault (counted, the device closed, its reopening scheduled)."""
        device = self.get()
        if device is None:
            return None
        try:
            return device, fn(device)
        except DeviceFault as fault:
            self.fault(fault)
            return None

    def data(self) -> None:
        """The device delivered: it is alive."""
        self.last_data = self.clock()

    def fault(self, exc: DeviceFault) -> None:
        """The open device failed: count it, close it, and reopen after back-off."""
        self._problem(exc.kind, str(exc))
        self.drop()
        self._back_off()

    def drop(self) -> None:
        if self.device is not None:
            device, self.device = self.device, None
            self.close_device(device)
        self._mark(False)

    def _problem(self, kind: str, message: str) -> None:
        errors = self.step.decode_errors
        errors[kind] = errors.get(kind, 0) + 1
        if message != self.last_problem:  # the same failure every retry is logged once
            logger.warning("%s: %s: %s", self.sensor, self.what, message)
            self.last_problem = message
        self.step.info[f"{self.what}_problem"] = message

    def _back_off(self) -> None:
        self.next_try = self.clock() + self.retry_s
        self.retry_s = min(self.retry_s * 2, LONGEST_RETRY_S)

    def _mark(self, present: bool) -> None:
        self.step.flag(f"{self.what}-unplugged", not present)
        if not present:
            self.step.flag("no-frames", False)
