"""One config class per driver kind, discriminated on ``kind``."""

from typing import Annotated, Literal, Union

from pydantic import Field

from service.config.base import ConfigModel


class _Sensor(ConfigModel):
    name: str = Field(pattern=r"^[A-Za-z0-9_\-]+$", description="sensor id: the last key element and process name")
    enabled: bool = True


class SimRGBD(_Sensor):
    kind: Literal["sim_rgbd"] = "sim_rgbd"
    rate_hz: float = Field(30.0, gt=0, le=120)
    depth_encoding: Literal["mm", "kinect_raw"] = "mm"
    jitter_ms: float = Field(1.0, ge=0, le=50, description="capture clock jitter")
    publish_truth: bool = Field(True, description="publish sim/truth for every frame")


class SimThermal(_Sensor):
    kind: Literal["sim_thermal"] = "sim_thermal"
    rate_hz: float = Field(8.7, gt=0, le=60)
    jitter_ms: float = Field(2.0, ge=0, le=50)


class SimRadar(_Sensor):
    kind: Literal["sim_radar"] = "sim_radar"
    rate_hz: float = Field(20.0, gt=0, le=100)
    jitter_ms: float = Field(1.0, ge=0, le=50)
    noise_db: float = Field(0.0, description="noise floor relative to the default")


class SimToF(_Sensor):
    kind: Literal["sim_tof"] = "sim_tof"
    rate_hz: float = Field(35.0, gt=0, le=120)
    jitter_ms: float = Field(1.0, ge=0, le=50)


class SimLaser(_Sensor):
    kind: Literal["sim_laser"] = "sim_laser"
    rate_hz: float = Field(10.0, gt=0, le=100)
    jitter_ms: float = Field(1.0, ge=0, le=50)


class TIMmWave(_Sensor):
    """A TI mmWave sensor (IWR1443, IWR6843 ...) over its two serial ports."""

    kind: Literal["ti_mmwave"] = "ti_mmwave"
    cli_port: str = Field(description="CLI UART, e.g. /dev/ttyACM0")
    data_port: str = Field(description="data UART, e.g. /dev/ttyACM1")
    cli_baud: int = Field(115200, gt=0)
    data_baud: int = Field(921600, gt=0)
    cfg_file: str | None = Field(None, description="chirp .cfg sent to the CLI port at start")


class RadarCubeFile(_Sensor):
    """ADC recordings: interleaved I/Q files with a parameter file, replayed as RadarCube."""

    kind: Literal["radar_cube_file"] = "radar_cube_file"
    path: str
    rate_hz: float = Field(10.0, gt=0)
    loop: bool = True


SensorConfig = Annotated[
    Union[SimRGBD, SimThermal, SimRadar, SimToF, SimLaser, TIMmWave, RadarCubeFile],
    Field(discriminator="kind"),
]

# The sensor class (DESIGN.md key element) each driver kind publishes as.
SENSOR_CLASS = {
    "sim_rgbd": "rgbd",
    "sim_thermal": "thermal",
    "sim_radar": "radar",
    "sim_tof": "tof",
    "sim_laser": "laser",
    "ti_mmwave": "radar",
    "radar_cube_file": "radar",
}


def default_sensors() -> list[SensorConfig]:
    return [
        SimRGBD(name="rgbd0"),
        SimThermal(name="thermal0"),
        SimRadar(name="radar0"),
        SimToF(name="tof0"),
        SimLaser(name="laser0"),
    ]
