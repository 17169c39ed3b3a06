"""The whole configuration and its cross-field checks."""

import functools
import operator
from typing import Annotated, Any

from pydantic import Field, SerializeAsAny, TypeAdapter, field_validator, model_validator

from service.config.base import ConfigModel
from service.config.kinds import SensorSpec, drivers
from service.config.sim import SimScene
from service.config.supervisor import SupervisorSettings
from service.config.workers import DetectWorker, FusionWorker, RadarWorker, Workers
from service.config.zenoh import ZenohSettings


@functools.cache
def sensor_list() -> TypeAdapter[list[SensorSpec]]:
    """``[[sensors]]``: one config class per driver kind, told apart by ``kind``. Built on first use,
    not at import: the driver modules the registry imports import configuration modules too."""
    union = functools.reduce(operator.or_, (k.spec for k in drivers().values()))
    return TypeAdapter(list[Annotated[union, Field(discriminator="kind")]])  # type: ignore[valid-type]


# The default robot: every simulated sensor (the simulated scene runs with no hardware).
# The default run: thermal + RGB-D, with radar and laser helping. No ToF camera: nothing in this
# run reads one (the tof-radar rig, deploy/rigs/tof-radar.toml, does), and an idle process costs.
DEFAULT_SENSORS: list[dict[str, Any]] = [
    {"kind": "sim_rgbd", "name": "rgbd0"},
    {"kind": "sim_thermal", "name": "thermal0"},
    {"kind": "sim_radar", "name": "radar0"},
    {"kind": "sim_laser", "name": "laser0"},
]
SIM_PROCESS = "sim"  # the process the simulated sensors share (sim.one_process)
PROCESS_NAMES_TAKEN = ("supervisor", SIM_PROCESS)


def default_sensors() -> list[SensorSpec]:
    return [drivers()[d["kind"]].spec.model_validate(d) for d in DEFAULT_SENSORS]


class FusewatchConfig(ConfigModel):
    robot: str = Field("robot1", pattern=r"^[A-Za-z0-9_\-]+$", description="robot name, the second key element")
    zenoh: ZenohSettings = Field(default_factory=ZenohSettings)
    sim: SimScene = Field(default_factory=SimScene)
    sensors: list[SerializeAsAny[SensorSpec]] = Field(default_factory=lambda: default_sensors())
    workers: Workers = Field(default_factory=Workers)
    supervisor: SupervisorSettings = Field(default_factory=SupervisorSettings)

    @field_validator("sensors", mode="before")
    @classmethod
    def _sensor_kinds(cls, value: Any) -> Any:
        return sensor_list().validate_python(value)

    @model_validator(mode="after")
    def _checks(self) -> "FusewatchConfig":
        check_sensor_names_unique(self)
        check_workers_name_sensors(self)
        check_inputs_produced(self)
        check_required_processes(self)
        return self

    def sensor(self, name: str) -> SensorSpec | None:
        return next((s for s in self.sensors if s.name == name and s.enabled), None)

    def processes(self) -> list[str]:
        """Names of every process the supervisor starts: enabled drivers, then enabled workers."""
        return [s.name for s in self.sensors if s.enabled] + self.workers.enabled()

    def process_groups(self) -> dict[str, list[str]]:
        """The operating-system processes the supervisor starts, each with the processes of
        ``processes()`` it runs: one each, but the simulated sensors together in 'sim' when
        ``sim.one_process`` (and there are two or more)."""
        sims = [s.name for s in self.sensors if s.enabled and s.simulated] if self.sim.one_process else []
        groups: dict[str, list[str]] = {}
        for name in self.processes():
            if len(sims) > 1 and name in sims:
                groups.setdefault(SIM_PROCESS, []).append(name)
            else:
                groups[name] = [name]
        return groups


def check_sensor_names_unique(cfg: FusewatchConfig) -> None:
    seen: set[str] = set()
    for s in cfg.sensors:
        if s.name in seen or s.name in Workers.model_fields or s.name in PROCESS_NAMES_TAKEN:
            raise ValueError(f"sensors: name {s.name!r} is used twice or is a worker's name")
        seen.add(s.name)


def check_workers_name_sensors(cfg: FusewatchConfig) -> None:
    def need(worker: str, field: str, name: str, cls: str) -> None:
        s = cfg.sensor(name)
        if s is None:
            raise ValueError(f"workers.{worker}.{field}: names sensor {name!r}, which is not configured and enabled")
        if s.sensor_class != cls:
            raise ValueError(f"workers.{worker}.{field}: names {name!r}, a {s.sensor_class} sensor, not {cls}")

    if cfg.workers.fusion.enabled:
        need("fusion", "rgbd", cfg.workers.fusion.rgbd, "rgbd")
        if cfg.sensor(cfg.workers.fusion.thermal) is not None:
            need("fusion", "thermal", cfg.workers.fusion.thermal, "thermal")
    if cfg.workers.tof.enabled:
        need("tof", "tof", cfg.workers.tof.tof, "tof")
    if cfg.workers.radar.enabled:
        need("radar", "radar", cfg.workers.radar.radar, "radar")
    t = cfg.workers.terrain
    if t.enabled and t.source == "raw":
        need("terrain", "color", t.color, "rgbd")
        need("terrain", "thermal", t.thermal, "thermal")
    if cfg.workers.detect.enabled and cfg.workers.detect.laser:
        need("detect", "laser", cfg.workers.detect.laser, "laser")


def check_inputs_produced(cfg: FusewatchConfig) -> None:
    """A worker whose inputs no enabled process publishes would wait for ever: say so at start."""
    t = cfg.workers.terrain
    if t.enabled and t.source == "fused" and not (cfg.workers.fusion.enabled and cfg.workers.fusion.rgbd == t.fused):
        raise ValueError(f"workers.terrain.fused: reads fused/{t.fused}, which workers.fusion does not publish "
                         "(enable it with rgbd = the same name, or use source = \"raw\")")
    d = cfg.workers.detect
    if not d.enabled:
        return
    if d.detector == "radar":
        if not cfg.workers.radar.enabled:
            raise ValueError("workers.detect.detector = \"radar\": reads radar/targets, which only workers.radar publishes, "
                             "and it is disabled")
        return
    if d.frames is not None and d.frames == cfg.workers.tof.tof:
        if not cfg.workers.tof.enabled:
            raise ValueError(f"workers.detect.frames: reads fused/{d.frames}, which only workers.tof publishes, "
                             "and it is disabled")
    elif d.frames is not None and d.frames == t.color and t.source == "raw":
        if not (t.enabled and t.publish_panorama and t.color_omni is not None):
            raise ValueError(f"workers.detect.frames: reads fused/{d.frames}, the panorama workers.terrain publishes "
                             "only when enabled with color_omni set and publish_panorama = true")
    elif not cfg.workers.fusion.enabled:
        raise ValueError(f"workers.detect: reads fused/{cfg.workers.fusion.rgbd}, which only workers.fusion publishes, "
                         "and it is disabled (enable it, or disable workers.detect)")
    if d.radar_targets and not cfg.workers.radar.enabled:
        raise ValueError("workers.detect.radar_targets: reads radar/targets, which only workers.radar publishes, "
                         "and it is disabled (set radar_targets = false, or enable workers.radar)")


def check_required_processes(cfg: FusewatchConfig) -> None:
    names = set(cfg.processes()) | set(cfg.process_groups())
    unknown = [n for n in cfg.supervisor.required or [] if n not in names]
    if unknown:
        raise ValueError(f"supervisor.required: names {unknown}, which are not enabled processes ({sorted(names)})")


__all__ = ["DetectWorker", "FusewatchConfig", "FusionWorker", "RadarWorker", "SimScene", "Workers", "ZenohSettings"]
