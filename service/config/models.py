"""The whole configuration and its cross-field checks."""

from pydantic import Field, model_validator

from service.config.base import ConfigModel
from service.config.sensors import SENSOR_CLASS, SensorConfig, default_sensors
from service.config.sim import SimScene
from service.config.workers import DetectWorker, FusionWorker, RadarWorker, Workers
from service.config.zenoh import ZenohSettings


class FusewatchConfig(ConfigModel):
    robot: str = Field("robot1", pattern=r"^[A-Za-z0-9_\-]+$", description="robot name, the second key element")
    zenoh: ZenohSettings = Field(default_factory=ZenohSettings)
    sim: SimScene = Field(default_factory=SimScene)
    sensors: list[SensorConfig] = Field(default_factory=default_sensors)
    workers: Workers = Field(default_factory=Workers)

    @model_validator(mode="after")
    def _checks(self) -> "FusewatchConfig":
        check_sensor_names_unique(self)
        check_workers_name_sensors(self)
        return self

    def sensor(self, name: str) -> SensorConfig | None:
        return next((s for s in self.sensors if s.name == name and s.enabled), None)

    def processes(self) -> list[str]:
        """Names of every process the supervisor starts: enabled drivers, then enabled workers."""
        names = [s.name for s in self.sensors if s.enabled]
        for worker in ("fusion", "radar", "detect"):
            if getattr(self.workers, worker).enabled:
                names.append(worker)
        return names


def check_sensor_names_unique(cfg: FusewatchConfig) -> None:
    seen: set[str] = set()
    for s in cfg.sensors:
        if s.name in seen or s.name in ("fusion", "radar", "detect", "supervisor"):
            raise ValueError(f"sensor name {s.name!r} is used twice or is a worker's name")
        seen.add(s.name)


def check_workers_name_sensors(cfg: FusewatchConfig) -> None:
    def need(worker: str, field: str, name: str, cls: str) -> None:
        s = cfg.sensor(name)
        if s is None:
            raise ValueError(f"workers.{worker}.{field} names sensor {name!r}, which is not configured and enabled")
        if SENSOR_CLASS[s.kind] != cls:
            raise ValueError(f"workers.{worker}.{field} names {name!r}, a {SENSOR_CLASS[s.kind]} sensor, not {cls}")

    if cfg.workers.fusion.enabled:
        need("fusion", "rgbd", cfg.workers.fusion.rgbd, "rgbd")
        if cfg.sensor(cfg.workers.fusion.thermal) is not None:
            need("fusion", "thermal", cfg.workers.fusion.thermal, "thermal")
    if cfg.workers.radar.enabled:
        need("radar", "radar", cfg.workers.radar.radar, "radar")


__all__ = ["DetectWorker", "FusewatchConfig", "FusionWorker", "RadarWorker", "SensorConfig", "SimScene", "Workers", "ZenohSettings"]
