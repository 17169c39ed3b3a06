"""The SICK LMS200 and RPLIDAR drivers against emulators of their protocols on real pseudo-terminal
pairs, fed by the simulator's laser scans: the scans arrive intact through noise, bad checksums,
cut telegrams, a baud-rate switch, resends, a power cycle and a disconnect."""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from drivers.rplidar.driver import Rplidar, RplidarStep
from drivers.rplidar.emulator import RplidarEmulator
from drivers.sick.driver import SickLMS, SickStep
from drivers.sick.emulator import SickEmulator
from drivers.sim.frames import laser_scan
from drivers.sim.scene import build_scene
from schemas import LaserScan
from service.config import SimScene
from service.runtime import Context, Emit, Step
from tests.conftest import SHARED
from tests.helpers.steps import polls_for


def scan_source(angles_rad: np.ndarray) -> Callable[[], np.ndarray]:
    """The simulated room with people walking, scanned at ANGLES as time goes on."""
    scene = build_scene(SimScene(seed=3))
    rng = np.random.default_rng(0)
    t0 = time.monotonic()
    return lambda: laser_scan(scene, time.monotonic() - t0, rng, angles=angles_rad)


def until(step: Step, pred: Callable[[], bool], timeout: float) -> float:
    t0 = time.monotonic()
    while not pred() and time.monotonic() - t0 < timeout:
        step.poll(Context(now_ns=time.time_ns()))
    assert pred(), f"not within {timeout} s: degraded {step.degraded}, errors {step.decode_errors}"
    return time.monotonic() - t0


def matches(received: list[Emit], sent: list[np.ndarray], tol_m: float, beyond_m: float) -> int:
    """How many received scans equal a scan the emulator sent (NaN where it sent no return)."""
    n = 0
    for e in received:
        assert isinstance(e.body, LaserScan)
        got = e.body.ranges_m
        for want in sent:
            if want.shape != got.shape:
                continue
            absent = ~np.isfinite(want) | (want >= beyond_m)
            if np.array_equal(np.isnan(got), absent) and np.nanmax(np.abs(got - want)[~absent], initial=0) <= tol_m:
                n += 1
                break
    return n


@pytest.fixture
def sick(tmp_path: Path):
    emu = SickEmulator(tmp_path / "lms", scan_source(np.radians(np.arange(-90, 90.01, 0.5))))
    yield emu
    emu.close()


@pytest.mark.parametrize("baud", [38400, 500000])
def test_sick_scans_arrive_intact_at_the_switched_baud_rate(sick: SickEmulator, baud: int) -> None:
    step = SickStep(SickLMS(name="laser0", port=str(sick.path), baud=baud))
    out = polls_for(step, 2.0)
    assert sick.baud == baud and len(out) >= (5 if baud == 38400 else 40)
    scan = out[-1].body
    assert isinstance(scan, LaserScan) and len(scan.ranges_m) == 361
    assert scan.angle_min_rad == pytest.approx(-math.pi / 2) and scan.angle_increment_rad == pytest.approx(math.radians(0.5))
    assert matches(out, sick.faults.sent_scans, 0.0006, 8.183) == len(out)  # mm resolution; beyond 8 m is NaN
    assert np.isnan(scan.ranges_m).any() and not np.isinf(scan.ranges_m).any()
    assert out[-1].stamp_ns < time.time_ns()
    step.close()


def test_sick_noise_bad_crc_cut_telegrams_and_naks_are_counted_and_skipped(sick: SickEmulator) -> None:
    step = SickStep(SickLMS(name="laser0", port=str(sick.path), baud=500000))
    assert polls_for(step, 1.0)
    sick.faults.noise, sick.faults.bad_crc, sick.faults.cut = 3, 2, 2
    out = polls_for(step, 1.5)
    assert step.decode_errors["bad-crc"] >= 2 and step.decode_errors["skipped-bytes"] > 0
    assert len(out) >= 20 and matches(out, sick.faults.sent_scans, 0.0006, 8.183) == len(out)  # never a corrupt scan
    # a NAKed request is sent again: restart the driver with the scanner still streaming at 500k
    step.close()
    sick.faults.nak = 1
    step = SickStep(SickLMS(name="laser0", port=str(sick.path), baud=500000))
    assert len(polls_for(step, 2.0)) >= 20 and sick.faults.nak == 0 and not step.degraded
    step.close()


def test_sick_disconnect_and_power_cycle_are_said_and_recovered(sick: SickEmulator) -> None:
    step = SickStep(SickLMS(name="laser0", port=str(sick.path), baud=38400))
    assert polls_for(step, 1.5)
    sick.disconnect()
    assert until(step, lambda: "scanner-unplugged" in step.degraded, 2.0) <= 1.0
    assert step.decode_errors["port-gone"] == 1
    sick.reconnect()
    sick.power_cycle()  # back at 9600 baud, not streaming: the driver sets it up again
    until(step, lambda: step.info["scanner_opens"] == 2 and not step.degraded, 8.0)
    assert polls_for(step, 1.0)
    sick.power_cycle()  # a scanner that restarts under a running driver goes quiet: noticed, set up again
    assert until(step, lambda: "no-frames" in step.degraded, 3.0) <= 1.5
    until(step, lambda: step.info["scanner_opens"] == 3, 10.0)
    assert polls_for(step, 1.5)
    step.close()


@pytest.fixture
def rplidar(tmp_path: Path):
    angles_cw = np.arange(0.0, 360.0, 1.0)
    source = scan_source(np.radians(-angles_cw))  # the lidar turns clockwise

    def revolution() -> tuple[np.ndarray, np.ndarray]:
        return angles_cw, source()

    emu = RplidarEmulator(tmp_path / "rplidar", revolution)
    yield emu
    emu.close()


def rplidar_sent(emu: RplidarEmulator) -> list[np.ndarray]:
    """The revolutions the emulator sent, as the driver's bins (counter-clockwise from -180°)."""
    out = []
    for angles_cw, dists in emu.faults.sent:
        ranges = np.full(360, np.nan, np.float32)
        ranges[np.round(-angles_cw + 180.0).astype(int) % 360] = dists
        out.append(ranges)
    return out


def test_rplidar_revolutions_arrive_intact(rplidar: RplidarEmulator) -> None:
    step = RplidarStep(Rplidar(name="laser0", port=str(rplidar.path)))
    out = polls_for(step, 2.5)
    assert len(out) >= 8 and step.info["health"] == "good" and step.info["firmware"] == "1.29"
    scan = out[-1].body
    assert isinstance(scan, LaserScan) and len(scan.ranges_m) == 360
    assert scan.angle_min_rad == pytest.approx(-math.pi) and scan.angle_increment_rad == pytest.approx(math.radians(1))
    assert matches(out, rplidar_sent(rplidar), 0.0003, 16.38) == len(out)  # q2 mm
    rplidar.faults.noise = 2
    out = polls_for(step, 1.5)
    assert step.decode_errors["skipped-bytes"] >= 3 and matches(out, rplidar_sent(rplidar), 0.0003, 16.38) >= len(out) - 2
    step.close()


def test_rplidar_bad_descriptor_and_disconnect_recover(rplidar: RplidarEmulator) -> None:
    rplidar.faults.bad_descriptor = 1  # the first SCAN after start answers garbage: stop, flush, reconnect
    step = RplidarStep(Rplidar(name="laser0", port=str(rplidar.path)))
    out = polls_for(step, 3.0)
    assert step.decode_errors["bad-descriptor"] == 1 and len(out) >= 5 and step.info["lidar_opens"] == 1
    rplidar.disconnect()
    assert until(step, lambda: "lidar-unplugged" in step.degraded, 2.0) <= 1.0
    rplidar.reconnect()
    until(step, lambda: step.info["lidar_opens"] == 2, 8.0)
    assert polls_for(step, 1.5) and not step.degraded
    step.close()


def test_a_scanner_plugged_in_after_start_is_waited_for_and_its_loss_marks_the_people(tmp_path: Path, endpoint: str,
                                                                                      spawn) -> None:
    """Under the supervisor: the SICK port is not there at start (a warning, not an error), the
    driver waits; plugged in, scans flow; unplugged, health says so and the people the laser
    feeds are marked; plugged back, they flow again. No process is restarted."""
    from schemas import Health, People, decode
    from tests.conftest import session, wait_for, write_config

    port = tmp_path / "lms"
    cfg = write_config(tmp_path / "c.toml", endpoint, robot="sick", extra=(
        "[workers.radar]\nenabled = false\n[workers.detect]\nradar_targets = false\n"
        "[[sensors]]\nname = \"rgbd0\"\nkind = \"sim_rgbd\"\nrate_hz = 10\n"
        "[[sensors]]\nname = \"thermal0\"\nkind = \"sim_thermal\"\n"
        f"[[sensors]]\nname = \"laser0\"\nkind = \"sick_lms\"\nport = \"{port}\"\nbaud = 500000\n"))
    run = spawn("run", "--config", str(cfg), name="run")
    health: dict[str, Health] = {}
    people: list[People] = []
    scans: list[float] = []
    with session(endpoint) as z:
        z.declare_subscriber("fusewatch/sick/health/*", lambda s: health.__setitem__(
            decode(s.payload.to_bytes(), Health).body.process, decode(s.payload.to_bytes(), Health).body))
        z.declare_subscriber("fusewatch/sick/people", lambda s: people.append(decode(s.payload.to_bytes(), People).body))
        z.declare_subscriber("fusewatch/sick/raw/laser/laser0", lambda s: scans.append(time.monotonic()))
        wait_for(lambda: "scanner-unplugged" in health.get("laser0", Health(process="x")).degraded, 60,
                 what="laser0 to say its scanner is not there")
        assert f"warning: {port}: (port): no such device (sensor laser0); the driver waits" in run.output()
        pids = {name: h.pid for name, h in health.items()}
        emu = SickEmulator(port, scan_source(np.radians(np.arange(-90, 90.01, 0.5))))
        try:
            wait_for(lambda: len(scans) > 10, 30, what="scans once the scanner is plugged in")
            wait_for(lambda: people and people[-1].people and all("laser" not in p.degraded for p in people[-1].people), 30,
                     what="people with the laser's ranges")
            emu.disconnect()
            lost = time.monotonic()
            wait_for(lambda: "scanner-unplugged" in health["laser0"].degraded, 5, what="health to say the scanner is gone")
            assert time.monotonic() - lost < 2.5  # within a second at the driver, plus one health period
            wait_for(lambda: people[-1].people and all("laser" in p.degraded for p in people[-1].people), 5,
                     what="people marked degraded by the lost laser")
            emu.reconnect()
            emu.power_cycle()
            n = len(scans)
            wait_for(lambda: len(scans) > n + 10 and not health["laser0"].degraded, 30, what="scans again")
        finally:
            emu.close()
        assert {name: h.pid for name, h in health.items() if name in pids} == pids  # nothing was restarted


def test_legs_are_found_in_a_scan_and_paired_into_people() -> None:
    """A wall 3 m ahead and, 1.5 m in front of it, two leg-sized arcs 0.3 m apart: two legs, one
    person; the wall is no leg."""
    from service.laser.legs import legs, people_from_legs

    angles = np.deg2rad(np.arange(-90, 90, 0.35))
    ranges = 3.0 / np.maximum(np.cos(angles), 1e-3)  # the wall x = 3
    for cy in (-0.15, 0.15):  # legs of radius 6 cm centred at (1.5, cy)
        c = np.array([1.5, cy])
        d = np.stack([np.cos(angles), np.sin(angles)], axis=1)
        b = d @ c
        disc = b * b - (c @ c - 0.06 ** 2)
        hit = disc > 0
        ranges = np.where(hit, np.minimum(ranges, b - np.sqrt(np.where(hit, disc, 0))), ranges)
    found = legs(ranges.astype(np.float32), float(angles[0]), float(np.deg2rad(0.35)))
    assert len(found) == 2 and np.allclose(sorted(found[:, 1]), [-0.15, 0.15], atol=0.04)
    people = people_from_legs(found)
    assert len(people) == 1 and np.allclose(people[0], [1.47, 0.0], atol=0.05)


LEGS = SHARED / "data" / "laser_leg_tracker" / "training_scans_res0.33"


@pytest.mark.skipif(not LEGS.exists(), reason="../shared/data/laser_leg_tracker is not there")
def test_eval_laser_on_the_leg_tracker_recordings() -> None:
    from service.evaluate.laser import evaluate

    result = evaluate(LEGS)
    print({k: v for k, v in result.items() if k != "files"})
    assert result["annotated_legs"] == 1164 and len(result["files"]) == 4  # type: ignore[arg-type]
    assert result["recall"] >= 0.85 and result["precision"] >= 0.65  # measured 0.892 / 0.71
    (neg,) = result["negative"]  # type: ignore[misc]
    assert neg["scans"] > 1000
