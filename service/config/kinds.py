"""The one registry of process kinds: every sensor driver and every worker is found here.

A driver is one module under drivers/ that declares its configuration (a ``SensorSpec`` with a
``kind`` literal) and its step, and registers the spec with ``@driver(sensor=...)``; adding a
driver touches its own folder and nothing else. A worker is a ``service/<part>/worker.py`` that
registers a step factory with ``@worker(name)``; its configuration is a field of ``Workers``.
Configuration, ``config show`` and the supervisor find kinds here.

Imports point one way: models.py imports this registry, which names the configuration only for
type checking; the driver modules are imported on first use of the registry (the sensor union is
built then, not at import), so a driver may import any configuration module, in any order
(tests/test_layout.py imports each alone).
"""

from __future__ import annotations

import importlib
import importlib.util
import os
import pkgutil
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, ClassVar, TypeVar

from pydantic import Field

from schemas import LaserScan, Message, RadarCube, RadarPoints, RGBDFrame, ThermalFrame, ToFFrame
from service import keys
from service.config.base import ConfigModel
from service.runtime.step import Output

if TYPE_CHECKING:
    from service.config.models import FusewatchConfig
    from service.runtime.step import Step

# What a driver publishes as: the <sensor> element of raw/<sensor>/<id> (docs/WIRE.md), and the
# messages that key carries (a radar sends ADC cubes, or the point clouds of an on-chip chain).
SENSOR_MESSAGES: dict[str, tuple[type[Message], ...]] = {
    "thermal": (ThermalFrame,), "rgbd": (RGBDFrame,), "tof": (ToFFrame,), "radar": (RadarCube, RadarPoints),
    "laser": (LaserScan,)}
SENSOR_CLASSES = tuple(SENSOR_MESSAGES)


UsbIds = dict[tuple[int, int], dict[str, str]]  # (vendor, product) -> fields the device implies


class SensorSpec(ConfigModel):
    """What every sensor in ``[[sensors]]`` has; each driver kind adds its own fields.

    A driver for a device on USB names it in ``usb_ids`` (a device it opens through libusb),
    ``serial_ids`` (a USB serial adapter it talks through) or ``video_ids`` (a UVC camera it
    reads through /dev/videoN): ``fusewatch devices`` and the udev rules in deploy/ come from
    these. A driver for a device on I2C names its addresses in ``i2c_addresses`` (``fusewatch
    devices --i2c`` probes them). ``id_note`` is said beside a device found by its ids when the
    ids alone cannot be trusted (an adapter or bridge that other devices use too).
    """

    usb_ids: ClassVar[UsbIds] = {}
    serial_ids: ClassVar[UsbIds] = {}
    video_ids: ClassVar[UsbIds] = {}
    i2c_addresses: ClassVar[dict[int, dict[str, str]]] = {}
    id_note: ClassVar[str] = ""
    simulated: ClassVar[bool] = False  # renders the simulated scene: may share the one 'sim' process
    message: ClassVar[type[Message] | None] = None  # what its key carries; None: its sensor class's first message

    name: str = Field(pattern=r"^[A-Za-z0-9_\-]+$", description="sensor id: the last key element and process name")
    enabled: bool = True
    kind: str

    @property
    def sensor_class(self) -> str:
        """What it publishes as: the <sensor> of raw/<sensor>/<name>."""
        found = drivers()[self.kind].sensor
        if found is None:
            raise NotImplementedError(f"driver kind {self.kind!r} must say its sensor class")
        return found

    @property
    def key(self) -> str:
        """The key its driver publishes on: raw/<sensor class>/<name>."""
        return keys.raw(self.sensor_class, self.name)

    def outputs(self) -> tuple[Output, ...]:
        """What its driver publishes: the step's ``outputs`` and this sensor's node of the graph."""
        return (Output(self.key, self.message or SENSOR_MESSAGES[self.sensor_class][0]),)

    @property
    def shows_sim_rig(self) -> bool:
        """Whether this sensor sees the simulated scene through the simulator's own rig (so the
        simulator's true calibration applies to it)."""
        return False

    @property
    def emulates(self) -> str | None:
        """The simulated sensor kind whose view (and truth) an emulated device shows: a run with it
        in that sensor's place is scored as that sensor's would be. None: not one."""
        return None

    @property
    def image_size(self) -> tuple[int, int] | None:
        """A camera's (w, h) when the driver knows it before the first frame: an emulated camera
        shows the simulator's rig at its own resolution. None: not known, or the simulator's own."""
        return None

    def make_step(self, cfg: FusewatchConfig) -> Step:
        """The driver's step for this sensor."""
        raise NotImplementedError(f"driver kind {self.kind!r} has no step")

    def problems(self) -> list[str]:
        """What stops this sensor's driver from starting, found without starting it (its files,
        its device): one ``PATH: (what): problem (sensor NAME)`` line each. Checked by ``config
        check`` and before ``fusewatch run`` starts anything."""
        return []

    def absent(self) -> list[str]:
        """Devices this sensor names that are not there now. Not a problem: the driver waits for
        them (health says ``...-unplugged``), but ``config check``, ``doctor`` and ``run`` say so."""
        return []


def missing_file(path: str, what: str, sensor: str) -> str | None:
    """The problem with a file a driver reads, or None when it can be read."""
    p = Path(path)
    if not p.exists():
        return f"{path}: ({what}): no such file (sensor {sensor})"
    if not p.is_file() or not os.access(p, os.R_OK):
        return f"{path}: ({what}): not a readable file (sensor {sensor})"
    return None


def absent_device(path: str, what: str, sensor: str) -> str | None:
    """A device node that is not there (yet): waited for by the driver, reported by the checks."""
    if not os.path.exists(path):
        return f"{path}: ({what}): no such device (sensor {sensor}); the driver waits for it. Is it plugged in? " \
               "`fusewatch devices` lists what is"
    return None


def device_problem(path: str, what: str, sensor: str) -> str | None:
    """The problem with a device node that is there, or None when it can be read and written."""
    if os.path.exists(path) and not os.access(path, os.R_OK | os.W_OK):
        return f"{path}: ({what}): no permission (sensor {sensor}); add the service's user to its group (dialout)"
    return None


@dataclass(frozen=True)
class DriverKind:
    kind: str
    sensor: str | None  # one of SENSOR_CLASSES; None: the spec says (a replay publishes as what it replays)
    spec: type[SensorSpec]
    module: str


@dataclass(frozen=True)
class WorkerKind:
    name: str
    build: Callable[[FusewatchConfig], Step]
    module: str


_DRIVERS: dict[str, DriverKind] = {}
_WORKERS: dict[str, WorkerKind] = {}
_DISCOVERED: set[str] = set()
S = TypeVar("S", bound=type[SensorSpec])
F = TypeVar("F", bound=Callable[["FusewatchConfig"], "Step"])


def driver(sensor: str | None) -> Callable[[S], S]:
    """Register a sensor spec class as a driver kind that publishes on raw/<sensor>/<name>
    (``None``: each configured sensor says, by its ``sensor_class``)."""
    if sensor is not None and sensor not in SENSOR_CLASSES:
        raise ValueError(f"sensor class {sensor!r} is not one of {SENSOR_CLASSES}")

    def deco(cls: S) -> S:
        spec: type[SensorSpec] = cls
        kind = spec.model_fields["kind"].default
        if not isinstance(kind, str):
            raise TypeError(f"{cls.__name__} needs a default for its kind literal")
        _DRIVERS[kind] = DriverKind(kind, sensor, cls, cls.__module__)
        return cls

    return deco


def worker(name: str) -> Callable[[F], F]:
    """Register a worker's step factory under the worker's name (a field of ``Workers``)."""

    def deco(build: F) -> F:
        _WORKERS[name] = WorkerKind(name, build, build.__module__)
        return build

    return deco


def drivers() -> dict[str, DriverKind]:
    """Every driver kind, by kind name: every module under drivers/ is imported once."""
    import drivers as package

    if "drivers" not in _DISCOVERED:  # a driver module imported directly registers itself, not the rest
        for mod in pkgutil.walk_packages(package.__path__, "drivers."):
            importlib.import_module(mod.name)
        _DISCOVERED.add("drivers")
    return _DRIVERS


def workers() -> dict[str, WorkerKind]:
    """Every worker kind, by name: each service/<part>/worker.py is imported once."""
    import service as package

    if "workers" not in _DISCOVERED:
        for mod in pkgutil.iter_modules(package.__path__):
            if mod.ispkg and importlib.util.find_spec(f"service.{mod.name}.worker") is not None:
                importlib.import_module(f"service.{mod.name}.worker")
        _DISCOVERED.add("workers")
    return _WORKERS


def build_step(name: str, cfg: FusewatchConfig) -> Step | None:
    """The step of configured process NAME: an enabled sensor's driver, or an enabled worker."""
    spec = cfg.sensor(name)
    if spec is not None:
        return spec.make_step(cfg)
    if name in cfg.workers_enabled():
        return workers()[name].build(cfg)
    return None
