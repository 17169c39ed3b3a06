"""Each worker's section of ``[workers]``: its parameters, and what it reads and writes (``ports``).

A section's ``ports(cfg)`` is the one declaration of the worker's wiring: its step takes its
``inputs`` and ``outputs`` from it, and the dataflow graph (service/graph.py) is built from it
without building the step (no model loaded, no device opened).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Literal

import numpy as np
from pydantic import Field, ValidationInfo, field_validator, model_validator

from schemas import (
    FusedFrame,
    LaserScan,
    Obstacles,
    People,
    RadarCube,
    RadarPoints,
    RadarTargets,
    RangeDopplerMap,
    RGBDFrame,
    Terrain,
    ThermalFrame,
    ToFFrame,
)
from service import keys
from service.config.base import ConfigModel
from service.runtime.step import Input, Output, Ports

if TYPE_CHECKING:
    from service.config.models import FusewatchConfig


class WorkerSection(ConfigModel):
    """What every worker's section has: whether it runs, and what it reads and writes."""

    enabled: bool = True

    def ports(self, cfg: FusewatchConfig) -> Ports:
        raise NotImplementedError


class FusionWorker(WorkerSection):
    rgbd: str = Field("rgbd0", description="RGB-D sensor name")
    thermal: str = Field("thermal0", description="thermal sensor name")
    calibration: str | None = Field(None, description="calibration file written by `fusewatch calibrate thermal`")
    sim_truth_calibration: bool = Field(
        True, description="with a simulated thermal camera and no file, use the simulator's true rig")
    # The newest thermal frame is up to one thermal period old when an RGB-D frame arrives (the
    # fusion worker does not hold frames back to wait for the next): 130 ms covers an 8 Hz camera,
    # and the pairing never allows less than the thermal camera's measured period.
    max_skew_ms: float = Field(130.0, gt=0, le=1000,
                               description="largest RGB-D/thermal capture skew to pair (at least one thermal period)")
    unified: str = Field("gray:0.3", description="unified image form, e.g. gray:0.3, color:0.5, rgbdt, rgbt, none")
    stale_after_s: float = Field(1.0, gt=0, le=30, description="an input quiet for this long is degraded")

    def calibrated(self, cfg: FusewatchConfig) -> bool:
        """Whether thermal can be registered: a calibration file, or the simulator's true rig."""
        return bool(self.calibration) or self.uses_sim_rig(cfg)

    def uses_sim_rig(self, cfg: FusewatchConfig) -> bool:
        thermal = cfg.sensor(self.thermal)
        return not self.calibration and thermal is not None and thermal.shows_sim_rig and self.sim_truth_calibration

    def wiring(self, calibrated: bool) -> Ports:
        rgbd = Input(keys.raw("rgbd", self.rgbd), (RGBDFrame,), depth=2, source="rgbd", stale_after_s=self.stale_after_s,
                     field="rgbd")
        # thermal is read (and watched) only when it can be registered; RGB-D alone is fused without it
        thermal = Input(keys.raw("thermal", self.thermal), (ThermalFrame,), depth=4, source="thermal",
                        stale_after_s=self.stale_after_s, optional=True, field="thermal")
        return Ports((rgbd, thermal) if calibrated else (rgbd,), (Output(keys.fused(self.rgbd), FusedFrame),))

    def ports(self, cfg: FusewatchConfig) -> Ports:
        return self.wiring(self.calibrated(cfg))

    @field_validator("unified")
    @classmethod
    def _known_form(cls, v: str) -> str:
        from service.config.forms import parse_form

        parse_form(v)
        return v


class LevelMount(ConfigModel):
    """Where a sensor mounted level sits on the robot (base frame) and its yaw: the radar (from its
    calibration), the laser (``workers.detect.laser_mount``). A camera, which may pitch, has a
    CameraMount; both become a CameraPose through ``CameraPose.of``."""

    x_m: float = 0.0
    y_m: float = 0.0
    z_m: float = 1.0
    yaw_rad: float = 0.0


class AzimuthNoise(ConfigModel):
    """How far off a radar's azimuth is (1 sigma) at a target's SNR: ``sigma_rad`` at ``at_db``,
    twice that each ``doubles_db`` fainter, kept within ``min_rad``-``max_rad``. The defaults are
    the simulated 2x2 array's (both rows), measured against the simulator's truth: moving targets
    of seeds 1-6, 0.046 rad RMS at 30-35 dB, 0.097 under 20 dB, 0.024 over 40. The tracker weighs
    a target's place across the line of sight by it; an array with more elements (TI's 12 virtual
    antennas) is sharper and may say so here.

    Where the array has a 2x2 square of elements (the simulated one does; the BGT60's L of three
    and TI's on-chip points do not), a cube's target says more than its SNR: how far its echo is
    from one plane wave (the chain's wave_residual, r). The sigma is then ``floor_rad`` +
    ``spread_rad`` (1 - exp(-r / ``residual_scale``)), measured the same way (seeds 1-4, moving
    targets, by tenths of r: 0.012 rad RMS at r 0.006, 0.035 at 0.026, 0.054 at 0.045, 0.079 at
    0.095, 0.101 at 0.185)."""

    sigma_rad: float = Field(0.046, gt=0, le=1.0)
    at_db: float = Field(30.0, ge=-20, le=80)
    doubles_db: float = Field(10.0, gt=0, le=60)
    min_rad: float = Field(0.01, gt=0, le=1.0)
    max_rad: float = Field(0.15, gt=0, le=1.6)
    floor_rad: float = Field(0.006, gt=0, le=1.0)
    spread_rad: float = Field(0.11, ge=0, le=1.6)
    residual_scale: float = Field(0.09, gt=0, le=1.0)

    @model_validator(mode="after")
    def _ordered(self) -> AzimuthNoise:
        if self.min_rad > self.max_rad:
            raise ValueError(f"min_rad ({self.min_rad}) must not be above max_rad ({self.max_rad})")
        return self

    def at(self, snr_db: np.ndarray) -> np.ndarray:
        """The azimuth's sigma (rad) at each SNR (dB)."""
        sigma = self.sigma_rad * 2.0 ** ((self.at_db - np.asarray(snr_db, float)) / self.doubles_db)
        result: np.ndarray = np.clip(sigma, self.min_rad, self.max_rad)
        return result

    def from_residual(self, residual: np.ndarray) -> np.ndarray:
        """The azimuth's sigma (rad) of each echo that far (0..1) from one plane wave."""
        result: np.ndarray = self.floor_rad + self.spread_rad * (1.0 - np.exp(-np.asarray(residual, float) / self.residual_scale))
        return result


class RadarWorker(WorkerSection):
    radar: str = Field("radar0", description="radar sensor name")
    cfar: Literal["peaks", "ca1d", "ca2d", "os2d"] = Field(
        "peaks", description="peaks: local maxima over the noise floor; ca1d: the paper's CA-CFAR on the range profile")
    guard_cells: int = Field(2, ge=0, le=16)
    training_cells: int = Field(8, ge=1, le=64)
    threshold_db: float = Field(15.0, gt=0, le=40)
    eps_m: float = Field(0.35, gt=0, le=5, description="DBSCAN neighbourhood")
    min_samples: int = Field(1, ge=1, le=32, description="DBSCAN core size")
    clutter: Literal["chirp_mean", "frame_average", "none"] = Field(
        "chirp_mean", description="static clutter removal: the mean over a frame's chirps; frame_average also finds "
                                  "what changes in that mean against a slow average over frames (people standing "
                                  "still, by their breathing) at zero Doppler; none keeps static targets (corner "
                                  "reflectors)")
    mount: LevelMount = Field(default_factory=LevelMount)
    azimuth_noise: AzimuthNoise = Field(default_factory=AzimuthNoise)
    angle_method: Literal["capon", "bartlett"] = "capon"
    max_range_m: float = Field(4.5, gt=0, le=100)
    rdmap_every: int = Field(10, ge=0, description="publish the range-Doppler map every Nth frame; 0 = never")
    stale_after_s: float = Field(1.0, gt=0, le=30, description="the radar quiet for this long is degraded")

    def ports(self, cfg: FusewatchConfig) -> Ports:
        return self.wiring()

    def wiring(self) -> Ports:
        return Ports((Input(keys.raw("radar", self.radar), (RadarCube, RadarPoints), depth=2, source="radar",
                            stale_after_s=self.stale_after_s, field="radar"),),
                     (Output(keys.RADAR_TARGETS, RadarTargets), Output(keys.RADAR_RDMAP, RangeDopplerMap)))


class CameraMount(ConfigModel):
    """Where the RGB-D camera sits on the robot (base frame); from the rig calibration."""

    x_m: float = 0.0
    y_m: float = 0.0
    height_m: float = Field(1.0, ge=0, le=10)
    pitch_rad: float = Field(0.0, ge=-1.6, le=1.6, description="positive looks down")
    yaw_rad: float = 0.0


class MapPose(ConfigModel):
    x_m: float = 0.0
    y_m: float = 0.0
    yaw_rad: float = 0.0


class DetectWorker(WorkerSection):
    detector: Literal["thermal", "onnx", "hog", "late", "depth", "radar", "camera"] = Field(
        "thermal", description="thermal, onnx, hog or late (on the fused frame); depth: upright person-sized clusters "
                               "in front of the background (no weights; the tof-radar rig); radar: people from "
                               "radar/targets alone (the radar-only rig: no camera, no boxes); or camera: the boxes "
                               "the RGB-D camera's own detector sent with each frame (an OAK's on-device network)")
    frames: str | None = Field(None, description="which fused/<id> to read (default: workers.fusion.rgbd; the "
                                                 "tof-radar rig: the ToF sensor's name)")
    model: str | None = Field(None, description="ONNX model path (YOLOX, YOLOv5, YOLOv8)")
    input: Literal["rgb", "thermal", "fused"] = "rgb"
    input_size: int = Field(416, ge=64, le=1920)
    score_threshold: float = Field(0.3, ge=0, le=1)
    laser_confirms: float | None = Field(
        None, ge=0, le=1, description="with a laser: image boxes scoring this or more (under score_threshold) are kept "
                                      "when the laser sees something at the range the box's height says, as boxes "
                                      "at the threshold: they keep tracks going, only sure boxes start them (the "
                                      "camera-laser rig)")
    laser_people: float | None = Field(
        None, ge=0, le=1, description="with a laser and no depth: a pair of legs the laser sees where no image box is "
                                      "becomes a person with this score (a person so near the camera that the image "
                                      "cuts their legs, whom a small detector misses; the camera-laser rig)")
    nms_iou: float = Field(0.45, gt=0, le=1)
    threads: int | None = Field(None, ge=1, le=16, description="onnxruntime intra-op threads; default: one per CPU "
                                                               "the detect process may use")
    max_rate_hz: float | None = Field(None, gt=0, le=120, description="look at most this many frames a second "
                                      "(by their capture stamps; the rest skipped, info.rate_skipped): a slow "
                                      "computer's cap; default: every frame it keeps up with")
    providers: list[str] = Field(default_factory=lambda: ["CPUExecutionProvider"],
                                 description="onnxruntime execution providers, best first (a Jetson: "
                                             "TensorrtExecutionProvider, CUDAExecutionProvider); ones this "
                                             "onnxruntime lacks fall back to CPU, said in health")
    min_hits: int = Field(3, ge=1, le=30, description="track births after this many hits")
    track_timeout_s: float = Field(4.0, gt=0, le=30,
        description="a track lives this long without detections (people hidden behind others come back)")
    still_timeout_s: float | None = Field(None, gt=0, le=600,
        description="a track whose person stood still when lost is held where they stood this long (a "
                    "Doppler radar does not see people who stand still); none: as track_timeout_s")
    jerk_sigma: float | None = Field(12.0, gt=0, le=100,
        description="tracker: constant-acceleration model with this white jerk (m/s³); none = constant velocity")
    speed_accel_sigma: float | None = Field(6.0, ge=0, le=100,
        description="publish each person's velocity from a second, constant-velocity filter on the same "
                    "readings with this white acceleration (m/s²), steadier than the tracking one where places "
                    "are coarse (radar, a laser on legs) or a box's bearing jitters; 0: off, from the tracking filter")
    flow_sigma_px: float | None = Field(0.3, ge=0, le=10,
        description="follow each person's torso across the image between frames (optical flow), its shift "
                    "trusted to this (pixels), for their speed across the line of sight: steadier than a box's "
                    "bearing (a colour camera); needs speed_accel_sigma; 1.5-2 ms a frame for seven people; 0: off")
    history_s: float = Field(120.0, gt=0, le=3600, description="q/people/history buffer length")
    stale_after_s: float = Field(1.0, gt=0, le=30, description="a source older than this is degraded")
    laser: str | None = "laser0"
    radar_targets: bool = True
    camera: CameraMount = Field(default_factory=CameraMount)
    laser_mount: LevelMount = Field(default_factory=lambda: LevelMount(z_m=0.3), description="the laser's pose on the robot")
    safety_radius_m: float = Field(0.5, gt=0, le=5, description="radius of the virtual obstacle a person becomes")
    map_pose: MapPose | None = Field(None, description="the robot's pose in the fleet's map; obstacles are then in the map frame")

    def frames_of(self, cfg: FusewatchConfig) -> str:
        """The fused/<id> it reads: its own ``frames``, else what the fusion worker fuses."""
        return self.frames or cfg.workers.fusion.rgbd

    def wiring(self, frames: str, pose: Input | None = None) -> Ports:
        """The radar-only rig (``detector = "radar"``) reads radar/targets alone; the others read
        fused frames, and radar targets and laser scans beside them when configured. ``pose``:
        the robot's pose, when a process publishes it (its obstacles then follow it in the map)."""
        limit = self.stale_after_s
        outputs = (Output(keys.PEOPLE, People), Output(keys.OBSTACLES, Obstacles))
        also = (pose,) if pose is not None else ()
        if self.detector == "radar":
            return Ports((Input(keys.RADAR_TARGETS, (RadarTargets,), depth=2, source="radar", stale_after_s=limit),
                          *also), outputs)
        inputs = [Input(keys.fused(frames), (FusedFrame,), depth=1, source="fused", stale_after_s=limit)]
        if self.radar_targets:
            inputs.append(Input(keys.RADAR_TARGETS, (RadarTargets,), depth=4, source="radar", stale_after_s=limit,
                                field="radar_targets"))
        if self.laser:
            inputs.append(Input(keys.raw("laser", self.laser), (LaserScan,), depth=2, source="laser", stale_after_s=limit,
                                field="laser"))
        return Ports((*inputs, *also), outputs)

    def ports(self, cfg: FusewatchConfig) -> Ports:
        return self.wiring(self.frames_of(cfg), cfg.ros2.pose_input())

    @field_validator("speed_accel_sigma", "flow_sigma_px")
    @classmethod
    def _zero_is_off(cls, v: float | None) -> float | None:
        return None if v == 0 else v  # TOML has no null: 0 switches either off

    @field_validator("flow_sigma_px")
    @classmethod
    def _flow_for_speed(cls, v: float | None, info: ValidationInfo) -> float | None:
        # the reading is a velocity's part: only the speed filter takes it (the tracking one follows by place)
        if v is not None and info.data.get("speed_accel_sigma") is None:
            raise ValueError("flow_sigma_px needs speed_accel_sigma: the speed filter is the one that takes the flow "
                             "(flow_sigma_px = 0 switches the flow off)")
        return v


class TofWorker(WorkerSection):
    """ToF + radar early fusion (the tof-radar rig): the radar image and the 3-channel frame."""

    enabled: bool = False
    tof: str = Field("tof0", description="ToF sensor name")
    radar_targets: bool = Field(True, description="build the radar image from radar/targets")
    calibration: str | None = Field(None, description="calibration file with radar_tof (`fusewatch calibrate radar-tof`); "
                                                      "without one, the radar and camera mounts place the targets")
    stale_after_s: float = Field(1.0, gt=0, le=30, description="an input quiet for this long is degraded")

    def ports(self, cfg: FusewatchConfig) -> Ports:
        return self.wiring()

    def wiring(self) -> Ports:
        limit = self.stale_after_s
        inputs = [Input(keys.raw("tof", self.tof), (ToFFrame,), depth=1, source="tof", stale_after_s=limit, field="tof")]
        if self.radar_targets:
            inputs.append(Input(keys.RADAR_TARGETS, (RadarTargets,), depth=4, source="radar", stale_after_s=limit,
                                field="radar_targets"))
        return Ports(tuple(inputs), (Output(keys.fused(self.tof), FusedFrame),))


class OmniCamera(ConfigModel):
    """How to unwrap one omnidirectional (mirror) camera's image into the 360° panorama.

    With ``model`` (an OCamCalib calib_results.txt or YAML, or a Mei YAML) the calibrated rays are
    used; without it, the mirror circle: ``centre_px`` and the radii (found in the first image when
    not given) and ``horizon_px``, the radius that sees the horizon (eqs. 1-4 of the paper).
    """

    model: str | None = Field(None, description="OCamCalib or Mei calibration file")
    offset_px: tuple[float, float] = Field((0.0, 0.0), description="(col, row) of the calibrated image's corner in "
                                                                   "the frame, when calibrated on a crop")
    centre_px: tuple[float, float] | None = Field(None, description="mirror centre (col, row); None: found in the image")
    inner_px: float | None = Field(None, gt=0, description="inner radius (the camera's own reflection ends)")
    outer_px: float | None = Field(None, gt=0, description="outer radius (the mirror's rim)")
    horizon_px: float | None = Field(None, gt=0, description="radius of the horizon circle; None: halfway")
    bearing0_deg: float = Field(0.0, description="bearing of panorama column 0 (the robot's forward, when 0)")

    @field_validator("outer_px")
    @classmethod
    def _outer_beyond_inner(cls, v: float | None, info: ValidationInfo) -> float | None:
        inner = info.data.get("inner_px")
        if v is not None and inner is not None and v <= inner:
            raise ValueError(f"outer_px {v} must be larger than inner_px {inner}")
        return v


class TerrainWorker(WorkerSection):
    """Vegetation from colour + far-IR (omni-ir-visual-vegetation-segmentation.txt): MNDVI, thermal
    regions, their thresholded region fusion (TRF), published on `terrain` at ``rate_hz``."""

    enabled: bool = False
    source: Literal["raw", "fused"] = Field("raw", description="raw: the colour and thermal cameras' own frames "
                                                               "(unwrapped when omni); fused: fused/<fused>, thermal "
                                                               "already registered by workers.fusion")
    color: str = Field("omni_rgb", description="colour camera (source = raw)")
    thermal: str = Field("omni_ir", description="thermal camera (source = raw)")
    fused: str = Field("rgbd0", description="which fused/<id> to read (source = fused)")
    color_omni: OmniCamera | None = Field(None, description="the colour camera is a mirror camera: how to unwrap it")
    thermal_omni: OmniCamera | None = Field(None, description="the thermal camera is a mirror camera: how to unwrap it")
    panorama_rows: int = Field(181, ge=16, le=2000)
    panorama_cols: int = Field(1760, ge=64, le=8000)
    publish_panorama: bool = Field(True, description="publish each unwrapped colour + thermal pair as fused/<color>, "
                                                     "for the person detector (omni rigs)")
    rate_hz: float = Field(2.0, ge=0.1, le=5, description="terrain messages per second (1-5 Hz)")
    index_threshold: float = Field(0.3, ge=-1, le=1, description="MNDVI above this is vegetation")
    method: Literal["otsu", "triangle", "multi", "genetic"] = Field(
        "multi", description="IR region thresholds: eq. (11) at one split (otsu), the triangle method, eq. (11) at two "
                             "(multi: sky / vegetation / warm), or the paper's genetic search of the two")
    spread_sigma: float = Field(2.5, gt=0, le=10, description="the vegetation region spans its temperatures' mean ± this "
                                                               "many standard deviations")
    fusion: Literal["vegetation", "nonvegetation"] = Field(
        "vegetation", description="MNDVI AND the thermal vegetation region, or MNDVI minus the non-vegetation region")
    ir_low_c: float = Field(-10.0, description="°C read as IR intensity 0")
    ir_high_c: float = Field(50.0, description="°C read as IR intensity 255")
    sectors: int = Field(12, ge=1, le=360, description="bearing sectors of the passability summary (panorama)")
    obstacle_band_deg: tuple[float, float] = Field((0.0, 20.0), description="elevations where something solid blocks "
                                                                             "the robot")
    max_skew_ms: float = Field(200.0, gt=0, le=2000, description="colour and thermal frames further apart are not paired")
    seed: int = Field(0, ge=0, description="seed of the genetic search")
    stale_after_s: float = Field(2.0, gt=0, le=30, description="an input quiet for this long is degraded")

    @property
    def publishes_panorama(self) -> bool:
        """Each unwrapped colour + thermal pair as fused/<color>: only what it unwraps itself."""
        return self.color_omni is not None and self.publish_panorama and self.source == "raw"

    def ports(self, cfg: FusewatchConfig) -> Ports:
        return self.wiring()

    def wiring(self) -> Ports:
        limit = self.stale_after_s
        if self.source == "fused":
            inputs: tuple[Input, ...] = (Input(keys.fused(self.fused), (FusedFrame,), depth=1, source="fused",
                                               stale_after_s=limit, field="fused"),)
        else:
            inputs = (Input(keys.raw("rgbd", self.color), (RGBDFrame,), depth=1, source="color", stale_after_s=limit,
                            field="color"),
                      Input(keys.raw("thermal", self.thermal), (ThermalFrame,), depth=2, source="thermal",
                            stale_after_s=limit, field="thermal"))
        panorama = (Output(keys.fused(self.color), FusedFrame),) if self.publishes_panorama else ()
        return Ports(inputs, (Output(keys.TERRAIN, Terrain),) + panorama)

    @field_validator("ir_high_c")
    @classmethod
    def _span(cls, v: float, info: ValidationInfo) -> float:
        low = info.data.get("ir_low_c")
        if low is not None and v <= low:
            raise ValueError(f"ir_high_c {v} must be above ir_low_c {low}")
        return v

    @field_validator("thermal_omni")
    @classmethod
    def _both_omni(cls, v: OmniCamera | None, info: ValidationInfo) -> OmniCamera | None:
        # one panorama and one camera image cannot be laid on each other
        if (v is None) != (info.data.get("color_omni") is None):
            raise ValueError("set color_omni and thermal_omni together (both cameras are mirror cameras, or neither)")
        return v


class Workers(ConfigModel):
    """Every worker's section; the field name is the process name and the worker's registry name."""

    fusion: FusionWorker = Field(default_factory=FusionWorker)
    tof: TofWorker = Field(default_factory=TofWorker)
    radar: RadarWorker = Field(default_factory=RadarWorker)
    terrain: TerrainWorker = Field(default_factory=TerrainWorker)
    detect: DetectWorker = Field(default_factory=DetectWorker)
