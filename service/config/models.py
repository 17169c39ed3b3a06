"""The whole configuration and its cross-field checks."""

import functools
import operator
from typing import Annotated, Any

from pydantic import Field, SerializeAsAny, TypeAdapter, field_validator, model_validator

from service.config.base import ConfigModel
from service.config.fleet import FleetSettings
from service.config.kinds import SensorSpec, drivers
from service.config.ros2 import Ros2Settings
from service.config.sim import SimScene
from service.config.supervisor import SupervisorSettings
from service.config.workers import DetectWorker, FusionWorker, RadarWorker, Workers, WorkerSection
from service.config.zenoh import ZenohSettings
from service.graph import build_graph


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
PROCESS_NAMES_TAKEN = ("supervisor", SIM_PROCESS, "ros2")


def default_sensors() -> list[SensorSpec]:
    return [drivers()[d["kind"]].spec.model_validate(d) for d in DEFAULT_SENSORS]


class FusewatchConfig(ConfigModel):
    robot: str = Field("robot1", pattern=r"^[A-Za-z0-9_\-]+$", description="robot name, the second key element")
    zenoh: ZenohSettings = Field(default_factory=ZenohSettings)
    sim: SimScene = Field(default_factory=SimScene)
    sensors: list[SerializeAsAny[SensorSpec]] = Field(default_factory=lambda: default_sensors())
    workers: Workers = Field(default_factory=Workers)
    supervisor: SupervisorSettings = Field(default_factory=SupervisorSettings)
    ros2: Ros2Settings = Field(default_factory=Ros2Settings)
    fleet: FleetSettings = Field(default_factory=FleetSettings)

    @field_validator("sensors", mode="before")
    @classmethod
    def _sensor_kinds(cls, value: Any) -> Any:
        return sensor_list().validate_python(value)

    @model_validator(mode="after")
    def _checks(self) -> "FusewatchConfig":
        check_sensor_names_unique(self)
        check_graph(self)
        check_required_processes(self)
        check_ros_router(self)
        if self.robot == self.fleet.name:
            raise ValueError(f"robot: {self.robot!r} is the fleet's name (fleet.name): the fleet publishes under it")
        return self

    def worker_sections(self) -> dict[str, tuple[str, WorkerSection]]:
        """Every process that is not a driver, by name: its section's place and the section.
        The workers of ``[workers]``, then the ROS 2 process (``[ros2]``), which reads what they publish."""
        found = {name: (f"workers.{name}", getattr(self.workers, name)) for name in type(self.workers).model_fields}
        found["ros2"] = ("ros2", self.ros2)
        return found

    def workers_enabled(self) -> list[str]:
        """Names of the enabled non-driver processes, in the order they start (upstream first)."""
        return [name for name, (_, section) in self.worker_sections().items() if section.enabled]

    def sensor(self, name: str) -> SensorSpec | None:
        return next((s for s in self.sensors if s.name == name and s.enabled), None)

    def processes(self) -> list[str]:
        """Names of every process the supervisor starts: enabled drivers, then enabled workers."""
        return [s.name for s in self.sensors if s.enabled] + self.workers_enabled()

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


def check_graph(cfg: FusewatchConfig) -> None:
    """Every input has a producer of a type it takes, and no key has two: from the graph of the
    processes' own declarations (a worker waiting for a key nobody publishes would wait for ever)."""
    problems = build_graph(cfg).problems()
    if problems:
        raise ValueError(problems[0])


def check_ros_router(cfg: FusewatchConfig) -> None:
    """rmw_zenohd and fusewatch's supervisor would both listen on 7447, the port of each's
    default: with ROS 2 on, fusewatch listens elsewhere (README, "ROS 2")."""
    if not cfg.ros2.enabled:
        return
    ports = {ep.rsplit(":", 1)[-1] for ep in cfg.ros2.router}
    for ep in cfg.zenoh.listen:
        if ep.rsplit(":", 1)[-1] in ports:
            raise ValueError(f"zenoh.listen: {ep} takes the port of the ROS 2 router ros2.router ({', '.join(cfg.ros2.router)}); "
                             "rmw_zenohd listens there: give fusewatch another, e.g. listen = [\"tcp/127.0.0.1:7448\"]")


def check_required_processes(cfg: FusewatchConfig) -> None:
    names = set(cfg.processes()) | set(cfg.process_groups())
    unknown = [n for n in cfg.supervisor.required or [] if n not in names]
    if unknown:
        raise ValueError(f"supervisor.required: names {unknown}, which are not enabled processes ({sorted(names)})")


__all__ = ["DetectWorker", "FusewatchConfig", "FusionWorker", "RadarWorker", "SimScene", "Workers", "ZenohSettings"]
