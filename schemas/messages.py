"""Every message that crosses Zenoh (docs/WIRE.md), one pydantic model each.

Units are SI (m, m/s, rad, °C, ns). Camera geometry uses the optical frame (x right, y down,
z forward); published positions use the robot base frame (x forward, y left, z up).
"""

from __future__ import annotations

import functools
import math
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import ConfigDict, Field, model_validator

from schemas.base import ArraySpec, Message, Model, SchemaError

Float = Annotated[float, Field(allow_inf_nan=False)]
Vec2 = tuple[Float, Float]
Vec3 = tuple[Float, Float, Float]
Box = tuple[Float, Float, Float, Float]

U16Image = Annotated[np.ndarray, ArraySpec(("uint16",), (2,))]
F32Image = Annotated[np.ndarray, ArraySpec(("float32",), (2,))]
BGRImage = Annotated[np.ndarray, ArraySpec(("uint8",), (3,))]
AnyImage = Annotated[np.ndarray, ArraySpec(("uint8", "float32"), (2, 3))]
AdcCube = Annotated[np.ndarray, ArraySpec(("complex64", "float32"), (3,))]
F32Vector = Annotated[np.ndarray, ArraySpec(("float32",), (1,))]
F32Points = Annotated[np.ndarray, ArraySpec(("float32",), (2,))]
I64Vector = Annotated[np.ndarray, ArraySpec(("int64",), (1,))]
F64Vector = Annotated[np.ndarray, ArraySpec(("float64",), (1,))]
F64Points = Annotated[np.ndarray, ArraySpec(("float64",), (2,))]


def vec3(v: Any) -> Vec3:
    """Three numbers (a numpy row, a list) as the plain float triple a message field holds."""
    return (float(v[0]), float(v[1]), float(v[2]))


def box4(v: Any) -> Box:
    return (float(v[0]), float(v[1]), float(v[2]), float(v[3]))


def same_size(model: Any, reference: str, *others: str) -> None:
    """Images of one message that must cover the same pixels (depth registered to colour...)."""
    size = getattr(model, reference).shape[:2]
    for name in others:
        img = getattr(model, name)
        if img is not None and img.shape[:2] != size:
            raise ValueError(f"{name} is {img.shape[1]}x{img.shape[0]}, {reference} {size[1]}x{size[0]}: they must match")


class Intrinsics(Model):
    """Pinhole intrinsics of a camera, pixels."""

    fx: Float = Field(gt=0)
    fy: Float = Field(gt=0)
    cx: Float
    cy: Float


ZERO_CELSIUS_K = 273.15  # a radiometric camera's counts are kelvin: °C = counts * kelvin_per_count - 273.15


class ThermalFrame(Message):
    """Raw counts of a thermal camera and the linear radiometric model that turns them into °C."""

    SCHEMA = "ThermalFrame/1"
    counts: U16Image = Field(description="raw counts, uint16 [H, W]")
    celsius_per_count: Float = Field(gt=0, description="°C = counts * celsius_per_count + celsius_offset")
    celsius_offset: Float

    def celsius(self) -> np.ndarray:
        return self.counts.astype(np.float32) * np.float32(self.celsius_per_count) + np.float32(self.celsius_offset)

    @classmethod
    def kelvin(cls, counts: np.ndarray, kelvin_per_count: float) -> ThermalFrame:
        """Counts of a camera that reports kelvin itself (a Lepton's TLinear, an InfiRay's 1/64 K)."""
        return cls(counts=counts, celsius_per_count=kelvin_per_count, celsius_offset=-ZERO_CELSIUS_K)


class KinectDepthModel(Model):
    """Kinect raw 11-bit depth to metres: d = k3 * tan(r / k2 + k1) (the working form of the thermal-RGB-D paper's garbled eq. 1).

    The one home of the Kinect model: the fusion worker decodes with the model each frame
    carries, and the simulated Kinect encodes with its inverse.
    """

    k1: Float = 1.1863
    k2: Float = 2842.5
    k3: Float = 0.1236
    invalid_raw: int = 2047
    max_m: Float = Field(12.0, gt=0, description="readings beyond this are no reading")

    def to_m(self, raw: np.ndarray) -> np.ndarray:
        """Raw values to float32 metres by table lookup; NaN where there was no reading."""
        lut = _kinect_lut(self.k1, self.k2, self.k3, self.invalid_raw, self.max_m)
        result: np.ndarray = lut[np.minimum(raw, lut.size - 1)]
        return result

    def from_m(self, z: np.ndarray) -> np.ndarray:
        """Metres to raw values (float; rounding and the invalid value are the caller's)."""
        return self.k2 * (np.arctan(z / self.k3) - self.k1)


@functools.lru_cache(maxsize=8)
def _kinect_lut(k1: float, k2: float, k3: float, invalid: int, max_m: float) -> np.ndarray:
    raw = np.arange(2048, dtype=np.float64)
    d = k3 * np.tan(raw / k2 + k1)
    d[(raw >= invalid) | (d <= 0) | (d > max_m)] = np.nan
    return d.astype(np.float32)


def mm_to_m(depth: np.ndarray) -> np.ndarray:
    """uint16 millimetres to float32 metres, NaN where there was no reading (0)."""
    d = depth.astype(np.float32)
    d *= np.float32(0.001)
    d[depth == 0] = np.nan
    return d


CAMERA_DETECTIONS = ("people the camera's own detector found in this frame (an OAK's on-device network): float32 "
                     "[N, 5] x, y, w, h (colour pixels), score; absent when the camera has none")


class RGBDFrame(Message):
    """Colour (BGR8) and depth registered to it, as mm or as Kinect raw 11-bit values. A colour
    camera with no depth (a UVC or IP camera) sends no depth at all: ``depth`` is None."""

    SCHEMA = "RGBDFrame/1"
    color: BGRImage = Field(description="BGR8 [H, W, 3]")
    depth: U16Image | None = Field(default=None, description="uint16 [H, W]: mm, or Kinect raw values; 0 = no reading; "
                                                             "absent for a colour-only camera")
    depth_encoding: Literal["mm", "kinect_raw"] = "mm"
    kinect_model: KinectDepthModel | None = None
    intrinsics: Intrinsics
    detections: F32Points | None = Field(default=None, description=CAMERA_DETECTIONS)

    @model_validator(mode="after")
    def _registered(self) -> RGBDFrame:
        same_size(self, "color", "depth")
        return self

    def depth_m(self) -> np.ndarray | None:
        """Depth in metres, float32, NaN where the sensor had no reading (with the frame's own
        model); None for a colour-only camera."""
        if self.depth is None:
            return None
        if self.depth_encoding == "mm":
            return mm_to_m(self.depth)
        return (self.kinect_model or KinectDepthModel()).to_m(self.depth)


class ToFFrame(Message):
    """Depth (float32 m, NaN = no reading) and amplitude of a time-of-flight camera."""

    SCHEMA = "ToFFrame/1"
    depth_m: F32Image
    amplitude: F32Image
    intrinsics: Intrinsics

    @model_validator(mode="after")
    def _aligned(self) -> ToFFrame:
        same_size(self, "depth_m", "amplitude")
        return self


class RadarCube(Message):
    """ADC samples of one FMCW frame [rx, chirp, sample] and the chirp parameters to read them."""

    SCHEMA = "RadarCube/1"
    adc: AdcCube = Field(description="[rx, chirp, sample]: complex64 I/Q, or float32 real IF samples")
    carrier_hz: Float = Field(gt=0, description="start frequency of the chirp")
    bandwidth_hz: Float = Field(gt=0, description="swept bandwidth")
    sample_rate_hz: Float = Field(gt=0)
    chirp_duration_s: Float = Field(gt=0, description="ramp time (samples / sample rate)")
    chirp_period_s: Float = Field(gt=0, description="chirp repetition interval")
    num_tx: int = Field(default=1, ge=1, description="TX antennas time-multiplexed over the chirps")
    rx_positions_lambda: list[Vec2] = Field(
        description="per rx, (horizontal, vertical) antenna position in wavelengths"
    )


class RadarPoints(Message):
    """Points from a radar's on-chip chain (a TI mmWave sensor's detected points)."""

    SCHEMA = "RadarPoints/1"
    xyz_m: F32Points = Field(description="float32 [N, 3], radar frame (x right, y forward, z up, TI convention)")
    radial_velocity_mps: F32Vector
    snr_db: F32Vector
    frame_number: int = 0


class LaserScan(Message):
    """A planar laser scan; ranges in metres, NaN or inf for no return."""

    SCHEMA = "LaserScan/1"
    angle_min_rad: Float
    angle_increment_rad: Float = Field(gt=0)
    range_min_m: Float = Field(ge=0)
    range_max_m: Float = Field(gt=0)
    ranges_m: F32Vector


class FusedFrame(Message):
    """Thermal registered into the RGB frame, depth in metres, and the unified image."""

    SCHEMA = "FusedFrame/1"
    color: BGRImage
    depth_m: F32Image | None = Field(default=None, description="float32 [H, W], NaN = no reading; absent when the camera "
                                                               "has no depth")
    thermal_c: Annotated[np.ndarray, ArraySpec(("float32",), (2,))] | None = Field(
        default=None, description="°C per RGB pixel, NaN outside the thermal field; None when uncalibrated"
    )
    unified: AnyImage | None = None
    unified_form: str = ""
    intrinsics: Intrinsics
    calibration_version: str = ""
    bearing_rad: F32Vector | None = Field(default=None, description="a 360° panorama: the bearing of each column "
                                                                    "(the last column neighbours the first)")
    thermal_stamp_ns: int = 0
    skew_ns: int = Field(default=0, description="thermal capture minus RGB-D capture")
    detections: F32Points | None = Field(default=None, description=CAMERA_DETECTIONS)

    @model_validator(mode="after")
    def _registered(self) -> FusedFrame:
        same_size(self, "color", "depth_m", "thermal_c", "unified")
        return self


class RadarTarget(Model):
    model_config = ConfigDict(allow_inf_nan=False)
    range_m: Float = Field(ge=0)
    radial_velocity_mps: Float
    azimuth_rad: Float
    elevation_rad: Float
    xyz_m: Vec3 = Field(description="radar frame: x right, y forward, z up")
    base_xyz_m: Vec3 | None = Field(default=None, description="base frame, when the radar is calibrated")
    snr_db: Float
    cells: int = Field(ge=1)
    still: bool = Field(default=False, description="found only in the still part (clutter = frame_average): "
                        "changed from frame to frame, not within one, nothing moving beside it: someone standing")
    azimuth_sigma_rad: Float | None = Field(default=None, ge=0, description="how far off the azimuth is (1 sigma) "
                                            "at this SNR, by the radar's noise model (radar.azimuth_noise)")


class RadarTargets(Message):
    SCHEMA = "RadarTargets/1"
    targets: list[RadarTarget]


class RangeDopplerMap(Message):
    """Range-Doppler power in dB (float32 [range, doppler]) for dashboards, at a low rate."""

    SCHEMA = "RangeDopplerMap/1"
    power_db: F32Points
    range_resolution_m: Float = Field(gt=0)
    velocity_resolution_mps: Float = Field(gt=0)


class Person(Model):
    """One tracked person; the product's output (docs/WIRE.md, Person). None means unknown."""

    id: int = Field(ge=0, description="stable track id")
    stamp_ns: int = Field(ge=0)
    bbox: Box | None = Field(description="[x, y, w, h] in RGB image pixels; null on a rig with no camera (radar alone)")
    confidence: Float = Field(ge=0, le=1)
    sources: list[str] = Field(default_factory=list, description="sensors that saw this person")
    distance_m: Float | None = Field(default=None, description="range from the RGB-D camera to the body surface")
    position_m: Vec3 | None = Field(default=None, description="that surface point, base frame")
    temperature_c: Float | None = Field(default=None, description="skin surface temperature")
    temperature_pixels: int = Field(default=0, ge=0)
    velocity_mps: Vec2 | None = Field(default=None, description="[vx, vy] on the ground, base frame")
    speed_mps: Float | None = None
    heading_rad: Float | None = Field(default=None, description="atan2(vy, vx)")
    image_velocity_pxps: Vec2 | None = None
    radial_velocity_mps: Float | None = None
    bearing_rad: Float | None = Field(default=None, description="direction to the person from the camera, about the "
                                                                "vertical (a panorama's column; atan2(y, x) of position)")
    age_s: Float = Field(default=0.0, ge=0)
    degraded: list[str] = Field(default_factory=list, description="expected sources that were stale or missing")


class People(Message):
    SCHEMA = "People/1"
    people: list[Person]


class Obstacle(Model):
    id: int
    center_m: Vec2 = Field(description="map frame (or base frame when no pose is known)")
    radius_m: Float = Field(gt=0)
    velocity_mps: Vec2 | None = None


class Obstacles(Message):
    """People as circular virtual obstacles for other robots' planners."""

    SCHEMA = "Obstacles/1"
    frame: str = "base"
    obstacles: list[Obstacle]
    robot_pose: tuple[Float, Float, Float] | None = Field(
        None, description="x, y, yaw of the robot in the map frame, when known (its localisation, or map_pose)")


class RobotPose(Message):
    """Where the robot is in the map (from its localisation: a ROS 2 robot's /amcl_pose or TF):
    obstacles are then placed in the map frame as it moves."""

    SCHEMA = "RobotPose/1"
    frame: str = "map"
    x_m: Float
    y_m: Float
    yaw_rad: Float


class FleetSighting(Model):
    """One robot's view of a fleet person: its own track id, where it places them and when."""

    robot: str
    id: int = Field(ge=0, description="the robot's track id")
    stamp_ns: int = Field(ge=0)


class FleetPerson(Model):
    """A person of the fleet's view: one id however many robots see them (docs/WIRE.md, Fleet)."""

    id: int = Field(ge=0, description="the fleet's id, stable while any robot keeps seeing them")
    position_m: Vec2 = Field(description="map frame: the mean of what the robots that see them say")
    velocity_mps: Vec2 | None = None
    temperature_c: Float | None = None
    confidence: Float = Field(ge=0, le=1)
    seen_by: list[FleetSighting]
    zones: list[str] = Field(default_factory=list, description="the zones they are in")
    last_seen_ns: int = Field(ge=0)


class FleetRobot(Model):
    robot: str
    status: Literal["live", "stale", "gone"] = Field(description="gone: its liveliness token went")
    last_seen_ns: int = Field(0, ge=0, description="its last people or obstacles message")
    pose: tuple[Float, Float, Float] | None = Field(None, description="x, y, yaw in the map, when it reports one")
    people: int = Field(0, ge=0, description="people in its last message")
    degraded: list[str] = Field(default_factory=list, description="its processes' degraded conditions")


class FleetPeople(Message):
    """The fleet's people now, every robot, and the count of people in each zone."""

    SCHEMA = "FleetPeople/1"
    people: list[FleetPerson]
    robots: list[FleetRobot]
    zones: dict[str, int] = Field(default_factory=dict)


class FleetRecord(Model):
    """One stored sighting: a robot saw fleet person ``fleet_id`` (its track ``id``) there then."""

    stamp_ns: int
    robot: str
    id: int
    fleet_id: int
    position_m: Vec2
    velocity_mps: Vec2 | None = None
    temperature_c: Float | None = None


class FleetHistory(Message):
    """A ``fusewatch/fleet/q/history`` answer: the stored sightings asked for, oldest first, by
    column (an hour of one robot is 100,000 sightings: as records, 70 ms to make and 95 ms to
    read; as arrays, a few). ``records()`` gives them one by one."""

    SCHEMA = "FleetHistory/2"
    stamp_ns: I64Vector = Field(description="int64 [N], ns since the epoch")
    robots: list[str] = Field(default_factory=list, description="the robots named in ``robot``, once each")
    robot: I64Vector = Field(description="int64 [N], each sighting's robot as an index into ``robots``")
    id: I64Vector = Field(description="int64 [N], the robot's track id")
    fleet_id: I64Vector = Field(description="int64 [N]")
    position_m: F64Points = Field(description="float64 [N, 2], the map frame")
    velocity_mps: F64Points = Field(description="float64 [N, 2], NaN where unknown")
    temperature_c: F64Vector = Field(description="float64 [N], NaN where unknown")
    truncated: bool = Field(False, description="more matched than the limit")

    @model_validator(mode="after")
    def _columns(self) -> FleetHistory:
        n = self.stamp_ns.shape[0]
        for name in ("robot", "id", "fleet_id", "position_m", "velocity_mps", "temperature_c"):
            col = getattr(self, name)
            if col.shape[0] != n or (col.ndim == 2 and col.shape[1] != 2):
                raise ValueError(f"{name} has shape {list(col.shape)} for {n} sightings")
        if n and (self.robot.min() < 0 or self.robot.max() >= len(self.robots)):
            raise ValueError(f"robot indexes reach outside the {len(self.robots)} robots named")
        return self

    @classmethod
    def of(cls, rows: list[tuple[Any, ...]], truncated: bool = False) -> FleetHistory:
        """From rows of (stamp_ns, robot, id, fleet_id, x, y, vx, vy, temperature_c), None where unknown."""
        table = np.array(rows, dtype=object).reshape(-1, 9)
        robots, robot = np.unique(table[:, 1].astype(str), return_inverse=True)
        num = table[:, 4:9]
        num = np.where(num == None, np.nan, num).astype(np.float64)  # noqa: E711 - elementwise: unknown is NaN
        ints = table[:, [0, 2, 3]].astype(np.int64)
        return cls(stamp_ns=ints[:, 0].copy(), robots=[str(r) for r in robots], robot=robot.astype(np.int64).reshape(-1),
                   id=ints[:, 1].copy(), fleet_id=ints[:, 2].copy(), position_m=num[:, 0:2].copy(),
                   velocity_mps=num[:, 2:4].copy(), temperature_c=num[:, 4].copy(), truncated=truncated)

    def records(self) -> list[FleetRecord]:
        """The sightings one by one (for a few: for many, read the columns)."""
        out = []
        for k in range(self.stamp_ns.shape[0]):
            v, t = self.velocity_mps[k], float(self.temperature_c[k])
            x, y = (float(c) for c in self.position_m[k])
            out.append(FleetRecord(stamp_ns=int(self.stamp_ns[k]), robot=self.robots[int(self.robot[k])],
                                   id=int(self.id[k]), fleet_id=int(self.fleet_id[k]), position_m=(x, y),
                                   velocity_mps=None if np.isnan(v).any() else (float(v[0]), float(v[1])),
                                   temperature_c=None if math.isnan(t) else t))
        return out


class ZoneMinute(Model):
    minute_ns: int = Field(ge=0, description="the minute's start, ns since the epoch")
    zone: str
    people: int = Field(ge=0, description="fleet people in the zone at any time in that minute")


class ZoneMinutes(Message):
    """A ``fusewatch/fleet/q/zones`` answer: people per zone per minute, oldest first."""

    SCHEMA = "ZoneMinutes/1"
    minutes: list[ZoneMinute]


class ZoneEvent(Message):
    """Someone entered or left a zone (``fusewatch/fleet/events``)."""

    SCHEMA = "ZoneEvent/1"
    zone: str
    person: int = Field(ge=0, description="the fleet person's id")
    kind: Literal["entered", "left"]
    stamp_ns: int = Field(ge=0)


class Terrain(Message):
    """Vegetation from visual + far-IR (thresholded region fusion of MNDVI and thermal regions)."""

    SCHEMA = "Terrain/2"
    vegetation_fraction: Float = Field(ge=0, le=1, description="share of the view that is vegetation (TRF)")
    index_fraction: Float = Field(default=0.0, ge=0, le=1, description="share the vegetation index alone marks")
    warm_fraction: Float = Field(ge=0, le=1, description="share in the warmest thermal class (sun-warmed solid surfaces)")
    cold_fraction: Float = Field(default=0.0, ge=0, le=1, description="share in the coldest thermal class (sky)")
    thresholds: list[int] = Field(default_factory=list, description="the IR image's region thresholds (0-255)")
    mask_png: bytes | None = Field(default=None, description="vegetation mask as a PNG (0 / 255), the panorama's or the "
                                                             "camera's pixels")
    panorama: bool = Field(default=False, description="the mask is a 360° panorama: columns are bearing")
    sector_bearing_deg: list[Float] = Field(default_factory=list, description="centre bearing of each sector (panorama)")
    sector_passable: list[Float] = Field(default_factory=list, description="per sector, the share of what stands at "
                                                                           "the robot's height that is vegetation or open")


class TruthPerson(Model):
    id: int
    distance_m: Float
    position_m: Vec3
    temperature_c: Float
    velocity_mps: Vec2
    visible: bool = Field(description="in the RGB-D field of view and not fully occluded")
    visible_fraction: Float = Field(default=0.0, ge=0, le=1, description="share of the body not hidden by others")
    boxes: dict[str, Box] = Field(default_factory=dict, description="sensor name -> [x, y, w, h]")


class SimTruth(Message):
    """Ground truth of a simulated scene at one RGB-D frame's stamp."""

    SCHEMA = "SimTruth/1"
    scenario: str = "default"
    people: list[TruthPerson]
    calibrations: dict[str, dict[str, float]] = Field(default_factory=dict)


class StageLatency(Model):
    p50_ms: Float
    p99_ms: Float
    count: int = Field(ge=0)


class Health(Message):
    """What a process says about itself once a second."""

    SCHEMA = "Health/1"
    process: str
    pid: int = 0
    alive: bool = True
    uptime_s: Float = 0.0
    status: Literal["ok", "degraded", "error", "stopping"] = "ok"
    degraded: list[str] = Field(default_factory=list)
    rates_in_hz: dict[str, Float] = Field(default_factory=dict)
    rates_out_hz: dict[str, Float] = Field(default_factory=dict)
    received: dict[str, int] = Field(default_factory=dict)
    published: dict[str, int] = Field(default_factory=dict)
    drops: dict[str, int] = Field(default_factory=dict)
    decode_errors: dict[str, int] = Field(default_factory=dict)
    latency_ms: dict[str, StageLatency] = Field(default_factory=dict)
    info: dict[str, Float | int | str] = Field(default_factory=dict)
    last_error: str | None = None


class ConfigSnapshot(Message):
    """The running configuration, as served on ``q/config`` (no secrets are kept in it)."""

    SCHEMA = "ConfigSnapshot/1"
    config: dict[str, Any]


class Calibration(Message):
    """A rig calibration as served on ``q/calibration``: the file's contents, by section."""

    SCHEMA = "Calibration/1"
    version: str
    path: str = ""
    sections: dict[str, Any]


MESSAGES: dict[str, type[Message]] = {
    cls.SCHEMA: cls
    for cls in (
        ThermalFrame,
        RGBDFrame,
        ToFFrame,
        RadarCube,
        RadarPoints,
        LaserScan,
        FusedFrame,
        RadarTargets,
        RangeDopplerMap,
        People,
        Obstacles,
        RobotPose,
        FleetPeople,
        FleetHistory,
        ZoneEvent,
        ZoneMinutes,
        Terrain,
        SimTruth,
        Health,
        ConfigSnapshot,
        Calibration,
    )
}


def message_class(schema: str) -> type[Message]:
    try:
        return MESSAGES[schema]
    except (KeyError, TypeError):
        raise SchemaError(f"unknown schema {schema!r}") from None
