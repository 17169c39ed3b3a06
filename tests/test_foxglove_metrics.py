"""Foxglove: recordings convert to Foxglove's schemas; the live bridge listens. Prometheus: real rates."""

from __future__ import annotations

import json
import struct
import time
import urllib.request
from collections import Counter

import numpy as np
from mcap.reader import make_reader

from schemas import FusedFrame, Header, LaserScan, People, Person, RadarTarget, RadarTargets, encode
from schemas.messages import Intrinsics
from service.recording import Recorder
from service.tools.foxglove import convert_recording
from tests.conftest import free_port, wait_for


def test_a_recording_converts_to_foxglove_views(tmp_path) -> None:
    src, dst = tmp_path / "rec.mcap", tmp_path / "fox.mcap"
    rec = Recorder(src)
    k = Intrinsics(fx=400, fy=400, cx=32, cy=24)
    msgs = [
        ("fusewatch/r1/people", People(people=[Person(id=3, stamp_ns=1, bbox=(1, 2, 3, 4), confidence=0.9,
                                                      position_m=(2.0, 0.5, 1.0),
                                                       velocity_mps=(1.0, 0.0), speed_mps=1.0, temperature_c=34.0)])),
        ("fusewatch/r1/fused/rgbd0", FusedFrame(color=np.zeros((48, 64, 3), np.uint8), depth_m=np.ones((48, 64), np.float32),
                                                thermal_c=np.full((48, 64), 30.0, np.float32), intrinsics=k)),
        ("fusewatch/r1/radar/targets", RadarTargets(targets=[RadarTarget(range_m=2, radial_velocity_mps=1, azimuth_rad=0,
                                                                         elevation_rad=0, xyz_m=(0, 2, 0), base_xyz_m=(2, 0, 1),
                                                                         snr_db=20, cells=2)])),
        ("fusewatch/r1/raw/laser/laser0", LaserScan(angle_min_rad=-1.0, angle_increment_rad=0.5, range_min_m=0.1, range_max_m=10,
                                                    ranges_m=np.array([1.0, np.inf, 2.0, 3.0, 4.0], np.float32))),
    ]
    for i, (key, m) in enumerate(msgs * 3):
        t = 1_000_000_000 + i * 10_000_000
        rec.add(key, m.SCHEMA, encode(m, Header(robot="r1", stamp_ns=t)), t, t)
    rec.close()
    assert convert_recording(src, dst) == 12
    with open(dst, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        topics = {ch.topic: summary.schemas[ch.schema_id].name for ch in summary.channels.values()}
        counts = Counter(ch.topic for _, ch, _ in reader.iter_messages())
    assert topics == {"/r1/people": "foxglove.SceneUpdate", "/r1/fused": "foxglove.CompressedImage",
                      "/r1/radar/targets": "foxglove.SceneUpdate", "/r1/laser": "foxglove.LaserScan"}
    assert set(counts.values()) == {3}


LIVE = """robot = "met"
[zenoh]
listen = ["{endpoint}"]
[[sensors]]
name = "rgbd0"
kind = "sim_rgbd"
rate_hz = 5
[[sensors]]
name = "thermal0"
kind = "sim_thermal"
rate_hz = 5
[[sensors]]
name = "laser0"
kind = "sim_laser"
[workers.radar]
enabled = false
[workers.detect]
radar_targets = false
min_hits = 1
"""


def _foxglove_people(port: int, topic: str, within_s: float) -> tuple[dict[str, int], bytes]:
    """What a Foxglove client sees: the server's advertised channels, then, subscribed to
    ``topic``, the first message (the WebSocket protocol's binary MessageData frame) that holds
    a person's entity (a frame may hold nobody)."""
    from websockets.sync.client import connect

    deadline = time.monotonic() + within_s
    with connect(f"ws://127.0.0.1:{port}", subprotocols=["foxglove.sdk.v1", "foxglove.websocket.v1"],
                 open_timeout=5) as ws:
        channels: dict[str, int] = {}
        while topic not in channels:
            msg = ws.recv(timeout=max(0.1, deadline - time.monotonic()))
            if isinstance(msg, str) and json.loads(msg).get("op") == "advertise":
                channels.update({c["topic"]: c["id"] for c in json.loads(msg)["channels"]})
        ws.send(json.dumps({"op": "subscribe", "subscriptions": [{"id": 7, "channelId": channels[topic]}]}))
        while True:
            msg = ws.recv(timeout=max(0.1, deadline - time.monotonic()))
            if isinstance(msg, bytes) and msg[0] == 0x01 and struct.unpack_from("<I", msg, 1)[0] == 7:
                payload = msg[13:]  # after opcode, subscription id u32, log time u64
                if b"person-" in payload:
                    return channels, payload


def test_live_bridge_and_metrics_endpoint(tmp_path, endpoint, spawn) -> None:
    cfg = tmp_path / "c.toml"
    cfg.write_text(LIVE.format(endpoint=endpoint))
    spawn("run", "--config", str(cfg), name="run")
    mport, fport = free_port(), free_port()
    spawn("metrics", "--connect", endpoint, "--port", str(mport), name="metrics")
    fox = spawn("foxglove", "--connect", endpoint, "--port", str(fport), name="fox")

    def scrape() -> str:
        try:
            return urllib.request.urlopen(f"http://127.0.0.1:{mport}/metrics", timeout=2).read().decode()
        except OSError:
            return ""

    def laser_rate() -> float:
        for line in scrape().splitlines():
            if line.startswith("fusewatch_rate_out_hz") and 'process="laser0"' in line and 'robot="met"' in line:
                return float(line.rsplit(" ", 1)[1])
        return 0.0

    rate = wait_for(laser_rate, 30, what="a laser rate in the metrics")
    assert 8.0 <= rate <= 12.0  # the simulated laser runs at 10 Hz
    assert 'fusewatch_up{process="supervisor",robot="met"} 1.0' in scrape()
    wait_for(lambda: "open ws://" in fox.output(), 20, what="the Foxglove bridge to start")
    channels, payload = _foxglove_people(fport, "/met/people", 40)
    assert {"/met/people", "/met/laser"} <= set(channels)
    assert len(payload) > 20  # a SceneUpdate with the people's entities
