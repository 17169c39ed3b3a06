"""Every worker and driver step through the test node: no Zenoh, but the wire codec both ways, the
same bookkeeping as the live runner (schemas checked, staleness, ticks, health), and a clock the
test moves. The same steps run live in test_pipeline.py."""

from __future__ import annotations

import ast
import math
from pathlib import Path
from typing import Literal, get_args, get_origin

import numpy as np
import pytest

from drivers.sim.tof import SimToF
from schemas import (
    FusedFrame,
    Header,
    LaserScan,
    Message,
    People,
    Person,
    RadarTargets,
    RGBDFrame,
    ThermalFrame,
    ToFFrame,
    encode,
)
from schemas.messages import KinectDepthModel
from service import keys
from service.config import FusewatchConfig, SimScene, load_config
from service.config.kinds import SENSOR_CLASSES, SensorSpec, build_step, drivers, workers
from service.evaluate.sim_run import SimChain
from service.runtime import Context, Emit, Input, Output, Step
from service.runtime.testnode import TestNode
from tests.conftest import ROOT
from tests.helpers.steps import START_S, config, node, only


def test_every_driver_module_registers_its_kind_and_the_config_takes_them_all() -> None:
    """Adding a driver touches its own folder: the registry finds every @driver class under drivers/."""
    declared = set()
    for path in (ROOT / "drivers").rglob("*.py"):
        for cls in ast.walk(ast.parse(path.read_text())):
            if isinstance(cls, ast.ClassDef) and any(isinstance(d, ast.Call) and getattr(d.func, "id", "") == "driver"
                                                     for d in cls.decorator_list):
                declared.add(cls.name)
    kinds = drivers()
    assert {k.spec.__name__ for k in kinds.values()} == declared
    assert all(k.sensor in SENSOR_CLASSES for k in kinds.values() if k.kind not in ("replay", "ros2"))
    assert kinds["replay"].sensor is None  # a replay publishes as the sensor it replays
    assert kinds["ros2"].sensor is None  # and a ROS topic as the sensor it stands for
    assert set(workers()) == {"fusion", "tof", "radar", "terrain", "detect", "ros2"}
    also = {"ros2": {"camera_info": "camera/camera_info"}}  # an rgbd topic needs its camera model
    for kind in kinds.values():  # each kind is a valid [[sensors]] entry (required fields filled in)
        fields = {n: get_args(f.annotation)[0] if get_origin(f.annotation) is Literal else "x"
                  for n, f in kind.spec.model_fields.items() if f.is_required() and n not in ("name", "kind")}
        cfg = FusewatchConfig.model_validate({"sensors": [{"name": "s0", "kind": kind.kind, **fields,
                                                           **also.get(kind.kind, {})}],
                                              "workers": {name: {"enabled": False} for name in ("fusion", "radar", "detect")}})
        assert isinstance(cfg.sensors[0], kind.spec) and isinstance(cfg.sensors[0], SensorSpec)


def test_fusion_registers_the_nearest_thermal_frame_and_reports_a_quiet_thermal_camera() -> None:
    cfg = config()
    thermal, rgbd, fusion = node("thermal0", cfg), node("rgbd0", cfg), node("fusion", cfg)
    th = only(thermal.tick(), keys.raw("thermal", "thermal0"))
    assert isinstance(th.body, ThermalFrame)
    assert fusion.feed(th.key, th.body, th.stamp_ns) == []  # thermal frames wait for an RGB-D frame
    rgbd.now_s = fusion.now_s = START_S + 0.03
    frame = only(rgbd.tick(), keys.raw("rgbd", "rgbd0"))
    (out,) = fusion.feed(frame.key, frame.body, frame.stamp_ns)
    fused = out.body
    assert out.key == keys.fused("rgbd0") and isinstance(fused, FusedFrame)
    assert out.stamp_ns == frame.stamp_ns  # the capture time travels on
    assert fused.thermal_c is not None and np.isfinite(fused.thermal_c).mean() > 0.5
    assert np.nanmax(fused.thermal_c) > 30.0  # someone's skin, registered into the RGB frame
    assert fused.skew_ns == th.stamp_ns - frame.stamp_ns and fused.calibration_version == "sim-truth"
    health = fusion.health()
    assert health.status == "ok" and health.info["pairing.paired"] == 1
    assert health.latency_ms["register"].count == 1

    # the thermal camera goes quiet: RGB-D frames still flow, without thermal, and health says why
    fusion.advance(1.5)
    rgbd.now_s = fusion.now_s
    frame = only(rgbd.tick(), keys.raw("rgbd", "rgbd0"))
    (out,) = fusion.feed(frame.key, frame.body, frame.stamp_ns)
    assert out.body.thermal_c is None
    health = fusion.health()
    assert health.degraded == ["thermal-stale"] and health.info["pairing.skew"] == 1


def test_fusion_decodes_kinect_depth_with_the_model_the_frame_carries() -> None:
    fusion = node("fusion", config())
    model = KinectDepthModel(k1=1.0, k2=3000.0, k3=0.15)  # not the default: a unit of its own
    raw = np.tile(np.array([500, 700, 900, 2047], np.uint16), (48, 16))
    frame = RGBDFrame(color=np.zeros((48, 64, 3), np.uint8), depth=raw, depth_encoding="kinect_raw", kinect_model=model,
                      intrinsics=dict(fx=60.0, fy=60.0, cx=32.0, cy=24.0))
    (out,) = fusion.feed(keys.raw("rgbd", "rgbd0"), frame)
    d = out.body.depth_m
    assert d[0, 0] == pytest.approx(0.15 * math.tan(500 / 3000 + 1.0), rel=1e-5)
    assert d[0, 0] != pytest.approx(float(KinectDepthModel().to_m(raw[:1, :1])[0, 0]), rel=1e-2)
    assert np.isnan(d[0, 3])  # 2047: no reading


def test_radar_step_finds_the_walkers_and_drops_what_it_cannot_read() -> None:
    cfg = config()
    sensor, radar = node("radar0", cfg), node("radar", cfg)
    key = keys.raw("radar", "radar0")
    found = []
    for k in range(10):
        sensor.now_s = radar.now_s = START_S + k * 0.05
        cube = only(sensor.tick(), key)
        targets = only(radar.feed(key, cube.body, cube.stamp_ns), keys.RADAR_TARGETS).body
        assert isinstance(targets, RadarTargets)
        found += [t.base_xyz_m for t in targets.targets if t.base_xyz_m is not None]
    # walkers in range and in front, and moving (static clutter removal takes whoever stands still)
    near = [s.xy for s in sensor.step.scene.people(0.25)  # type: ignore[attr-defined]
            if 0.5 < s.xy[0] and math.hypot(*s.xy) < 4.0 and abs(math.atan2(s.xy[1], s.xy[0])) < 1.0
            and math.hypot(*s.velocity) > 0.3]
    assert near and found
    assert all(min(math.dist(w, f[:2]) for f in found) < 0.6 for w in near), (near, found)

    assert radar.feed_payload(key, b"\x93not a message") == []
    assert radar.feed(key, LaserScan(angle_min_rad=0, angle_increment_rad=0.1, range_min_m=0, range_max_m=1,
                                     ranges_m=np.ones(3, np.float32))) == []
    health = radar.health()
    assert health.decode_errors[key] == 2 and "unexpected LaserScan" in (health.last_error or "")
    cube = only(sensor.tick(), key)
    assert only(radar.feed(key, cube.body, cube.stamp_ns), keys.RADAR_TARGETS)  # and it goes on


def test_detect_step_publishes_people_flags_quiet_sources_and_answers_queries() -> None:
    cfg = config(seed=3)
    detect = node("detect", cfg)
    chain = SimChain(cfg.sim)
    published = []
    for step in chain.frames(45):  # 1.5 s of frames; neither radar targets nor laser scans arrive
        detect.now_s = step.stamp_ns / 1e9
        out = detect.feed(keys.fused("rgbd0"), step.fused, step.stamp_ns)
        assert [e.key for e in out] == [keys.PEOPLE, keys.OBSTACLES]
        published.append(out[0])
    last = published[-1].body
    assert isinstance(last, People) and last.people
    assert all({"radar", "laser"} <= set(p.degraded) for p in last.people)
    assert all(p.temperature_c is not None and 30 < p.temperature_c < 38 for p in last.people)
    health = detect.health()
    assert {"radar-stale", "laser-stale"} <= set(health.degraded) and "fused-stale" not in health.degraded
    assert health.info["people"] == len(last.people)
    (latest,) = detect.query(keys.Q_PEOPLE)
    assert latest.stamp_ns == published[-1].stamp_ns and latest.body == last
    window = detect.query(keys.Q_PEOPLE_HISTORY, "limit=3")
    assert [e.stamp_ns for e in window] == [e.stamp_ns for e in published[-3:]]
    with pytest.raises(ValueError):
        detect.query(keys.Q_PEOPLE_HISTORY, "limit=0")


def test_a_simulated_sensor_renders_only_for_subscribers_and_counts_missed_ticks() -> None:
    cfg = config()
    cfg = cfg.model_copy(update={"sensors": [*cfg.sensors, SimToF(name="tof0")]})
    tof = node("tof0", cfg)
    tof.subscribed.clear()
    assert tof.tick() == [] and tof.step.info["idle_frames"] == 1
    tof.subscribed.add(keys.raw("tof", "tof0"))
    assert isinstance(only(tof.tick(), keys.raw("tof", "tof0")).body, ToFFrame)

    laser = node("laser0", cfg)  # 10 Hz
    first = only(laser.tick(), keys.raw("laser", "laser0"))
    laser.advance(0.35)  # the host was busy for three and a half periods
    second = only(laser.tick(), keys.raw("laser", "laser0"))
    assert laser.health().drops["capture"] == 2
    assert (second.stamp_ns - first.stamp_ns) / 1e9 == pytest.approx(0.3, abs=0.004)  # tick 3, less jitter


def test_a_test_node_ticks_on_its_own_clock_for_as_long_as_it_is_run() -> None:
    """Every tick is due when the clock is set to it: `eval --sim` ran for 20 s and then hung at
    the 10 Hz laser's tick 241, whose time read back through floats one nanosecond early."""
    laser = node("laser0", config())  # 10 Hz
    ticker = laser.core.ticker
    assert ticker is not None
    for tick in range(300):
        due = ticker.next_ns
        assert only(laser.tick(), keys.raw("laser", "laser0")), tick
        assert ticker.next_ns == due + ticker.period_ns and ticker.skipped == 0


def test_the_default_configuration_names_a_step_for_every_process() -> None:
    cfg = load_config(None)
    assert cfg.processes() == ["rgbd0", "thermal0", "radar0", "laser0", "fusion", "radar", "detect"]
    assert all(build_step(name, cfg) is not None for name in cfg.processes())
    assert build_step("nobody", cfg) is None


def test_the_deployed_example_config_is_valid() -> None:
    cfg = load_config(Path(ROOT / "deploy" / "fusewatch.toml"))
    assert cfg.processes()


def test_a_message_that_does_not_fit_together_is_counted_and_the_next_one_is_used() -> None:
    detect = node("detect", config())
    good = SimChain(SimScene(seed=3)).frame(30).fused
    # every field valid on its own, but the depth image is not the colour image's size
    bad = good.model_copy(update={"depth_m": np.ones((48, 64), np.float32), "thermal_c": None})
    assert detect.feed_payload(keys.fused("rgbd0"), encode(bad, Header())) == []
    health = detect.health()
    assert health.decode_errors[keys.fused("rgbd0")] == 1 and "depth_m is 64x48" in (health.last_error or "")
    assert [e.key for e in detect.feed(keys.fused("rgbd0"), good)] == [keys.PEOPLE, keys.OBSTACLES]


def test_a_step_that_fails_on_a_message_loses_only_that_message() -> None:
    class Picky(Step):
        inputs = (Input("in", (People,)),)
        outputs = (Output("out", People),)

        def on_message(self, key: str, header: Header, body: Message, ctx: Context) -> list[Emit]:
            if isinstance(body, People) and not body.people:
                raise ValueError("nobody to look at")
            return [Emit("out", body, header.stamp_ns)]

    picky = TestNode(Picky())
    assert picky.feed("in", People(people=[])) == []
    assert picky.health().decode_errors["in"] == 1 and "nobody to look at" in (picky.health().last_error or "")
    someone = People(people=[Person(id=1, stamp_ns=1, bbox=(0, 0, 1, 1), confidence=0.5)])
    assert [e.body for e in picky.feed("in", someone)] == [someone]


def test_max_rate_hz_looks_at_frames_a_period_apart_by_their_stamps_and_counts_the_rest() -> None:
    cfg = config()
    cfg = cfg.model_copy(update={"workers": cfg.workers.model_copy(update={
        "detect": cfg.workers.detect.model_copy(update={"max_rate_hz": 10.0})})})
    detect = node("detect", cfg)
    frame = SimChain(SimScene(seed=3)).frame(30).fused
    t0 = int(START_S * 1e9)
    out = [detect.feed(keys.fused("rgbd0"), frame, stamp_ns=t0 + round(k * 1e9 / 30)) for k in range(30)]
    looked = [k for k, emits in enumerate(out) if any(e.key == keys.PEOPLE for e in emits)]
    assert looked == list(range(0, 30, 3))  # 30 Hz frames at most 10 a second: every third
    assert detect.health().info["rate_skipped"] == 20
