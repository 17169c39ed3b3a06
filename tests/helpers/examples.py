"""One example of every message, with arrays of every kind, for transport tests."""

from __future__ import annotations

import numpy as np

from schemas import messages as m

K = m.Intrinsics(fx=400, fy=400, cx=320, cy=240)


def examples() -> list[m.Message]:
    rng = np.random.default_rng(1)
    return [
        m.ThermalFrame(counts=rng.integers(0, 65535, (24, 32), dtype=np.uint16), celsius_per_count=0.01, celsius_offset=-273.15),
        m.RGBDFrame(color=rng.integers(0, 255, (48, 64, 3), dtype=np.uint8),
                    depth=rng.integers(0, 9000, (48, 64), dtype=np.uint16), intrinsics=K),
        m.ToFFrame(depth_m=rng.random((29, 35), dtype=np.float32), amplitude=rng.random((29, 35), dtype=np.float32),
                   intrinsics=K),
        m.RadarCube(adc=(rng.random((4, 24, 64)) + 1j * rng.random((4, 24, 64))).astype(np.complex64), carrier_hz=60e9,
                    bandwidth_hz=1e9, sample_rate_hz=2e6, chirp_duration_s=32e-6, chirp_period_s=4e-4,
                    rx_positions_lambda=[(0, 0), (0.5, 0), (0, 0.5), (0.5, 0.5)]),
        m.RadarPoints(xyz_m=rng.random((5, 3), dtype=np.float32), radial_velocity_mps=rng.random(5, dtype=np.float32),
                      snr_db=rng.random(5, dtype=np.float32)),
        m.LaserScan(angle_min_rad=-1.57, angle_increment_rad=0.0087, range_min_m=0.05, range_max_m=10,
                    ranges_m=rng.random(361, dtype=np.float32)),
        m.FusedFrame(color=rng.integers(0, 255, (48, 64, 3), dtype=np.uint8), depth_m=rng.random((48, 64), dtype=np.float32),
                     thermal_c=rng.random((48, 64), dtype=np.float32), unified=rng.integers(0, 255, (48, 64), dtype=np.uint8),
                     unified_form="gray:0.3", intrinsics=K),
        m.RadarTargets(targets=[m.RadarTarget(range_m=2, radial_velocity_mps=0.5, azimuth_rad=0.1, elevation_rad=0,
                                              xyz_m=(0.2, 2, 0), snr_db=20, cells=3)]),
        m.RangeDopplerMap(power_db=rng.random((24, 32), dtype=np.float32), range_resolution_m=0.15, velocity_resolution_mps=0.26),
        m.People(people=[m.Person(id=1, stamp_ns=5, bbox=(1, 2, 3, 4), confidence=0.9, distance_m=2.0, temperature_c=34.0)]),
        m.Obstacles(obstacles=[m.Obstacle(id=1, center_m=(2, 0), radius_m=0.5)]),
        m.RobotPose(x_m=3.0, y_m=-1.5, yaw_rad=0.4),
        m.FleetPeople(people=[m.FleetPerson(id=1, position_m=(2, 0), confidence=0.9, last_seen_ns=5,
                                            seen_by=[m.FleetSighting(robot="r1", id=4, stamp_ns=5)], zones=["dock"])],
                      robots=[m.FleetRobot(robot="r1", status="live", pose=(3.0, -1.5, 0.4))], zones={"dock": 1}),
        m.FleetHistory.of([(5, "r1", 4, 1, 2.0, 0.0, None, None, 36.5), (7, "r2", 1, 1, 2.1, 0.1, 0.5, 0.0, None)]),
        m.ZoneEvent(zone="dock", person=1, kind="entered", stamp_ns=5),
        m.ZoneMinutes(minutes=[m.ZoneMinute(minute_ns=60_000_000_000, zone="dock", people=3)]),
        m.Terrain(vegetation_fraction=0.2, warm_fraction=0.1, mask_png=b"\x89PNG", sector_passable=[1.0, 0.5],
                  sector_bearing_deg=[90.0, 270.0], panorama=True),
        m.SimTruth(people=[m.TruthPerson(id=1, distance_m=2, position_m=(2, 0, 1), temperature_c=34, velocity_mps=(1, 0),
                                         visible=True)]),
        m.Health(process="x"),
        m.ConfigSnapshot(config={"robot": "r"}),
        m.Calibration(version="v1", sections={"thermal": {"h_px": 1.0}}),
    ]
