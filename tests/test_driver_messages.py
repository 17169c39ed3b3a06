"""Every hardware driver's messages (through its emulator) pass the same codec and worker tests as
the simulator's: the workers take them as they take simulated frames."""

from __future__ import annotations

import time
from pathlib import Path

import cv2
import numpy as np

from drivers.camera.driver import CameraStep, ColorCamera
from drivers.rplidar.driver import Rplidar, RplidarStep
from drivers.rplidar.emulator import RplidarEmulator
from drivers.seek.driver import SeekStep, SeekThermal, simulated_scene
from drivers.seek.emulator import SeekEmulator
from drivers.seek.protocol import COMPACT_PRO
from drivers.sick.driver import SickLMS, SickStep
from drivers.sick.emulator import SickEmulator
from schemas import FusedFrame, Header, LaserScan, People, RGBDFrame, ThermalFrame, decode, encode
from service import keys
from service.runtime import Context, Emit, Step
from tests.helpers.steps import START_S, config, node, only


def first(step: Step, timeout: float = 10.0) -> Emit:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        out = step.poll(Context(now_ns=time.time_ns()))
        if out:
            step.close()
            return out[0]
    raise AssertionError(f"{type(step).__name__} published nothing")


def wire(e: Emit) -> Emit:
    """Through the codec both ways, as a subscriber gets it."""
    env = decode(encode(e.body, Header(robot="r", source="drv", frame_id=e.frame_id, stamp_ns=e.stamp_ns)))
    return Emit(e.key, env.body, env.header.stamp_ns, env.header.frame_id)


def test_the_workers_take_every_drivers_messages(tmp_path: Path) -> None:
    cfg = config()
    seek = SeekStep(SeekThermal(name="thermal0"), cfg,
                    backend=SeekEmulator(COMPACT_PRO, simulated_scene(cfg, COMPACT_PRO), rate_hz=30))
    sick_emu = SickEmulator(tmp_path / "lms", lambda: np.full(361, 3.0, np.float32))
    rp_emu = RplidarEmulator(tmp_path / "rp", lambda: (np.arange(0.0, 360.0), np.full(360, 2.5, np.float32)))
    video = tmp_path / "v.avi"
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"MJPG"), 10.0, (640, 480))
    writer.write(np.full((480, 640, 3), 90, np.uint8))
    writer.release()
    try:
        thermal = wire(first(seek))
        scans = [wire(first(SickStep(SickLMS(name="laser0", port=str(sick_emu.path), baud=500000)))),
                 wire(first(RplidarStep(Rplidar(name="laser0", port=str(rp_emu.path)))))]
    finally:
        sick_emu.close()
        rp_emu.close()
    colour = wire(first(CameraStep(ColorCamera(name="rgbd0", source=str(video)))))
    assert isinstance(thermal.body, ThermalFrame) and isinstance(colour.body, RGBDFrame)
    assert all(isinstance(s.body, LaserScan) for s in scans)

    fusion, detect = node("fusion", cfg), node("detect", cfg)
    fusion.now_s = detect.now_s = START_S
    assert fusion.feed(keys.raw("thermal", "thermal0"), thermal.body, int(START_S * 1e9)) == []
    (fused,) = fusion.feed(keys.raw("rgbd", "rgbd0"), colour.body, int(START_S * 1e9))
    assert isinstance(fused.body, FusedFrame) and fused.body.thermal_c is not None  # the Seek frame registered
    for s in scans:
        assert detect.feed(keys.raw("laser", "laser0"), s.body, int(START_S * 1e9)) == []
    for k in range(4):  # the same scene a few frames running: tracks are born after three hits
        detect.now_s = START_S + k / 30
        people = only(detect.feed(fused.key, fused.body, fused.stamp_ns + k * 33_333_333), keys.PEOPLE).body
    # the people of the Seek's frame, warm against the room (its factory radiometry, uncalibrated
    # here, reads them at 26-38 °C)
    assert isinstance(people, People) and people.people, people
    assert all("thermal0" in p.sources and p.temperature_c is not None and 22 < p.temperature_c < 42
               for p in people.people), people
    assert fusion.health().decode_errors == {} and detect.health().decode_errors == {}


def test_a_video_camera_and_an_rplidar_run_as_processes_of_the_service(tmp_path: Path, endpoint: str, spawn) -> None:
    """`fusewatch run` with a colour camera (a video file, through OpenCV) and an RPLIDAR (its
    emulator on a pty): a subscriber gets their frames and scans, the fused frames without depth,
    and people; the laser's health says the lidar is open."""
    import threading

    from schemas import Health
    from tests.conftest import session, wait_for, write_config

    video = tmp_path / "walk.avi"
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"MJPG"), 10.0, (640, 480))
    for i in range(20):
        writer.write(np.full((480, 640, 3), 60 + 5 * i, np.uint8))
    writer.release()
    emu = RplidarEmulator(tmp_path / "rp", lambda: (np.arange(0.0, 360.0), np.full(360, 2.5, np.float32)))
    cfg = write_config(tmp_path / "c.toml", endpoint, robot="hw", extra=(
        "[workers.radar]\nenabled = false\n[workers.detect]\ndetector = \"hog\"\nradar_targets = false\n"
        f"[[sensors]]\nname = \"rgbd0\"\nkind = \"camera\"\nsource = \"{video}\"\nloop = true\n"
        f"[[sensors]]\nname = \"laser0\"\nkind = \"rplidar\"\nport = \"{emu.path}\"\n"))
    got: dict[str, list[object]] = {"rgbd": [], "laser": [], "fused": [], "people": []}
    health: dict[str, Health] = {}
    lock = threading.Lock()

    def keep(kind: str, schema: type) -> object:
        def on(s: object) -> None:
            with lock:
                got[kind].append(decode(s.payload.to_bytes(), schema).body)  # type: ignore[attr-defined]
        return on

    try:
        spawn("run", "--config", str(cfg), name="run")
        with session(endpoint) as z:
            z.declare_subscriber("fusewatch/hw/raw/rgbd/rgbd0", keep("rgbd", RGBDFrame))
            z.declare_subscriber("fusewatch/hw/raw/laser/laser0", keep("laser", LaserScan))
            z.declare_subscriber("fusewatch/hw/fused/rgbd0", keep("fused", FusedFrame))
            z.declare_subscriber("fusewatch/hw/people", keep("people", People))
            z.declare_subscriber("fusewatch/hw/health/*", lambda s: health.__setitem__(
                decode(s.payload.to_bytes(), Health).body.process, decode(s.payload.to_bytes(), Health).body))
            wait_for(lambda: all(len(v) >= 5 for v in got.values()), 90, what="frames, scans, fused frames and people")
            wait_for(lambda: "laser0" in health, 10, what="the laser's health")
    finally:
        emu.close()
    assert all(isinstance(f, RGBDFrame) and f.depth is None for f in got["rgbd"])
    assert all(isinstance(f, FusedFrame) and f.depth_m is None for f in got["fused"])
    assert all(isinstance(s, LaserScan) and len(s.ranges_m) == 360 for s in got["laser"])
    assert health["laser0"].info["lidar_opens"] == 1 and health["laser0"].info["health"] == "good"
