"""The papers' rigs as configurations (deploy/rigs/), each run end to end through real processes,
and the radar-only rig against TI's group tracker on a real recording."""

from __future__ import annotations

import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import zenoh

from schemas import Obstacles, People, decode
from service import keys
from service.config import FusewatchConfig, load_config, replace_sensors
from service.evaluate.gtrack import agreement_in_process, live_agreement
from service.evaluate.live import LiveRig
from service.evaluate.rig_run import people_with_truth, score_rig, simulated
from service.evaluate.scoring import Score
from service.runtime.graph_run import GraphRun
from tests.conftest import MODEL, ROOT, SHARED, requires_model

RIGS = ROOT / "deploy" / "rigs"
GTRACK = SHARED / "data" / "radar_ti_gtrack_people_counting"
GTRACK_MAT = GTRACK / "fHistScene4_0001.mat"


def rig(name: str, endpoint: str, tmp_path: Path, robot: str, replace: dict[str, str] | None = None) -> Path:
    """The rig file as shipped, on a test's endpoint (and with some lines replaced)."""
    text = (RIGS / f"{name}.toml").read_text().replace('robot = "robot1"', f'robot = "{robot}"\n[zenoh]\nlisten = ["{endpoint}"]')
    for old, new in (replace or {}).items():
        assert old in text, old
        text = text.replace(old, new)
    out = tmp_path / f"{name}.toml"
    out.write_text(text)
    return out


def test_every_rig_file_is_a_valid_configuration() -> None:
    names = sorted(p.stem for p in RIGS.glob("*.toml"))
    assert {"thermal-rgbd", "radar-only", "camera-laser"} <= set(names)
    for name in names:
        r = subprocess.run([sys.executable, "-m", "service.cli", "config", "check", str(RIGS / f"{name}.toml")], cwd=ROOT,
                           capture_output=True, text=True, timeout=60)
        assert r.returncode == 0 and r.stdout.strip().endswith("ok"), (name, r.stdout)
        # as shipped, on the simulated scene, a subscriber can score it: its truth is on the wire
        from service.graph import build_graph

        assert build_graph(load_config(RIGS / f"{name}.toml")).producers(keys.SIM_TRUTH), name


def rig_config(name: str, seed: int, edit: Callable[[dict[str, Any]], None] | None = None) -> FusewatchConfig:
    """The rig file as shipped, on the test nodes' clock and a scene seed (as eval --sim --rig runs
    it), edited as the test needs."""
    from service.evaluate.rig_run import on_scene

    raw = on_scene(load_config(RIGS / f"{name}.toml"), seed).model_dump()
    if edit is not None:
        edit(raw)
    return FusewatchConfig.model_validate(raw)


@pytest.mark.skipif(not GTRACK_MAT.is_file(), reason="the gtrack recording is not in ../shared")
@pytest.mark.exclusive
def test_radar_only_people_agree_with_ti_gtrack_on_its_own_recording_through_a_replay() -> None:
    """TI's people-counting recording (up to 4 people) with gtrack's tracks (TI's tracker, not
    truth): its point clouds replayed as RadarPoints in place of the rig's radar, every process
    its own, the people scored as a subscriber receives them (`fusewatch eval-gtrack`).
    Measured: 400 of 400 frames, the count agrees in 95.3 % (80 % before a person who leaves the
    point cloud while standing was held where they stood: one did for 3 s, and gtrack holds them
    too; the rest is fusewatch starting the fourth person's track 0.5 s before gtrack does);
    matched positions 6.5 cm apart (median). The same in one process, frame by frame. The
    targets: 90 %, 0.3 m."""
    cfg = load_config(RIGS / "radar-only.toml")
    live = live_agreement(cfg, GTRACK)
    a = live.agreement
    print(a.summary())
    assert a.frames >= 0.95 * a.of  # the frames a subscriber got people for
    assert a.count_agreement >= 0.9 and a.position_median_diff_m <= 0.3
    seen = live.people
    assert seen and all(q.bbox is None and q.temperature_c is None and q.sources == ["radar0"] for q in seen)  # nothing made up
    moving = [q for q in seen if q.age_s > 1.0]
    assert moving and all(q.position_m is not None and (q.speed_mps is None) == (q.heading_rad is None) for q in moving)
    # a person held where they stood and unseen for 0.3 s has no speed (they may have walked off):
    # over the whole recording 112 of 1158 records of tracks over a second old, of three people
    assert sum(q.speed_mps is not None for q in moving) >= 0.85 * len(moving)
    assert any(q.radial_velocity_mps not in (None, 0.0) for q in seen)
    # fed frame by frame in one process, the steps give the same
    one = agreement_in_process(cfg, GTRACK_MAT)
    assert one.frames == one.of and abs(one.count_agreement - a.count_agreement) <= 0.02


@pytest.mark.skipif(not GTRACK_MAT.is_file(), reason="the gtrack recording is not in ../shared")
@pytest.mark.exclusive
def test_the_radar_only_rig_with_a_ti_mmwave_sensor_on_its_uarts(tmp_path: Path) -> None:
    """The rig as on the hardware, its radar `kind = "ti_mmwave"` on its CLI and data UARTs: here
    a sensor emulated on two pseudo-terminals that takes the chirp configuration and sends TI's
    recorded point clouds as its UART frames (TLVs), 20 a second. The people a subscriber
    receives, against gtrack's tracks of the same frames. Measured: 400 of 400 frames, the count
    agrees in 95.0 %, positions 6.6 cm apart (through the replay: 95.2 %, 6.5 cm)."""
    from drivers.radar.ti_emulator import TiMmwaveEmulator
    from drivers.radar.ti_protocol import build_frame
    from schemas import RadarPoints
    from service.datasets import ti_points
    from service.evaluate.gtrack import gtrack_tracks, watch_agreement

    frames = []
    for i, (_, p, _) in enumerate(ti_points(GTRACK_MAT)):
        assert isinstance(p, RadarPoints)
        frames.append(build_frame(i, np.column_stack([p.xyz_m, p.radial_velocity_mps]), snr_db=p.snr_db))
    chirp = tmp_path / "people_counting.cfg"
    chirp.write_text("% the demo's chirp configuration (its lines are answered, not read)\nsensorStop\nflushCfg\n"
                     "dfeDataOutputMode 1\nchannelCfg 15 7 0\nsensorStart\n")
    emu = TiMmwaveEmulator(tmp_path / "cli", tmp_path / "data", iter(frames), 0.05, hold=True)
    cfg = replace_sensors(shipped("radar-only"), {"radar0": {"kind": "ti_mmwave", "cli_port": str(tmp_path / "cli"),
                                                              "data_port": str(tmp_path / "data"), "cfg_file": str(chirp)}})
    cfg.robot = "tiradar"
    up: set[str] = set()

    def ready(z: zenoh.Session) -> None:  # the frames flow once the workers are there to take them
        z.declare_subscriber("fusewatch/tiradar/health/*", lambda s: up.add(str(s.key_expr).rsplit("/", 1)[1]))
        deadline = time.monotonic() + 120
        while not {"radar", "detect"} <= up and time.monotonic() < deadline:
            time.sleep(0.1)
        time.sleep(0.5)
        emu.release()

    try:
        live = watch_agreement(cfg, gtrack_tracks(GTRACK_MAT), {i: i for i in range(len(frames))}, ready)
    finally:
        emu.close()
    a = live.agreement
    print(a.summary(), emu.cli.commands)
    assert emu.cli.commands[:2] == ["sensorStop", "flushCfg"] and emu.cli.commands[-1] == "sensorStart"
    assert a.frames >= 0.95 * a.of and a.count_agreement >= 0.9 and a.position_median_diff_m <= 0.3  # the issue's
    assert live.people and all(q.sources == ["radar0"] and q.bbox is None for q in live.people)


def shipped(name: str) -> FusewatchConfig:
    return load_config(RIGS / f"{name}.toml")


def live(cfg: FusewatchConfig, seed: int, seconds: float, also: Callable[[LiveRig], object] | None = None,
         **rig_args: Any) -> dict[str, Any]:
    """The rig through real processes (`eval --sim --rig --live`; ``rig_args`` as LiveRig takes
    them), scored as a subscriber of `people` receives it by the scoring every rig has: every
    person at least half visible within the rig's range, from a track's first frame. ``also``
    adds subscribers to the session beside it."""
    with LiveRig(cfg, seed, **rig_args) as rig:
        if also is not None:
            also(rig)
        run = rig.score(seconds, speed_min_age_s=0.0)
    s = run.summary()
    shown = ("precision", "recall", "distance_median_err_m", "position_median_err_m", "temperature_median_err_c",
             "speed_rms_err_mps", "with_speed", "heading_mean_err_rad", "people_frames", "truth_frames")
    print({k: s[k] for k in shown})
    # people kept coming: on a busy machine a worker skips frames (the latest wins), the
    # camera-laser rig's detector most (193 of 253 frames while other tests ran beside it; 76 of
    # 127 on a CI machine running slow): a stalled pipeline would give a small fraction
    assert run.people_frames >= 0.4 * run.truth_frames
    return {**s, "frames": run.frames}


# A live test is one scene of a few seconds. The issue's targets are over many (`make eval` runs
# the same through real processes on ten scenes of 15 s: docs/REPORT.md); one scene of them can
# fall below a target the ten together meet, so a test's bound is what every one of the ten met.


@pytest.mark.exclusive
def test_the_thermal_rgbd_rig_through_real_processes_with_kinect_raw_depth() -> None:
    """Measured (seed 7, 12 s): P / R 0.986 / 0.967, distance 1.0 cm, temperature 0.014 °C, speed
    RMS over every person at least half visible, a track's first second included (the issue's
    count), 0.114 m/s. Ten scenes of 15 s (two runs of `make eval`'s): P / R 0.976 / 0.969-0.970,
    speed RMS 0.104-0.108; the lowest scene 0.933-0.939 / 0.939-0.940."""
    s = live(shipped("thermal-rgbd"), 7, 12.0)
    assert s["precision"] >= 0.92 and s["recall"] >= 0.92
    assert s["distance_median_err_m"] <= 0.05 and s["temperature_median_err_c"] <= 0.5
    assert s["with_speed"] >= 0.95 and s["speed_rms_err_mps"] <= 0.15  # the issue's target for this rig
    seen = [q for _, p, _ in s["frames"] for q in p.people]
    assert all(q.temperature_c is not None and "thermal0" in q.sources for q in seen if q.age_s > 1.0)


@requires_model()
@pytest.mark.exclusive
def test_the_camera_laser_rig_ranges_people_by_the_laser_and_publishes_them_as_obstacles() -> None:
    """Measured (seed 7, 10 s): P / R 0.989 / 0.959, distance 4.3 cm from the laser points in
    each box (no depth), speed RMS 0.213 m/s. Ten scenes of 15 s (two runs): 0.963-0.965 /
    0.964-0.965, 5.1 cm, 0.197-0.201 m/s; the lowest scene 0.938 / 0.943, the highest speed RMS
    0.264-0.267."""
    obstacles: list[Obstacles] = []
    lock = threading.Lock()

    def on_obstacles(s: zenoh.Sample) -> None:
        with lock:
            obstacles.append(decode(s.payload.to_bytes(), Obstacles).body)

    cfg = shipped("camera-laser")
    cfg.workers.detect.model = str(MODEL)
    assert cfg.workers.detect.map_pose is not None
    cfg.workers.detect.map_pose.x_m, cfg.workers.detect.map_pose.y_m = 10.0, -2.0
    s = live(cfg, 7, 10.0, lambda rig: rig.session.declare_subscriber(keys.key(rig.robot, keys.OBSTACLES), on_obstacles))
    assert s["precision"] >= 0.92 and s["recall"] >= 0.92
    assert s["distance_median_err_m"] <= 0.1  # the laser's range: within 10 cm (the issue's)
    assert s["speed_rms_err_mps"] <= 0.3
    seen = [q for _, p, _ in s["frames"] for q in p.people]
    assert seen and all(q.temperature_c is None for q in seen)  # no thermal camera: no temperature
    # every person has a place: ranged by the laser, or where it missed them from the image (said so)
    assert all(q.position_m is not None and q.distance_m is not None for q in seen)
    assert all(("laser0" in q.sources) != ("laser" in q.degraded) for q in seen)
    with lock:
        placed = [o for ob in obstacles for o in ob.obstacles]
    assert obstacles and all(ob.frame == "map" for ob in obstacles) and placed
    assert np.median([o.center_m[0] for o in placed]) > 10.0  # ahead of the robot, which stands at x = 10 m


@pytest.mark.exclusive
def test_the_thermal_rgbd_rig_with_a_seek_compact_pro_on_usb(tmp_path: Path) -> None:
    """The rig as on the hardware, its thermal camera `kind = "seek"`: here the Seek Compact Pro
    emulated behind pyusb (its response, noise and dead pixels: unit 7) showing the simulated
    scene, radiometrically calibrated first (`fusewatch calibrate radiometric`). Measured (seed 7,
    10 s): P / R 0.99 / 0.99, distance 1.1 cm, temperature 0.02 °C: as with the simulated camera."""
    from tests.test_seek import calibrate

    cal = calibrate(tmp_path, unit=7)
    cfg = replace_sensors(shipped("thermal-rgbd"), {"thermal0": {"kind": "seek", "emulate": True, "emulate_unit": 7,
                                                                 "calibration": str(cal)}})
    s = live(cfg, 7, 10.0, simulated_only=False)
    assert s["precision"] >= 0.92 and s["recall"] >= 0.92 and s["distance_median_err_m"] <= 0.05
    assert s["temperature_median_err_c"] <= 1.0  # the unit's own response, calibrated
    seen = [q for _, p, _ in s["frames"] for q in p.people]
    assert any(q.temperature_c is not None and "thermal0" in q.sources for q in seen)


@pytest.mark.exclusive
@pytest.mark.parametrize("kind", ["lepton", "infiray", "mlx90640"])
def test_the_thermal_rgbd_rig_with_another_thermal_camera(kind: str) -> None:
    """The rig with its thermal camera a FLIR Lepton 3.5 on PureThermal (160x120, 8.7 Hz), an
    InfiRay P2 Pro (256x192, 25 Hz) or an MLX90640 on I2C (32x24, 16 subpages a second): the
    emulated camera behind the real driver, showing the simulated scene at its own resolution
    through the simulator's thermal camera (the calibration is the simulator's rig at that
    size), with the camera's own radiometry: no radiometric calibration. Measured (seed 7, 10 s;
    docs/PERFORMANCE.md, "Other thermal cameras"): Lepton P / R 0.989-0.991 / 0.908-0.943,
    InfiRay 0.991-0.994 / 0.968-0.990, temperature 0.04 / 0.02 °C. The Lepton's recall is its flat-field corrections: here
    one every 5 s (a real one's is every 3 min), each 0.4 s in which it shows nothing new, and
    the rig finds people in the thermal image. The MLX90640's pixel is bigger than a face: its
    warmest pixel on a person blends them with the room (temperature 3.8 °C low), and the
    thermal detector finds 0.75 / 0.71 of them; with the colour detector 0.995-0.996 / 0.914-0.951
    (three runs), every one with a temperature."""
    spec: dict[str, object] = {"kind": kind, "emulate": True}
    if kind == "lepton":
        spec["emulate_ffc_every_s"] = 5.0
    cfg = replace_sensors(shipped("thermal-rgbd"), {"thermal0": spec})
    if kind == "mlx90640":
        if not MODEL.is_file():
            pytest.skip(f"the colour detector's model is not at {MODEL}")
        spec["rate_hz"] = 16.0
        cfg = replace_sensors(shipped("thermal-rgbd"), {"thermal0": spec})
        cfg.workers.detect.detector, cfg.workers.detect.model = "onnx", str(MODEL)
    s = live(cfg, 7, 10.0, simulated_only=False)
    # the colour detector's recall with the MLX90640 is the detector's (0.914-0.951 in three runs)
    assert s["precision"] >= 0.92 and s["recall"] >= {"lepton": 0.85, "mlx90640": 0.88}.get(kind, 0.92)
    assert s["distance_median_err_m"] <= 0.05
    # the camera's own kelvin through the registration; the MLX90640's blends people with the room
    assert s["temperature_median_err_c"] <= (5.0 if kind == "mlx90640" else 0.5)
    seen = [q for _, p, _ in s["frames"] for q in p.people]
    # each with a temperature, found in the thermal image (the colour detector's people name the camera)
    found_by = "rgbd0" if kind == "mlx90640" else "thermal0"
    assert sum(q.temperature_c is not None and found_by in q.sources for q in seen) >= 0.9 * len(seen)


@pytest.mark.exclusive
@pytest.mark.parametrize("kind", ["orbbec", "oak"])
def test_the_thermal_rgbd_rig_with_an_sdk_rgbd_camera(kind: str) -> None:
    """The rig with its RGB-D camera an Orbbec or an OAK-D, emulated behind the real driver and
    showing the simulated scene through the simulator's RGB-D camera (its truth published with
    its frames, so the run is scored as the simulated camera's). The OAK's people come from its
    own detector (``detector = "camera"``, the boxes sent with each frame): here the YOLOX model
    run in the emulated camera, as an OAK runs its network on its own chip; the Orbbec's are
    found in the thermal image, as the rig's are. Measured (seed 7, 10 s): Orbbec P / R 0.990 /
    0.981, distance 1.3 cm, temperature 0.02 °C; OAK with its own detector 0.994-0.999 /
    0.917-0.945 (two runs; at 0.5, its default threshold, 0.996 / 0.893)."""
    spec: dict[str, object] = {"kind": kind, "emulate": True}
    if kind == "oak":
        if not MODEL.is_file():
            pytest.skip(f"the model is not at {MODEL}")
        spec["detector_model"], spec["detector_threshold"] = str(MODEL), 0.3  # the host detector's threshold
    cfg = replace_sensors(shipped("thermal-rgbd"), {"rgbd0": spec})
    if kind == "oak":
        cfg.workers.detect.detector = "camera"
    s = live(cfg, 7, 10.0, simulated_only=False)
    assert s["precision"] >= 0.92 and s["recall"] >= (0.88 if kind == "oak" else 0.92)
    assert s["distance_median_err_m"] <= 0.05 and s["temperature_median_err_c"] <= 0.5
    seen = [q for _, p, _ in s["frames"] for q in p.people]
    assert seen and all("rgbd0" in q.sources for q in seen if kind == "oak")


@requires_model()
@pytest.mark.exclusive
def test_the_camera_laser_rig_with_a_sick_lms_on_its_serial_port(tmp_path: Path) -> None:
    """The rig as on the hardware, its laser `kind = "sick_lms"` on a serial port: here a
    pseudo-terminal with an emulated LMS (180°, 0.5°, 500 kbaud) scanning the simulated scene on
    the run's clock. Measured (seed 7, 10 s): P / R 0.99 / 0.96, distance 4-5 cm: as with the
    simulated laser."""
    from drivers.sick.emulator import SickEmulator
    from drivers.sim.frames import laser_scan
    from drivers.sim.scene import build_scene

    port, epoch = tmp_path / "lms", time.time_ns()
    cfg = replace_sensors(shipped("camera-laser"), {"laser0": {"kind": "sick_lms", "port": str(port), "baud": 500000}})
    cfg.workers.detect.model = str(MODEL)
    scene = build_scene(cfg.sim.model_copy(update={"seed": 7}))
    rng = np.random.default_rng(0)
    angles = np.radians(np.arange(-90, 90.01, 0.5))
    emu = SickEmulator(port, lambda: laser_scan(scene, (time.time_ns() - epoch) / 1e9, rng, angles=angles))
    try:
        s = live(cfg, 7, 10.0, epoch_ns=epoch, simulated_only=False)
    finally:
        emu.close()
    assert s["precision"] >= 0.92 and s["recall"] >= 0.92 and s["distance_median_err_m"] <= 0.1
    seen = [q for _, p, _ in s["frames"] for q in p.people]
    assert any(q.distance_m is not None and "laser0" in q.sources for q in seen)


def tof_radar_run(seconds: float, seed: int, calibration: Path | None = None) -> dict[str, float]:
    """The tof-radar rig's steps on one simulated clock, scored as `eval --sim --rig` scores every
    rig (in the ToF image), with the radial velocity each person got against the truth's, alone
    and with someone within 0.6 m (the paper's known failure)."""
    cfg = load_config(ROOT / "deploy" / "rigs" / "tof-radar.toml")
    if calibration is not None:
        cfg.workers.tof.calibration = str(calibration)
    return score_rig(cfg, seed, seconds).summary()


def test_the_tof_radar_rig_finds_people_from_tof_depth_with_the_radars_velocity() -> None:
    result = tof_radar_run(seconds=8.0, seed=3)
    print(result)
    assert result["precision"] >= 0.95 and result["recall"] >= 0.95 and result["distance_median_err_m"] <= 0.05
    assert result["with_radial_velocity"] >= 0.5  # the radar sees the ones who move
    assert result["speed_rms_err_mps"] <= 0.25  # measured 0.13-0.21 on seeds 3, 11, 12
    # the paper's known failure, measured: someone within 0.6 m takes the other's velocity more often
    assert result["radial_velocity_err_alone_mps"] < result["radial_velocity_err_close_mps"]


def test_the_radar_only_rig_on_the_simulated_scene() -> None:
    """The rig's own steps on one simulated clock, scored as `eval --sim --rig` scores every rig
    (on the ground, every person in the radar's view within 4.5 m). Measured on seeds 3, 11, 12
    (15 s): precision 0.943-0.966, recall 0.916-0.942, positions 3.9-4.3 cm (median), speed RMS
    0.179-0.200 m/s; pooled P 0.957, R 0.928, speed RMS 0.188 m/s (the rig's target: 0.2). The
    bounds sit a little under the measured figures: deterministic, but a change to the chain or
    the tracker should be seen here."""
    cfg = load_config(ROOT / "deploy" / "rigs" / "radar-only.toml")
    results = [score_rig(cfg, seed, 15.0) for seed in (3, 11, 12)]
    for r in results:
        shown = ("precision", "recall", "position_median_err_m", "speed_rms_err_mps")
        print({k: v for k, v in r.summary().items() if k in shown})
        assert r.precision >= 0.93 and r.recall >= 0.90
        assert np.median(r.position_err) <= 0.05
    total = Score()
    for r in results:
        total.add(r)
    assert total.precision >= 0.945 and total.recall >= 0.915
    assert np.sqrt(np.mean(np.square(total.speed_err))) <= 0.2


@requires_model()
def test_the_camera_laser_rig_on_the_simulated_scene() -> None:
    """The rig's own steps on one clock, scored as `eval --sim --rig` scores every rig. Seeds 3, 11
    (15 s), pooled: precision 0.972, recall 0.949, speed RMS from a track's first frame 0.159 m/s
    (0.209 without the torso's flow across the image, `flow_sigma_px`); without
    `laser_people` (legs the laser sees where no box is: someone so near that the image cuts their legs, whom
    YOLOX-Nano misses) 0.977 / 0.923; without `laser_confirms`
    (YOLOX-Nano's boxes under 0.3 dropped, though the laser sees someone at the range their height
    says) 0.972 / 0.882: people standing side-on, or near enough to be cut by the image, score
    0.05-0.3; with the place from the legs alone (not on the box's bearing) speed RMS 0.35, and
    0.29 with the bearing taken only with each laser scan (10 Hz), not from every camera frame."""
    cfg = load_config(ROOT / "deploy" / "rigs" / "camera-laser.toml")
    cfg.workers.detect.model = str(MODEL)
    total = Score()
    for seed in (3, 11):
        total.add(score_rig(cfg, seed, 15.0))
    print(total.summary())
    assert total.precision >= 0.95 and total.recall >= 0.935
    assert total.unplaced == 0  # where the laser misses someone, the image places them
    assert np.median(np.abs(total.distance_err)) <= 0.1  # the laser's range: within 10 cm (the issue's)
    assert np.sqrt(np.mean(np.square(total.speed_err))) <= 0.2  # the issue's target


def test_the_thermal_rgbd_rig_on_the_simulated_scene() -> None:
    """The rig's own steps on one clock, scored as `eval --sim --rig` scores every rig, every person
    at least half visible, a track's first second included. Seeds 1, 2 (15 s), pooled: P / R 0.968
    / 0.969, speed RMS 0.099 m/s (0.147 without the torso's flow, `flow_sigma_px`), heading 0.076
    rad."""
    cfg = load_config(ROOT / "deploy" / "rigs" / "thermal-rgbd.toml")
    total = Score()
    for seed in (1, 2):
        total.add(score_rig(cfg, seed, 15.0, speed_min_age_s=0.0))
    s = total.summary()
    print(s)
    assert total.precision >= 0.95 and total.recall >= 0.95
    assert s["distance_median_err_m"] <= 0.05
    assert s["speed_rms_err_mps"] <= 0.13  # the issue's 0.15, and the flow's gain kept
    assert s["heading_mean_err_rad"] <= 0.146  # the ToF paper's


@requires_model()
def test_the_camera_laser_rig_reads_how_fast_each_person_crosses_the_line_of_sight() -> None:
    """The torso's flow across the image, as the pipeline turns it into a velocity across the line
    of sight (bearing rate times the laser's range), against the simulator's truth: it reads
    most people the laser places, in the right direction and to a few centimetres a second (seed 3,
    6 s: 466 of 580 readings, median error 0.027 m/s; with the sign flipped it fails)."""
    cfg = simulated(load_config(ROOT / "deploy" / "rigs" / "camera-laser.toml"), 3)
    cfg.workers.detect.model = str(MODEL)
    run = GraphRun(cfg)
    pipeline = run.step("detect").pipeline  # type: ignore[attr-defined]
    errors, placed = [], 0
    for _, _, truth in people_with_truth(run, 6.0):
        assert truth is not None
        walkers = [p for p in truth.people if p.visible]
        for m in pipeline.last_measurements:
            if m.ground_xy is None or not walkers or m.score < cfg.workers.detect.score_threshold:
                continue
            g = min(walkers, key=lambda p: float(np.hypot(*(np.asarray(p.position_m[:2]) - m.ground_xy))))
            if float(np.hypot(*(np.asarray(g.position_m[:2]) - m.ground_xy))) > 0.5:
                continue
            placed += 1
            if m.across_velocity is not None:
                errors.append(m.across_velocity.mps - float(np.asarray(g.velocity_mps[:2]) @ m.across_velocity.axis))
    print(placed, len(errors), np.median(np.abs(errors)))
    assert placed > 200 and len(errors) >= 0.7 * placed
    assert float(np.median(np.abs(errors))) <= 0.06


def test_calibrate_laser_recovers_phi_and_delta_on_the_simulators_target(tmp_path: Path) -> None:
    import json
    import re

    out = tmp_path / "calibration.json"
    r = subprocess.run([sys.executable, "-m", "service.cli", "calibrate", "laser", "--sim", "--out", str(out)], cwd=ROOT,
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    m = re.search(r"rotation ([\d.]+)°, translation ([\d.]+) cm", r.stdout)
    assert m is not None, r.stdout
    print(m.group(0))
    assert float(m.group(1)) <= 0.5 and float(m.group(2)) <= 1.0
    laser = json.loads(out.read_text())["laser"]
    assert np.allclose(np.array(laser["phi"]) @ np.array(laser["phi"]).T, np.eye(3), atol=1e-5)  # a rotation
    assert abs(laser["mount"]["z_m"] - 0.3) < 0.01  # the simulated laser's height
    assert "[workers.detect.laser_mount]" in r.stdout


def test_calibrate_laser_recovers_phi_and_delta_from_a_recording(tmp_path: Path) -> None:
    """The board in 80 poses, recorded as the camera-laser rig's drivers publish it (colour frames
    with no depth at 30 Hz, scans at 10 Hz, in an MCAP `fusewatch record` writes), and a
    configuration whose laser mount is only roughly right: the recording gives back the
    simulator's true transform."""
    import json

    from drivers.sim import rig as sim_rig
    from schemas import Header, LaserScan, RGBDFrame, encode
    from service.laser.calibration import rotation_error_deg
    from service.recording import Recorder
    from service.tools.calibrate_laser import sim_pairs

    pairs, truth = sim_pairs(80, seed=5)
    rec = Recorder(tmp_path / "board.mcap")
    t0 = 1_800_000_000_000_000_000
    for i, (image, ranges, a0, da) in enumerate(pairs):  # each pose held for a third of a second
        for j in range(10):
            stamp = t0 + i * 333_333_333 + j * 33_333_333
            frame = RGBDFrame(color=image, intrinsics=sim_rig.RGB_INTRINSICS)
            rec.add("fusewatch/robot1/raw/rgbd/rgbd0", RGBDFrame.SCHEMA, encode(frame, Header(stamp_ns=stamp)), stamp, stamp)
            if j % 3 == 0:
                scan = LaserScan(angle_min_rad=a0, angle_increment_rad=da, range_min_m=0.05, range_max_m=20.0,
                                 ranges_m=ranges.astype(np.float32))
                rec.add("fusewatch/robot1/raw/laser/laser0", LaserScan.SCHEMA, encode(scan, Header(stamp_ns=stamp)), stamp,
                        stamp)
    rec.close()
    cfg = tmp_path / "camera-laser.toml"  # the laser's mount as measured with a tape: 4 cm and 3° off
    cfg.write_text((RIGS / "camera-laser.toml").read_text()
                   + "\n[workers.detect.laser_mount]\nx_m = 0.04\ny_m = -0.03\nz_m = 0.33\nyaw_rad = 0.05\n")
    out = tmp_path / "calibration.json"
    r = subprocess.run([sys.executable, "-m", "service.cli", "calibrate", "laser", "--config", str(cfg), "--recording",
                        str(tmp_path / "board.mcap"), "--out", str(out)], cwd=ROOT, capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 0, r.stderr
    laser = json.loads(out.read_text())["laser"]
    phi, delta = np.array(laser["phi"]), np.array(laser["delta"])
    print(r.stdout.splitlines()[0], rotation_error_deg(phi, truth.phi), np.abs(delta - truth.delta).max())
    assert laser["views"] == 160  # one frame in five, each with the scan of its moment
    assert rotation_error_deg(phi, truth.phi) <= 0.5 and np.abs(delta - truth.delta).max() <= 0.01  # the issue's
    assert abs(laser["mount"]["z_m"] - sim_rig.LASER_HEIGHT_M) < 0.01 and abs(laser["mount"]["yaw_rad"]) < 0.01


@requires_model()
def test_the_tof_radar_rig_can_run_the_onnx_model_on_the_amplitude_image() -> None:
    from service import keys
    from tests.helpers.steps import START_S, node, only

    cfg = rig_config("tof-radar", 3, lambda raw: raw["workers"]["detect"].update(detector="onnx", model=str(MODEL), min_hits=1))
    tof, fusion, detect = (node(n, cfg) for n in ("tof0", "tof", "detect"))
    found = []
    for k in range(10):
        for n in (tof, fusion, detect):
            n.now_s = START_S + k / 35
        frame = only(tof.tick(), keys.raw("tof", "tof0"))
        (fused,) = fusion.feed(frame.key, frame.body, frame.stamp_ns)
        found += only(detect.feed(fused.key, fused.body, fused.stamp_ns), keys.PEOPLE).body.people  # type: ignore[attr-defined]
    assert found and all(p.bbox is not None and p.distance_m is not None and "tof0" in p.sources for p in found)


def test_calibrate_radar_tof_recovers_the_transform_and_the_tof_worker_uses_it(tmp_path: Path) -> None:
    import json
    import re

    from drivers.sim import rig
    from service.tof_radar.calibration import nominal

    out = tmp_path / "calibration.json"
    r = subprocess.run([sys.executable, "-m", "service.cli", "calibrate", "radar-tof", "--sim", "--out", str(out)], cwd=ROOT,
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    m = re.search(r"rotation ([\d.]+)°, translation ([\d.]+) cm", r.stdout)
    assert m is not None and float(m.group(1)) <= 0.5 and float(m.group(2)) <= 1.0, r.stdout
    assert len(json.loads(out.read_text())["radar_tof"]["rotation"]) == 3
    # the simulated rig's own transform in a calibration file: the radar image and the people's
    # radial velocities come out as with the mounts
    rot, t = nominal(rig.CAMERA_HEIGHT_M, rig.RADAR_HEIGHT_M)
    cal = tmp_path / "rig.json"
    cal.write_text(json.dumps({"format": "fusewatch-calibration/1", "version": "test",
                               "radar_tof": {"rotation": rot.tolist(), "translation": t.tolist()}}))
    result, mounts = tof_radar_run(4.0, seed=3, calibration=cal), tof_radar_run(4.0, seed=3)
    assert result["with_radial_velocity"] >= 0.5 and result["recall"] >= 0.9
    assert abs(result["with_radial_velocity"] - mounts["with_radial_velocity"]) <= 0.05
    assert abs(result["radial_velocity_err_alone_mps"] - mounts["radial_velocity_err_alone_mps"]) <= 0.05
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"format": "fusewatch-calibration/1", "version": "x", "radar_tof": {"rotation": [[1, 2]]}}))
    from service.errors import CalibrationError

    with pytest.raises(CalibrationError, match="bad.json: radar_tof: needs rotation"):
        tof_radar_run(0.1, seed=3, calibration=bad)


def test_calibrate_radar_tof_recovers_the_transform_from_a_recording(tmp_path: Path) -> None:
    """A corner reflector moved through the shared view (400 positions, as --sim takes), recorded as the tof-radar rig publishes
    it (ToF frames with the reflector the brightest spot, the radar worker's targets), radar and
    ToF 2-5 cm and 1.5-3° off their nominal mounts: the recording gives back the transform."""
    import json

    from scipy.spatial.transform import Rotation

    from drivers.sim import rig as sim_rig
    from schemas import Header, RadarTarget, RadarTargets, ToFFrame, encode
    from service.recording import Recorder
    from service.tof_radar.calibration import nominal, sim_pairs

    r0, t0 = nominal(sim_rig.CAMERA_HEIGHT_M, sim_rig.RADAR_HEIGHT_M)
    rot = Rotation.from_euler("xyz", [-1.5, 2.5, 3.0], degrees=True).as_matrix() @ r0
    trans = t0 + np.array([-0.04, 0.03, 0.02])
    k, (w, h) = sim_rig.TOF_INTRINSICS, sim_rig.TOF_SIZE
    rec = Recorder(tmp_path / "reflector.mcap", compress=True)
    start = 1_800_000_000_000_000_000
    for i, (p_radar, p_tof) in enumerate(sim_pairs(rot, trans, 400, seed=9)):
        stamp = start + i * 50_000_000
        u, v = round(k.fx * p_tof[0] / p_tof[2] + k.cx), round(k.fy * p_tof[1] / p_tof[2] + k.cy)
        depth = np.full((h, w), 6.0, np.float32)  # range along each pixel's ray
        amplitude = np.full((h, w), 100.0, np.float32)
        ray = np.hypot(np.hypot((u - k.cx) / k.fx, (v - k.cy) / k.fy), 1.0)
        depth[v - 3:v + 4, u - 3:u + 4] = p_tof[2] * ray  # the reflector and its mount, brightest at its corner
        amplitude[v - 1:v + 2, u - 1:u + 2], amplitude[v, u] = 3000.0, 5000.0
        frame = ToFFrame(depth_m=depth, amplitude=amplitude, intrinsics=k)
        rec.add("fusewatch/robot1/raw/tof/tof0", ToFFrame.SCHEMA, encode(frame, Header(stamp_ns=stamp)), stamp, stamp)
        x, y, z = (float(c) for c in p_radar)
        target = RadarTarget(range_m=float(np.linalg.norm(p_radar)), radial_velocity_mps=0.0, azimuth_rad=float(np.arctan2(x, y)),
                             elevation_rad=float(np.arcsin(z / np.linalg.norm(p_radar))), xyz_m=(x, y, z), snr_db=30.0, cells=4)
        targets = RadarTargets(targets=[target])
        rec.add("fusewatch/robot1/radar/targets", RadarTargets.SCHEMA, encode(targets, Header(stamp_ns=stamp + 5_000_000)),
                stamp, stamp)
    rec.close()
    out = tmp_path / "calibration.json"
    r = subprocess.run([sys.executable, "-m", "service.cli", "calibrate", "radar-tof", "--config",
                        str(RIGS / "tof-radar.toml"), "--recording", str(tmp_path / "reflector.mcap"), "--out", str(out)],
                       cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    got = json.loads(out.read_text())["radar_tof"]
    err_deg = float(np.degrees(Rotation.from_matrix(np.array(got["rotation"]) @ rot.T).magnitude()))
    err_m = float(np.abs(np.array(got["translation"]) - trans).max())
    print(r.stdout.splitlines()[0], err_deg, err_m)
    assert got["positions"] == 400 and err_deg <= 0.5 and err_m <= 0.01  # the issue's


@pytest.mark.exclusive
def test_the_tof_radar_rig_with_a_recording_in_place_of_its_tof_camera_and_radar(tmp_path: Path) -> None:
    """The rig's hardware path while no public SDK drives the pmd camera: its ToF camera (and here
    its radar too) a `kind = "replay"` of a recording (an MCAP as `fusewatch record` writes,
    raw/tof/tof0 and the radar's cubes on raw/radar/radar0). The two replays keep their recorded
    timing between them, so the early fusion pairs them as it did live; the people a subscriber
    receives are scored against the truth recorded beside them. Measured (seed 5, 8 s): P / R
    0.99 / 0.99, distance 1.0 cm, a radial velocity for 68 % of them (as live)."""
    from schemas import Header, RadarCube, SimTruth, ToFFrame, encode
    from service.evaluate.live import Service
    from service.evaluate.rig_run import TruthView, score_frames, simulated
    from service.recording import Recorder

    rec_path = tmp_path / "tof-radar.mcap"
    rec = Recorder(rec_path, compress=True)
    truths: dict[int, SimTruth] = {}
    for key, body, stamp in GraphRun(simulated(load_config(RIGS / "tof-radar.toml"), 5)).messages(8.0):
        if isinstance(body, (ToFFrame, RadarCube)):
            rec.add(f"fusewatch/robot1/{key}", body.SCHEMA, encode(body, Header(stamp_ns=stamp)), stamp, stamp)
        elif isinstance(body, SimTruth):
            truths[stamp] = body
    rec.close()
    first = min(truths)  # the recording's first message: its sensors tick at the scene's start
    epoch, lead_s = time.time_ns() + int(5e9), 5.0
    cfg = replace_sensors(shipped("tof-radar"), {name: {"kind": "replay", "sensor": cls, "path": str(rec_path),
                                                        "start_after_s": lead_s} for name, cls in (("tof0", "tof"),
                                                                                                   ("radar0", "radar"))})
    cfg.robot = "tofrec"
    cfg.sim.epoch_ns = epoch  # the run's time zero, known: replayed = epoch + lead + (recorded - first)
    people: dict[int, People] = {}
    with Service(cfg, tmp_path) as svc, svc.session() as z:
        z.declare_subscriber("fusewatch/tofrec/people",
                             lambda s: people.__setitem__(decode(s.payload.to_bytes(), People).header.stamp_ns,
                                                          decode(s.payload.to_bytes(), People).body))
        deadline = time.monotonic() + 120
        while time.time_ns() < epoch + int((lead_s + 8.5) * 1e9) and time.monotonic() < deadline:
            svc.check()
            time.sleep(0.2)
    shift = epoch + int(lead_s * 1e9) - first
    frames = [(t - shift, p, truths.get(t - shift)) for t, p in sorted(people.items())]
    assert sum(1 for _, _, t in frames if t is not None) >= 0.8 * 8 * 35  # a ToF frame's people, with its truth
    s = score_frames(frames, TruthView("sim_tof", "tof", 4.5), first, 1.0, speed_min_age_s=0.0).summary()
    print({k: s[k] for k in ("precision", "recall", "distance_median_err_m", "with_radial_velocity")})
    assert s["precision"] >= 0.92 and s["recall"] >= 0.9 and s["distance_median_err_m"] <= 0.05
    assert s["with_radial_velocity"] >= 0.5  # the replayed radar's targets, paired with the replayed ToF


@pytest.mark.exclusive
def test_the_tof_radar_rig_runs_through_real_processes() -> None:
    """Measured (seed 7, 8 s): P / R 0.98 / 0.935-0.98, distance 0.9 cm, speed RMS 0.141 m/s.
    Ten scenes of 15 s (two runs): 0.985 / 0.975-0.977, 1.1 cm, 0.135-0.139 m/s; the lowest scene
    0.968 / 0.953."""
    from schemas import FusedFrame

    fused: list[FusedFrame] = []

    def subscribe(rig: LiveRig) -> None:
        rig.session.declare_subscriber(keys.key(rig.robot, keys.fused("tof0")),
                                       lambda s: fused.append(decode(s.payload.to_bytes(), FusedFrame).body))

    s = live(shipped("tof-radar"), 7, 8.0, also=subscribe)
    assert s["precision"] >= 0.92 and s["recall"] >= 0.9 and s["distance_median_err_m"] <= 0.05
    assert s["speed_rms_err_mps"] <= 0.25 and s["with_radial_velocity"] >= 0.5  # the radar sees the ones who move
    assert fused and fused[-1].unified_form == "tof-radar" and fused[-1].unified is not None
    assert fused[-1].unified.shape == (287, 352, 3)  # depth, amplitude, the radar image
    assert np.count_nonzero(np.stack([f.unified[:, :, 2] for f in fused[-30:] if f.unified is not None])) > 0  # the radar image
    seen = [q for _, p, _ in s["frames"] for q in p.people]
    assert any(q.radial_velocity_mps is not None for q in seen) and all(q.temperature_c is None for q in seen)
    # which sensors saw each person: the ToF camera, and the radar where its velocity is theirs
    assert all("tof0" in q.sources and ("radar0" in q.sources) == (q.radial_velocity_mps is not None) for q in seen)


@pytest.mark.exclusive
def test_the_radar_only_rig_runs_through_real_processes_on_its_simulated_radar() -> None:
    """Scored on the ground against the simulated radar's truth (every person in view within
    4.5 m). Measured (seed 7, 15 s): P / R 0.976-1.0 / 0.914-0.956, speed RMS 0.18 m/s. Ten
    scenes of 15 s (two runs): 0.945-0.967 / 0.935-0.944, 0.177-0.183 m/s; the lowest scene
    0.816-0.920 / 0.890-0.909. Before people seen setting off were no longer held
    (tracker.py _set_off), the held ones no one stood at took P to 0.85-0.86 in two of twelve
    runs, and 12 % had no speed."""
    s = live(shipped("radar-only"), 7, 15.0)
    assert s["precision"] >= 0.85 and s["recall"] >= 0.88
    assert s["speed_rms_err_mps"] <= 0.25 and s["with_speed"] >= 0.9
    seen = [q for _, p, _ in s["frames"] for q in p.people]
    assert all(q.bbox is None and q.temperature_c is None and q.sources == ["radar0"] for q in seen)  # nothing made up
    assert all((q.speed_mps is None) == (q.heading_rad is None) == (q.velocity_mps is None) for q in seen)


# Scenes no choice of the pipeline was made on: picked for this test on 2026-12-25, each rig run on
# them once to set its bounds, never looked at to tune anything. Measured (8 s each, live; 301 /
# 302): thermal-rgbd P / R 0.996 / 0.983, 0.989 / 0.979, speed RMS 0.103, 0.090 m/s; tof-radar
# 0.969-0.976 / 0.952-0.981, 0.981-0.989 / 0.957-0.983, 0.119-0.123, 0.124; camera-laser 0.933-0.981
# / 0.956-0.962, 0.966 / 0.982, 0.19-0.37 (its detector behind on a busy machine), 0.289; radar-only
# 1.0 / 0.918-0.942, 0.970 / 0.900, 0.10-0.13, 0.142.
UNSEEN_SEEDS = (301, 302)
# per rig: (P, R) every scene met, the speed RMS bound (the issue's target where it held)
UNSEEN_BOUNDS = {"thermal-rgbd": (0.92, 0.92, 0.15), "tof-radar": (0.92, 0.92, 0.2), "camera-laser": (0.9, 0.9, 0.45),
                 "radar-only": (0.85, 0.85, 0.25)}


@pytest.mark.exclusive
@pytest.mark.parametrize("name", list(UNSEEN_BOUNDS))
def test_each_rig_through_real_processes_on_scenes_no_choice_looked_at(name: str) -> None:
    """As a subscriber sees each rig (people and sim/truth off the wire, the same matching for
    every rig), on two scenes nothing was tuned on: every person it publishes has a place, and
    precision, recall and speed hold there as on the default scene."""
    cfg = shipped(name)
    if cfg.workers.detect.detector in ("onnx", "late"):
        if not MODEL.is_file():
            pytest.skip(f"{MODEL} not found")
        cfg.workers.detect.model = str(MODEL)
    p_min, r_min, speed_max = UNSEEN_BOUNDS[name]
    for seed in UNSEEN_SEEDS:
        s = live(cfg, seed, 8.0)
        assert s["precision"] >= p_min and s["recall"] >= r_min, (seed, s["precision"], s["recall"])
        assert s["speed_rms_err_mps"] <= speed_max, (seed, s["speed_rms_err_mps"])
        seen = [q for _, p, _ in s["frames"] for q in p.people]
        assert seen and all(q.position_m is not None for q in seen), seed  # a person without a place is of no use


def test_a_rig_without_an_image_is_scored_on_the_ground() -> None:
    from schemas import Person, SimTruth, TruthPerson
    from service.evaluate.scoring import Score, score_frame

    def truth_person(i: int, x: float, y: float, visible: bool = True) -> TruthPerson:
        return TruthPerson(id=i, distance_m=float(np.hypot(x, y)), position_m=(x, y, 0.9), temperature_c=34.0,
                           velocity_mps=(0.0, 1.0), visible=visible, visible_fraction=1.0 if visible else 0.0)

    truth = SimTruth(people=[truth_person(1, 2.0, 0.0), truth_person(2, 3.0, 1.0), truth_person(3, 2.0, -3.0, False)])
    placed = [(2.3, 0.1), (4.0, -1.0), (2.1, -2.9)]  # by 1; by no one; by 3, whom the radar cannot see
    people = [Person(id=10 + i, stamp_ns=0, bbox=None, confidence=0.9, position_m=(x, y, 0.9), speed_mps=1.2, age_s=2.0)
              for i, (x, y) in enumerate(placed)]
    s = Score()
    score_frame(s, People(people=people), truth, 0.05, max_d=4.5, view=None)
    assert (s.tp, s.fp, s.fn) == (1, 1, 1) and s.speed_err == [pytest.approx(0.2)]


def test_eval_sim_scores_a_rig_with_every_process_step_on_one_clock() -> None:
    import json

    r = subprocess.run([sys.executable, "-m", "service.cli", "eval", "--sim", "--rig", str(RIGS / "radar-only.toml"),
                        "--seeds", "3", "--seconds", "8", "--json"], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    rows = [json.loads(line) for line in r.stdout.splitlines()]
    assert [row["seed"] for row in rows] == [3, "all"] and rows[-1]["rig"] == "radar-only"
    total = rows[-1]
    print(total)
    # measured: precision 0.92, recall 0.79 (people who stood still from the start are never seen)
    assert total["tp"] + total["fn"] > 100 and total["precision"] >= 0.85 and total["recall"] >= 0.65
    assert total["temperature_median_err_c"] != total["temperature_median_err_c"]  # NaN: no thermal camera, none made up


@pytest.mark.exclusive
def test_eval_sim_live_scores_a_rig_through_real_processes_from_the_command_line() -> None:
    import json

    r = subprocess.run([sys.executable, "-m", "service.cli", "eval", "--sim", "--rig", str(RIGS / "radar-only.toml"),
                        "--live", "--seeds", "3", "--seconds", "6", "--speed-from-age", "0", "--json"], cwd=ROOT,
                       capture_output=True, text=True, timeout=180)
    assert r.returncode == 0, r.stderr
    rows = [json.loads(line) for line in r.stdout.splitlines()]
    assert [row["seed"] for row in rows] == [3, "all"] and all(row["live"] for row in rows)
    total = rows[-1]
    print(total)
    # 5 s scored (the first second after the first people message is the tracks' start) at 20 Hz
    assert 90 <= total["truth_frames"] <= 110 and total["people_frames"] >= 0.9 * total["truth_frames"]
    # radar-only's recall is 0.74-0.79 on the one clock (people who stand from the start are never
    # seen); live, over 5 s, it has measured 0.78 and above
    assert total["tp"] > 100 and total["precision"] >= 0.8 and total["recall"] >= 0.7
