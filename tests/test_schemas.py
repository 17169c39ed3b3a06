"""Every message survives the wire: hypothesis-generated contents round-trip exactly."""

from __future__ import annotations

import json

import msgpack
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from pydantic import BaseModel

from schemas import MESSAGES, Header, SchemaError, decode, encode
from schemas import messages as m
from schemas.export import export

finite = st.floats(allow_nan=False, allow_infinity=False, width=32, min_value=-1e6, max_value=1e6)
positive = st.floats(min_value=1e-3, max_value=1e9, allow_nan=False, allow_infinity=False)
small = st.integers(1, 6)
name = st.text(st.characters(whitelist_categories=("L", "N")), min_size=1, max_size=8)


def arr(dtype: str, ndim: int, last: int | None = None, size: tuple[int, int] | None = None):
    """Arrays of ``dtype``; ``size`` fixes the first two dimensions (images of one frame share them)."""
    dims = [st.just(size[0]), st.just(size[1])] + [small] * (ndim - 2) if size else [small] * ndim
    if last:
        dims[-1] = st.just(last)
    shape = st.tuples(*dims)
    if dtype == "complex64":
        elements = st.complex_numbers(max_magnitude=1e3, allow_nan=False, allow_infinity=False, width=64)
    elif dtype.startswith("float"):
        elements = st.floats(-1e3, 1e3, width=32)
    else:
        elements = None
    return shape.flatmap(lambda s: hnp.arrays(np.dtype(dtype), s, elements=elements))


intr = st.builds(m.Intrinsics, fx=positive, fy=positive, cx=finite, cy=finite)
vec3 = st.tuples(finite, finite, finite)
vec2 = st.tuples(finite, finite)
box = st.tuples(finite, finite, finite, finite)
person = st.builds(m.Person, id=st.integers(0, 10**6), stamp_ns=st.integers(0, 2**62), bbox=box,
                   confidence=st.floats(0, 1), sources=st.lists(name, max_size=3),
                   distance_m=st.none() | finite, position_m=st.none() | vec3, temperature_c=st.none() | finite,
                   velocity_mps=st.none() | vec2, speed_mps=st.none() | finite, heading_rad=st.none() | finite,
                   radial_velocity_mps=st.none() | finite, age_s=st.floats(0, 1e5), degraded=st.lists(name, max_size=3))
target = st.builds(m.RadarTarget, range_m=st.floats(0, 100), radial_velocity_mps=finite, azimuth_rad=finite,
                   elevation_rad=finite, xyz_m=vec3, base_xyz_m=st.none() | vec3, snr_db=finite, cells=st.integers(1, 99))

STRATEGIES = {
    m.ThermalFrame: st.builds(m.ThermalFrame, counts=arr("uint16", 2), celsius_per_count=positive, celsius_offset=finite),
    m.RGBDFrame: st.tuples(small, small).flatmap(lambda hw: st.builds(
        m.RGBDFrame, color=arr("uint8", 3, 3, hw), depth=arr("uint16", 2, size=hw),
        depth_encoding=st.sampled_from(["mm", "kinect_raw"]), intrinsics=intr)),
    m.ToFFrame: st.tuples(small, small).flatmap(lambda hw: st.builds(
        m.ToFFrame, depth_m=arr("float32", 2, size=hw), amplitude=arr("float32", 2, size=hw), intrinsics=intr)),
    m.RadarCube: st.builds(m.RadarCube, adc=arr("complex64", 3) | arr("float32", 3), carrier_hz=positive,
                           bandwidth_hz=positive, sample_rate_hz=positive, chirp_duration_s=positive,
                           chirp_period_s=positive, num_tx=st.integers(1, 3), rx_positions_lambda=st.lists(vec2, max_size=4)),
    m.RadarPoints: st.builds(m.RadarPoints, xyz_m=arr("float32", 2, 3), radial_velocity_mps=arr("float32", 1),
                             snr_db=arr("float32", 1), frame_number=st.integers(0, 10**6)),
    m.LaserScan: st.builds(m.LaserScan, angle_min_rad=finite, angle_increment_rad=positive, range_min_m=st.floats(0, 1),
                           range_max_m=positive, ranges_m=arr("float32", 1)),
    m.FusedFrame: st.tuples(small, small).flatmap(lambda hw: st.builds(
        m.FusedFrame, color=arr("uint8", 3, 3, hw), depth_m=arr("float32", 2, size=hw),
        thermal_c=st.none() | arr("float32", 2, size=hw), unified=st.none() | arr("uint8", 2, size=hw),
        unified_form=name, intrinsics=intr, calibration_version=name, skew_ns=st.integers(-10**9, 10**9))),
    m.RadarTargets: st.builds(m.RadarTargets, targets=st.lists(target, max_size=4)),
    m.RangeDopplerMap: st.builds(m.RangeDopplerMap, power_db=arr("float32", 2), range_resolution_m=positive,
                                 velocity_resolution_mps=positive),
    m.People: st.builds(m.People, people=st.lists(person, max_size=4)),
    m.Obstacles: st.builds(m.Obstacles, frame=name, obstacles=st.lists(st.builds(
        m.Obstacle, id=st.integers(0, 99), center_m=vec2, radius_m=positive, velocity_mps=st.none() | vec2), max_size=3),
        robot_pose=st.none() | vec3),
    m.RobotPose: st.builds(m.RobotPose, frame=name, x_m=finite, y_m=finite, yaw_rad=finite),
    m.FleetPeople: st.builds(m.FleetPeople, people=st.lists(st.builds(
        m.FleetPerson, id=st.integers(0, 99), position_m=vec2, velocity_mps=st.none() | vec2,
        temperature_c=st.none() | finite, confidence=st.floats(0, 1), last_seen_ns=st.integers(0, 2**62),
        seen_by=st.lists(st.builds(m.FleetSighting, robot=name, id=st.integers(0, 99), stamp_ns=st.integers(0, 2**62)),
                         max_size=3), zones=st.lists(name, max_size=2)), max_size=3),
        robots=st.lists(st.builds(m.FleetRobot, robot=name, status=st.sampled_from(["live", "stale", "gone"]),
                                  pose=st.none() | vec3, degraded=st.lists(name, max_size=2)), max_size=3),
        zones=st.dictionaries(name, st.integers(0, 99), max_size=2)),
    m.FleetHistory: st.builds(m.FleetHistory.of, truncated=st.booleans(), rows=st.lists(st.tuples(
        st.integers(0, 2**62), name, st.integers(0, 99), st.integers(0, 99), finite, finite, st.none() | finite,
        st.none() | finite, st.none() | finite), max_size=3)),
    m.ZoneMinutes: st.builds(m.ZoneMinutes, minutes=st.lists(st.builds(
        m.ZoneMinute, minute_ns=st.integers(0, 2**62), zone=name, people=st.integers(0, 999)), max_size=3)),
    m.ZoneEvent: st.builds(m.ZoneEvent, zone=name, person=st.integers(0, 99), kind=st.sampled_from(["entered", "left"]),
                           stamp_ns=st.integers(0, 2**62)),
    m.Terrain: st.builds(m.Terrain, vegetation_fraction=st.floats(0, 1), warm_fraction=st.floats(0, 1),
                         mask_png=st.none() | st.binary(max_size=64), thresholds=st.lists(st.integers(0, 255), max_size=2),
                         sector_passable=st.lists(st.floats(0, 1), max_size=4)),
    m.SimTruth: st.builds(m.SimTruth, scenario=name, people=st.lists(st.builds(
        m.TruthPerson, id=st.integers(0, 99), distance_m=finite, position_m=vec3, temperature_c=finite,
        velocity_mps=vec2, visible=st.booleans(), visible_fraction=st.floats(0, 1),
        boxes=st.dictionaries(name, box, max_size=2)), max_size=3),
        calibrations=st.dictionaries(name, st.dictionaries(name, finite, max_size=3), max_size=2)),
    m.Health: st.builds(m.Health, process=name, pid=st.integers(0, 10**6), rates_in_hz=st.dictionaries(name, finite, max_size=3),
                        drops=st.dictionaries(name, st.integers(0, 10**6), max_size=3),
                        latency_ms=st.dictionaries(name, st.builds(m.StageLatency, p50_ms=finite, p99_ms=finite,
                                                                   count=st.integers(0, 1000)), max_size=2),
                        last_error=st.none() | st.text(max_size=20)),
    m.ConfigSnapshot: st.builds(m.ConfigSnapshot, config=st.dictionaries(name, st.integers(-2**63, 2**63 - 1) | name,
                                                                         max_size=4)),
    m.Calibration: st.builds(m.Calibration, version=name, path=name, sections=st.dictionaries(name, finite, max_size=3)),
}

header = st.builds(Header, robot=name, source=name, frame_id=name, seq=st.integers(0, 2**40),
                   stamp_ns=st.integers(0, 2**62), stages=st.dictionaries(name, st.integers(0, 2**62), max_size=3))


def test_every_message_has_a_strategy() -> None:
    assert {cls.SCHEMA for cls in STRATEGIES} == set(MESSAGES)


def _equal(a: object, b: object) -> bool:
    if isinstance(a, np.ndarray):
        return isinstance(b, np.ndarray) and a.dtype == b.dtype and a.shape == b.shape and \
            np.array_equal(a, b, equal_nan=a.dtype.kind in "fc")  # NaN: unknown, on both sides
    if isinstance(a, (list, tuple)):
        return isinstance(b, (list, tuple)) and len(a) == len(b) and all(_equal(x, y) for x, y in zip(a, b))
    if isinstance(a, dict):
        return isinstance(b, dict) and a.keys() == b.keys() and all(_equal(a[k], b[k]) for k in a)
    if isinstance(a, BaseModel):
        return type(a) is type(b) and all(_equal(getattr(a, f), getattr(b, f)) for f in type(a).model_fields)
    return a == b


@pytest.mark.parametrize("cls", list(STRATEGIES), ids=lambda c: c.SCHEMA)
@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_round_trip(cls, data) -> None:
    msg = data.draw(STRATEGIES[cls])
    hdr = data.draw(header)
    env = decode(encode(msg, hdr), cls)
    assert env.schema == cls.SCHEMA
    assert env.header == hdr
    assert _equal(msg, env.body)


def test_arrays_decode_without_copy() -> None:
    frame = m.ThermalFrame(counts=np.arange(12, dtype=np.uint16).reshape(3, 4), celsius_per_count=0.01, celsius_offset=-273.15)
    payload = encode(frame, Header())
    body = decode(payload, m.ThermalFrame).body
    assert not body.counts.flags.owndata  # a view on the received bytes (numpy.frombuffer)
    raw = msgpack.unpackb(payload)
    assert raw["body"]["counts"]["dtype"] == "<u2" and raw["body"]["counts"]["shape"] == [3, 4]


@pytest.mark.parametrize("mutate, why", [
    (lambda d: d.update(schema="Nope/9"), "unknown schema"),
    (lambda d: d["body"]["counts"].update(dtype="|O"), "numeric"),
    (lambda d: d["body"]["counts"].update(shape=[5, 5]), "needs"),
    (lambda d: d["body"].update(celsius_per_count="hot"), "celsius_per_count"),
    (lambda d: d["body"].update(extra=1), "extra"),
])
def test_bad_payloads_name_the_problem(mutate, why) -> None:
    frame = m.ThermalFrame(counts=np.zeros((2, 2), np.uint16), celsius_per_count=0.01, celsius_offset=0.0)
    doc = msgpack.unpackb(encode(frame, Header()))
    mutate(doc)
    with pytest.raises(SchemaError, match=why):
        decode(msgpack.packb(doc))


def test_truncated_and_garbage_payloads_raise_schema_error() -> None:
    payload = encode(m.People(people=[]), Header())
    for bad in (payload[:-3], b"\xff\x00garbage", b"", msgpack.packb([1, 2, 3])):
        with pytest.raises(SchemaError):
            decode(bad)


def test_export_writes_a_json_schema_per_message(tmp_path) -> None:
    paths = export(tmp_path)
    names = {p.name for p in paths}
    assert "People.v1.json" in names and "Envelope.json" in names
    assert len(paths) == len(MESSAGES) + 1
    people = json.loads((tmp_path / "People.v1.json").read_text())
    assert "people" in people["properties"]
    rgbd = json.loads((tmp_path / "RGBDFrame.v1.json").read_text())
    assert rgbd["properties"]["color"]["required"] == ["dtype", "shape", "data"]
    depth = rgbd["properties"]["depth"]["anyOf"]  # absent for a colour-only camera
    assert {"type": "null"} in depth and any(d.get("required") == ["dtype", "shape", "data"] for d in depth)


def test_what_msgpack_cannot_carry_is_a_schema_error() -> None:
    with pytest.raises(SchemaError, match="cannot encode"):
        encode(m.ConfigSnapshot(config={"big": 2**70}), Header())
