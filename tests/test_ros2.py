"""fusewatch as a ROS 2 participant over rmw_zenoh, held to the wire format of docs/ROS2.md (no ROS
here): keys, type hashes, liveliness tokens, attachments, and what a ROS node receives."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import xxhash
import zenoh
import zenoh.ext
from hypothesis import given, settings
from hypothesis import strategies as st

from schemas import People
from service.config import FusewatchConfig
from service.ros2 import types, wire
from service.runtime.graph_run import GraphRun
from service.runtime.testnode import SESSION_ID
from tests.conftest import ROOT, free_port, listening, wait_for
from tests.helpers.ros_graph import ros_node_config

ROS_ON = {"ros2": {"enabled": True}, "zenoh": {"listen": ["tcp/127.0.0.1:7448"]}}


# --- the wire format, rule by rule -------------------------------------------------------------

def test_a_topics_key_is_domain_topic_dds_type_and_hash() -> None:
    h = types.type_hash(types.DETECTIONS)
    assert h == "RIHS01_793f5eab9595ac1c0da07873cc859db42eae51f0ee76056db8562515d830e018"  # vision_msgs 4.1.1
    assert wire.topic_key(0, "/robot1/people", types.DETECTIONS, h) == \
        f"0/robot1/people/vision_msgs::msg::dds_::Detection3DArray_/{h}"
    assert wire.dds_type_name(types.SCAN) == "sensor_msgs::msg::dds_::LaserScan_"


def test_tokens_mangle_names_have_no_empty_chunk_and_write_every_qos_number() -> None:
    node = wire.Node(3, "8b20aa", 0, "/robot1", "fusewatch")
    ep = wire.Endpoint(node, 7, "MP", "/robot1/people", types.DETECTIONS, types.type_hash(types.DETECTIONS),
                       wire.Qos("best_effort", 5))
    assert node.token() == "@ros2_lv/3/8b20aa/0/0/NN/%/%robot1/fusewatch"
    assert ep.token() == ("@ros2_lv/3/8b20aa/0/7/MP/%/%robot1/fusewatch/%robot1%people/"
                          f"vision_msgs::msg::dds_::Detection3DArray_/{ep.type_hash}/2:2:1,5:,:,:,,")
    parsed = wire.parse_token(ep.token())
    assert (parsed.kind, parsed.namespace, parsed.node, parsed.topic, parsed.qos) == \
        ("MP", "/robot1", "fusewatch", "/robot1/people", "2:2:1,5:,:,:,,")
    assert wire.Node(0, "ab", 0, "/", "n").token().split("/")[7] == "%"  # the root namespace is unset, not empty
    for bad in ("@ros2_lv/0/ab/0/0/NN/%//n", "@ros2_lv/0/ab/0/1/MP/%/%/n/%t"):
        with pytest.raises(ValueError):
            wire.parse_token(bad)


def test_the_attachment_is_33_bytes_zenoh_ext_would_write_and_the_gid_is_the_tokens_xxh3() -> None:
    token = "@ros2_lv/0/ab/0/1/MP/%/%r/n/%r%people/vision_msgs::msg::dds_::Detection3DArray_/RIHS01_x/1:2:1,10:,:,:,,"
    gid = wire.gid_of(token)
    digest = xxhash.xxh3_128_intdigest(token.encode())
    assert gid[:8] == (digest & (2**64 - 1)).to_bytes(8, "little") and gid[8:] == (digest >> 64).to_bytes(8, "little")
    raw = wire.attachment(1, 1_700_000_000_000_000_123, gid)
    assert len(raw) == 33
    assert raw == zenoh.ext.z_serialize((zenoh.ext.Int64(1), zenoh.ext.Int64(1_700_000_000_000_000_123), gid)).to_bytes()
    assert wire.parse_attachment(raw) == wire.Attachment(1, 1_700_000_000_000_000_123, gid)
    for bad in (None, raw[:20], raw[:16] + b"\x08" + raw[17:]):
        with pytest.raises(ValueError):
            wire.parse_attachment(bad)


def _people(draw: st.DrawFn) -> People:
    from schemas import Person

    maybe = st.one_of(st.none(), st.floats(-30, 30))
    people = []
    for _ in range(draw(st.integers(0, 5))):
        placed = draw(st.booleans())
        moving = draw(st.booleans())
        people.append(Person(
            id=draw(st.integers(0, 2**31 - 1)), stamp_ns=1, bbox=[0.0, 0.0, 10.0, 10.0], sources=["rgbd0"],
            confidence=draw(st.floats(0, 1)), distance_m=draw(maybe), temperature_c=draw(maybe),
            position_m=[draw(st.floats(-50, 50)), draw(st.floats(-50, 50)), 0.0] if placed else None,
            velocity_mps=[draw(st.floats(-3, 3)), draw(st.floats(-3, 3))] if moving else None,
            speed_mps=draw(st.floats(0, 3)) if moving else None, heading_rad=draw(st.one_of(st.none(), st.floats(-3, 3))),
            age_s=0.0))
    return People(people=people)


people_st = st.composite(_people)()
frames = st.text(st.characters(codec="utf-8", exclude_characters="\x00"), max_size=12)


@settings(max_examples=60, deadline=None)
@given(people=people_st, stamp=st.integers(0, 2**31 * 10**9 - 1), frame=frames, n=st.integers(0, 9),
       names=st.lists(st.sampled_from("xyzvs"), min_size=1, max_size=5, unique=True))
def test_the_fast_cdr_writer_gives_the_bytes_rosbags_gives_and_its_decoder_reads_them_back(
        people: People, stamp: int, frame: str, n: int, names: list[str]) -> None:
    """Detection3DArray, MarkerArray and PointCloud2 are written by cdr.py, not by rosbags: each
    decodes by rosbags to the same people and serialises back by rosbags to the same bytes."""
    from service.ros2 import to_ros

    placed = [p for p in people.people if p.position_m is not None]
    det = to_ros.detections(people, stamp, frame)
    assert det[:4] == b"\x00\x01\x00\x00"  # little-endian CDR's encapsulation header
    msg = types.from_cdr(det, types.DETECTIONS)
    assert types.cdr(msg, types.DETECTIONS) == det
    assert (to_ros.stamp_ns_of(msg.header), msg.header.frame_id) == (stamp, frame)
    assert [d.id for d in msg.detections] == [str(p.id) for p in placed]
    assert [d.results[0].hypothesis.score for d in msg.detections] == [p.confidence for p in placed]
    mk = to_ros.markers(people, stamp, frame)
    decoded = types.from_cdr(mk, types.MARKERS)
    assert types.cdr(decoded, types.MARKERS) == mk
    assert [m.text for m in decoded.markers if m.ns == "labels"] == [to_ros.label(p) for p in placed]
    pts = np.arange(n * len(names), dtype=np.float32).reshape(n, len(names))
    cloud = to_ros.cloud(pts, names, stamp, frame)
    back = types.from_cdr(cloud, types.POINTS)
    assert types.cdr(back, types.POINTS) == cloud
    assert np.array_equal(np.frombuffer(back.data.tobytes(), "<f4").reshape(n, len(names)), pts)


# --- what the ROS 2 process sends, on the run's own clock -------------------------------------

@pytest.fixture(scope="module")
def ros_run() -> GraphRun:
    run = GraphRun(FusewatchConfig.model_validate(ROS_ON))
    out = [(key, b, stamp) for key, b, stamp in run.messages(4.0) if key in ("people", "obstacles")]
    run.people = [(b, stamp) for key, b, stamp in out if key == "people"]  # type: ignore[attr-defined]
    run.obstacles = [b for key, b, _ in out if key == "obstacles"]  # type: ignore[attr-defined]
    return run


def samples_of(run: GraphRun, msgtype: str, topic: str) -> list:
    return [s for s in run.nodes["ros2"].samples if s.key.startswith(f"0/{topic}/{wire.dds_type_name(msgtype)}/")]


def test_each_people_message_becomes_a_detection3darray_of_the_same_people(ros_run: GraphRun) -> None:
    sent = samples_of(ros_run, types.DETECTIONS, "robot1/people")
    assert len(sent) == len(ros_run.people) > 20  # type: ignore[attr-defined]
    for sample, (people, stamp) in zip(sent, ros_run.people):  # type: ignore[attr-defined]
        msg = types.from_cdr(sample.payload, types.DETECTIONS)
        assert msg.header.frame_id == "base_link"
        assert msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec == stamp  # the capture time
        placed = [p for p in people.people if p.position_m is not None]
        assert [d.id for d in msg.detections] == [str(p.id) for p in placed]
        for d, p in zip(msg.detections, placed):
            (hyp,) = d.results
            assert hyp.hypothesis.class_id == "person" and hyp.hypothesis.score == pytest.approx(p.confidence)
            assert (d.bbox.center.position.x, d.bbox.center.position.y) == pytest.approx(p.position_m[:2])
    assert any(len(types.from_cdr(s.payload, types.DETECTIONS).detections) >= 2 for s in sent)


def test_sequence_counts_from_one_without_gaps_and_the_gid_is_the_publishers_token(ros_run: GraphRun) -> None:
    node = ros_run.nodes["ros2"]
    tokens = {wire.gid_of(t): wire.parse_token(t) for t in node.foreign.tokens if "/MP/" in t}
    keys = {s.key for s in node.samples}
    assert len(keys) == 6  # people, markers, obstacles, radar, scan, tf_static (images are off by default)
    for key in keys:
        atts = [wire.parse_attachment(s.attachment) for s in node.samples if s.key == key]
        assert [a.sequence for a in atts] == list(range(1, len(atts) + 1))
        (token,) = {tokens[a.gid] for a in atts}
        assert f"{token.domain_id}/{token.topic.strip('/')}/{token.dds_type}/{token.type_hash}" == key
        assert token.zid == SESSION_ID


def test_markers_delete_all_then_draw_a_cylinder_an_arrow_and_a_label_a_person(ros_run: GraphRun) -> None:
    sent = samples_of(ros_run, types.MARKERS, "robot1/people/markers")
    msg = types.from_cdr(sent[-1].payload, types.MARKERS)
    people = [p for p in ros_run.people[-1][0].people if p.position_m is not None]  # type: ignore[attr-defined]
    m = types.store().types["visualization_msgs/msg/Marker"]
    assert msg.markers[0].action == m.DELETEALL
    kinds = [(k.ns, k.type) for k in msg.markers[1:]]
    assert kinds.count(("people", m.CYLINDER)) == len(people) == kinds.count(("labels", m.TEXT_VIEW_FACING))
    label = next(k.text for k in msg.markers if k.ns == "labels" and k.id == people[0].id)
    assert label.startswith(f"#{people[0].id} ") and "°C" in label and "m/s" in label


def test_obstacles_radar_and_scans_are_point_clouds_and_laserscans_nav2_takes(ros_run: GraphRun) -> None:
    obstacles = types.from_cdr(samples_of(ros_run, types.POINTS, "robot1/obstacles")[-1].payload, types.POINTS)
    assert [f.name for f in obstacles.fields] == ["x", "y", "z"] and obstacles.width > 0
    pts = np.frombuffer(obstacles.data.tobytes(), "<f4").reshape(-1, 3)
    last = ros_run.obstacles[-1].obstacles  # type: ignore[attr-defined]
    assert len(pts) == 32 * len(last)  # 16 points a circle, at two heights
    for i, o in enumerate(last):  # each on its person's safety circle
        ring = pts[i * 16:(i + 1) * 16, :2]
        assert np.linalg.norm(ring - np.array(o.center_m), axis=1) == pytest.approx(np.full(16, o.radius_m), abs=1e-4)
    radar = types.from_cdr(samples_of(ros_run, types.POINTS, "robot1/radar/targets")[-1].payload, types.POINTS)
    assert [f.name for f in radar.fields] == ["x", "y", "z", "velocity", "snr"]
    scan = types.from_cdr(samples_of(ros_run, types.SCAN, "robot1/scan")[-1].payload, types.SCAN)
    assert scan.header.frame_id == "laser0" and scan.ranges.size > 100 and scan.angle_increment > 0


def test_tf_static_gives_each_sensors_mount_under_the_base_frame(ros_run: GraphRun) -> None:
    from scipy.spatial.transform import Rotation

    msg = types.from_cdr(samples_of(ros_run, types.TF, "tf_static")[-1].payload, types.TF)
    frames = {t.child_frame_id: t for t in msg.transforms}
    assert set(frames) == {"rgbd0", "radar0", "laser0"} and {t.header.frame_id for t in msg.transforms} == {"base_link"}
    cam = frames["rgbd0"].transform
    q = cam.rotation
    forward = Rotation.from_quat([q.x, q.y, q.z, q.w]).apply([0.0, 0.0, 1.0])  # the optical axis
    assert forward[0] > 0.9  # looks ahead along the base's x
    assert frames["laser0"].transform.translation.z == pytest.approx(0.3)


# --- through real processes, as a ROS 2 machine has them --------------------------------------

ROS_RUN = """robot = "robot1"
[zenoh]
listen = ["tcp/127.0.0.1:{port}"]
[[sensors]]
name = "rgbd0"
kind = "sim_rgbd"
rate_hz = 10
[[sensors]]
name = "thermal0"
kind = "sim_thermal"
rate_hz = 5
[workers.radar]
enabled = false
[workers.detect]
laser = ""
radar_targets = false
[ros2]
enabled = true
router = ["{router}"]
"""


def test_a_ros_node_on_the_ros_router_sees_the_node_and_receives_the_people_fusewatch_publishes(
        tmp_path: Path, spawn, ros_router: str) -> None:
    cfg, port = tmp_path / "ros.toml", free_port()
    cfg.write_text(ROS_RUN.format(port=port, router=ros_router))
    spawn("run", "--config", str(cfg), name="run")
    listening(f"tcp/127.0.0.1:{port}")
    recorder = spawn("record", "--ros2", "--out", str(tmp_path / "live"), "--duration", "8", "--connect",
                     f"tcp/127.0.0.1:{port}", "--robot", "robot1", "--quiet", name="record")
    h = types.type_hash(types.DETECTIONS)
    with zenoh.open(ros_node_config(ros_router)) as ros:
        def graph() -> list[wire.ParsedToken]:
            return [wire.parse_token(str(r.ok.key_expr)) for r in ros.liveliness().get("@ros2_lv/0/**", timeout=1.0)
                    if r.ok is not None]

        found = wait_for(lambda: [t for t in graph() if t.kind == "MP" and t.topic == "/robot1/people"] and graph(),
                         90, step=0.5, what="fusewatch's publisher token in the ROS graph")
        assert any(t.kind == "NN" and t.node == "fusewatch" and t.namespace == "/robot1" for t in found)  # ros2 node list
        (people_token,) = [t for t in found if t.kind == "MP" and t.topic == "/robot1/people"]
        ros_side: list[tuple[object, wire.Attachment]] = []
        ros.declare_subscriber(f"0/robot1/people/{wire.dds_type_name(types.DETECTIONS)}/{h}", lambda s: ros_side.append(
            (types.from_cdr(s.payload.to_bytes(), types.DETECTIONS),
             wire.parse_attachment(s.attachment.to_bytes() if s.attachment is not None else None))))
        ours: dict[int, People] = {}
        from schemas import decode

        ros.declare_subscriber("fusewatch/robot1/people", lambda s: ours.setdefault(
            (env := decode(s.payload.to_bytes())).header.stamp_ns, env.body))  # type: ignore[arg-type]
        wait_for(lambda: len(ros_side) >= 20, 60, step=0.2, what="20 Detection3DArray samples on the ROS key")
    seqs = [a.sequence for _, a in ros_side]
    assert seqs == list(range(seqs[0], seqs[0] + len(seqs)))  # no gaps
    assert {a.gid for _, a in ros_side} == {wire.gid_of(_token_of(people_token))}
    matched = 0
    for msg, _ in ros_side:
        stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        if stamp in ours:
            placed = [p for p in ours[stamp].people if p.position_m is not None]
            assert [d.id for d in msg.detections] == [str(p.id) for p in placed]
            matched += 1
    assert matched >= 10
    assert recorder.popen.wait(60) == 0, recorder.output()  # record --ros2: a rosbag2 of what came
    from rosbags.highlevel import AnyReader

    with AnyReader([tmp_path / "live"], default_typestore=types.store()) as bag:
        counts = {c.topic: c.msgcount for c in bag.connections}
    assert counts.get("/robot1/people", 0) >= 10 and counts.get("/robot1/rgbd0/color/image_raw", 0) >= 10, counts


def _token_of(t: wire.ParsedToken) -> str:
    """A parsed endpoint token written back (the GID is the hash of the token as declared)."""
    return (f"{wire.ADMIN}/{t.domain_id}/{t.zid}/{t.node_id}/{t.entity_id}/{t.kind}/%/{wire.mangle(t.namespace)}/"
            f"{t.node}/{wire.mangle(t.topic)}/{t.dds_type}/{t.type_hash}/{t.qos}")


SDK_PEER = [sys.executable, "-m", "tests.helpers.ros_sdk_peer"]


def sdk_peer(*args: str) -> subprocess.Popen[str]:
    p = subprocess.Popen([*SDK_PEER, *args], cwd=ROOT, stdout=subprocess.PIPE, text=True, start_new_session=True)
    assert p.stdout is not None and p.stdout.readline().strip() == "ready"
    return p


def test_zenoh_ros2_sdks_subscriber_an_independent_peer_receives_the_people(tmp_path: Path, spawn,
                                                                             ros_router: str) -> None:
    cfg = tmp_path / "ros.toml"
    cfg.write_text(ROS_RUN.format(port=free_port(), router=ros_router))
    spawn("run", "--config", str(cfg), name="run")
    sub = sdk_peer("sub", ros_router, "/robot1/people", types.DETECTIONS)
    try:
        assert sub.stdout is not None
        lines = [json.loads(sub.stdout.readline()) for _ in range(10)]  # the test's timeout bounds the wait
    finally:
        sub.kill()
    assert any(line["ids"] for line in lines)
    stamps = [line["sec"] * 1_000_000_000 + line["nanosec"] for line in lines]
    assert stamps == sorted(stamps) and abs(stamps[-1] - time.time_ns()) < 30e9


ROS_FED = """robot = "robot1"
[zenoh]
listen = ["tcp/127.0.0.1:{port}"]
[[sensors]]
name = "rgbd0"
kind = "ros2"
sensor = "rgbd"
topic = "camera/color/image_raw"
depth_topic = "camera/depth/image_raw"
camera_info = "camera/color/camera_info"
[[sensors]]
name = "laser0"
kind = "ros2"
sensor = "laser"
topic = "scan"
[workers.radar]
enabled = false
[workers.detect]
detector = "depth"
radar_targets = false
[ros2]
router = ["{router}"]
"""


def test_a_robots_camera_and_laser_on_ros_topics_feed_the_pipeline_and_people_come_out(
        tmp_path: Path, spawn, ros_router: str) -> None:
    """The robot runs its own camera and laser drivers (here zenoh-ros2-sdk's publishers of the
    simulated scene: colour, aligned 16UC1 depth, CameraInfo, LaserScan); fusewatch has no driver
    of its own, only `kind = "ros2"` sensors, and finds the people in them."""
    from tests.helpers.people_truth import PeopleAndTruth, score

    port = free_port()
    cfg = tmp_path / "fed.toml"
    cfg.write_text(ROS_FED.format(port=port, router=ros_router))
    spawn("run", "--config", str(cfg), name="run")
    listening(f"tcp/127.0.0.1:{port}")
    peer = sdk_peer("pub-sim", ros_router, "/robot1", f"tcp/127.0.0.1:{port}", "robot1")
    try:
        with zenoh.open(ros_node_config(ros_router)) as z:
            def subscribers() -> set[str]:
                return {wire.parse_token(str(r.ok.key_expr)).topic for r in z.liveliness().get("@ros2_lv/0/**", timeout=1.0)
                        if r.ok is not None and "/MS/" in str(r.ok.key_expr)}

            wait_for(lambda: {"/robot1/scan", "/robot1/camera/color/image_raw"} <= subscribers(), 60, step=0.5,
                     what="fusewatch's subscription tokens (ros2 topic info)")
        with zenoh.open(ros_node_config(f"tcp/127.0.0.1:{port}")) as z:
            scans: list[object] = []
            z.declare_subscriber("fusewatch/robot1/raw/laser/laser0", scans.append)
            frames = PeopleAndTruth(z, "robot1").wait(30, 120)
            assert len(scans) >= 10  # the laser's topic came through as fusewatch's LaserScan
    finally:
        peer.kill()
    s = score(frames, view=None)
    print(s.precision, s.recall, s.sources)
    assert s.precision >= 0.8 and s.recall >= 0.6
    assert "rgbd0" in s.sources


def test_a_ros_publisher_faster_than_the_pipeline_the_newest_samples_win_and_the_rest_are_counted() -> None:
    """What a ros2 sensor's runner does with a topic: 50 samples arrive before it reads any; it
    reads the newest two (its subscription's depth), payload and attachment as sent, and the
    other 48 are counted as drops, as for every other input."""
    from service.bus import Bus, free_endpoint, zenoh_config

    ep = free_endpoint()
    key = f"0/robot1/scan/{wire.dds_type_name(types.SCAN)}/{types.type_hash(types.SCAN)}"
    with zenoh.open(zenoh_config("peer", listen=[ep])) as ros, zenoh.open(zenoh_config("peer", connect=[ep])) as ours:
        bus = Bus(ours, "robot1", "laser0")
        sub = bus.subscribe(key.rsplit("/", 1)[0] + "/*", depth=2, absolute=True, raw=True)
        time.sleep(1.0)  # the subscription known to the publisher's session
        gid = bytes(range(16))
        for seq in range(1, 51):
            ros.put(key, f"scan {seq}".encode(), attachment=wire.attachment(seq, 1000 + seq, gid))
        wait_for(lambda: bus.counters.received[sub.name] == 50, 10, what="the 50 samples at the subscription")
        got = list(bus.arrivals(0.1))
    assert [g.payload for g in got] == [b"scan 49", b"scan 50"]  # type: ignore[union-attr]
    assert [wire.parse_attachment(g.attachment).sequence for g in got] == [49, 50]  # type: ignore[union-attr]
    assert bus.counters.drops[sub.name] == 48


def test_a_sample_of_another_distro_without_attachment_or_garbled_is_counted_and_dropped() -> None:
    from schemas import LaserScan
    from service.config.kinds import build_step
    from service.ros2 import to_ros
    from service.runtime.testnode import TestNode

    cfg = FusewatchConfig.model_validate({"sensors": [{"kind": "ros2", "name": "laser0", "sensor": "laser",
                                                                 "topic": "scan"}],
                                          "workers": {"fusion": {"enabled": False}, "radar": {"enabled": False},
                                                      "detect": {"enabled": False}}})
    step = build_step("laser0", cfg)
    assert step is not None
    node = TestNode(step, name="laser0", robot="robot1")
    (sub,) = node.foreign.subscribes
    assert sub == f"0/robot1/scan/{wire.dds_type_name(types.SCAN)}/*"  # any hash: another distro's is seen
    assert any("/MS/" in t and "%robot1%scan" in t for t in node.foreign.tokens)
    scan = LaserScan(angle_min_rad=-1.0, angle_increment_rad=0.01, range_min_m=0.1, range_max_m=10.0,
                     ranges_m=np.full(201, 2.0, np.float32))
    good = types.cdr(to_ros.laser_scan(scan, 5_000_000_000, "laser"), types.SCAN)
    key, att = sub[:-1] + types.type_hash(types.SCAN), wire.attachment(1, 5, b"g" * 16)
    for bad_key, payload, attachment in [(sub[:-1] + "RIHS01_" + "0" * 64, good, att), (key, good, None),
                                         (key, good[:30], att), (key, b"\x00\x01\x00\x00" + b"\xff" * 8, att)]:
        assert node.feed_sample(bad_key, payload, attachment) == []
    (out,) = node.feed_sample(key, good, att)  # and the process goes on
    assert isinstance(out.body, LaserScan) and out.stamp_ns == 5_000_000_000 and out.frame_id == "laser"
    assert np.allclose(out.body.ranges_m, 2.0)
    health = node.health()
    assert health.decode_errors == {sub: 4}


# --- rosbag2 out and in ------------------------------------------------------------------------

SIM_FED = {"robot": "robot1",
           "sensors": [{"kind": "sim_rgbd", "name": "rgbd0", "rate_hz": 10}, {"kind": "sim_laser", "name": "laser0"}],
           "workers": {"radar": {"enabled": False}, "detect": {"detector": "depth", "radar_targets": False}}}


def record_sim(path: Path, seconds: float) -> list[tuple[People, int]]:
    """A `fusewatch record` file of the simulated run of SIM_FED (every key), and its people."""
    from schemas import Header, encode
    from service import keys
    from service.recording import Recorder

    rec, people = Recorder(path), []
    for key, body, stamp in GraphRun(FusewatchConfig.model_validate(SIM_FED)).messages(seconds):
        rec.add(keys.key("robot1", key), body.SCHEMA, encode(body, Header(robot="robot1", source="sim", stamp_ns=stamp)),
                stamp, stamp)
        if isinstance(body, People):
            people.append((body, stamp))
    rec.close()
    return people


def test_a_recording_exported_as_rosbag2_replays_as_sensors_into_the_same_people(tmp_path: Path) -> None:
    """export --ros2 writes a bag mcap-ros2-support decodes; `kind = "replay"` sensors read that
    bag's camera and laser topics, and the same steps find the same people in them."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    from service.config.kinds import build_step

    first = record_sim(tmp_path / "run.mcap", 5.0)
    r = subprocess.run([sys.executable, "-m", "service.cli", "export", "--ros2", str(tmp_path / "bag"),
                        str(tmp_path / "run.mcap")], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    with open(tmp_path / "bag" / "bag.mcap", "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == "ros2"
        topics: dict[str, int] = {}
        ids = []
        for schema, channel, _, msg in reader.iter_decoded_messages():
            topics[channel.topic] = topics.get(channel.topic, 0) + 1
            assert schema.encoding == "ros2msg" and channel.message_encoding == "cdr"
            if channel.topic == "/robot1/people":
                ids.append([d.id for d in msg.detections])
    assert ids == [[str(p.id) for p in ps.people if p.position_m is not None] for ps, _ in first]
    from ruamel.yaml import YAML  # rosbags' own YAML library

    meta = YAML(typ="safe").load((tmp_path / "bag" / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    hashes = {t["topic_metadata"]["name"]: t["topic_metadata"]["type_description_hash"]
              for t in meta["topics_with_message_count"]}
    assert meta["version"] == 9 and hashes["/robot1/people"] == types.type_hash(types.DETECTIONS)
    assert {"/robot1/rgbd0/color/image_raw", "/robot1/rgbd0/aligned_depth_to_color/image_raw",
            "/robot1/rgbd0/color/camera_info", "/robot1/scan", "/robot1/obstacles", "/tf_static"} <= set(topics)

    bag = str(tmp_path / "bag")
    replayed = FusewatchConfig.model_validate({**SIM_FED, "sensors": [
        {"kind": "replay", "name": "rgbd0", "sensor": "rgbd", "path": bag, "topic": "/robot1/rgbd0/color/image_raw",
         "depth_topic": "/robot1/rgbd0/aligned_depth_to_color/image_raw", "camera_info": "/robot1/rgbd0/color/camera_info"},
        {"kind": "replay", "name": "laser0", "sensor": "laser", "path": bag, "topic": "/robot1/scan"}]})
    from service.runtime.testnode import TestNode

    nodes = {n: TestNode(build_step(n, replayed), name=n, robot="robot1") for n in ("fusion", "detect")}  # type: ignore[arg-type]
    items = sorted(((it.offset_ns, name, it) for name in ("rgbd0", "laser0")
                    for it in build_step(name, replayed).source.items()), key=lambda x: x[0])  # type: ignore[union-attr]
    again: list[tuple[People, int]] = []
    for _, name, it in items:
        key = f"raw/{'rgbd' if name == 'rgbd0' else 'laser'}/{name}"
        for n in (nodes["fusion"], nodes["detect"]):
            n.now_s = it.stamp_ns / 1e9
        readers = [nodes["fusion"]] if name == "rgbd0" else [nodes["detect"]]
        for reader in readers:
            for e in reader.feed(key, it.body, it.stamp_ns):
                for out in nodes["detect"].feed(e.key, e.body, e.stamp_ns):
                    if isinstance(out.body, People):
                        again.append((out.body, out.stamp_ns))
    assert [s for _, s in again] == [s for _, s in first]
    placed = lambda ps: [(p.id, round(p.position_m[0], 3), round(p.position_m[1], 3)) for p in ps.people if p.position_m]  # noqa: E731
    assert [placed(p) for p, _ in again] == [placed(p) for p, _ in first]
    assert sum(len(placed(p)) for p, _ in first) > 20


def test_a_sqlite3_rosbag2_replays_its_laser_topic(tmp_path: Path) -> None:
    from rosbags.rosbag2 import StoragePlugin, Writer

    from schemas import LaserScan
    from service.config.kinds import build_step
    from service.ros2 import to_ros

    with Writer(tmp_path / "scans", version=8, storage_plugin=StoragePlugin.SQLITE3) as w:
        conn = w.add_connection("/scan", types.SCAN, typestore=types.store())
        for i in range(5):
            scan = LaserScan(angle_min_rad=-1.0, angle_increment_rad=0.01, range_min_m=0.1, range_max_m=10.0,
                             ranges_m=np.full(201, 1.0 + i, np.float32))
            w.write(conn, 10**9 * (100 + i), types.cdr(to_ros.laser_scan(scan, 10**9 * (100 + i), "laser"), types.SCAN))
    assert next((tmp_path / "scans").glob("*.db3"))
    cfg = FusewatchConfig.model_validate({"sensors": [{"kind": "replay", "name": "laser0", "sensor": "laser",
                                                       "path": str(tmp_path / "scans"), "topic": "/scan"}],
                                          "workers": {"fusion": {"enabled": False}, "radar": {"enabled": False},
                                                      "detect": {"enabled": False}}})
    items = list(build_step("laser0", cfg).source.items())  # type: ignore[union-attr]
    assert [round(float(it.body.ranges_m[0]), 3) for it in items] == [1.0, 2.0, 3.0, 4.0, 5.0]
    assert [it.offset_ns for it in items] == [i * 10**9 for i in range(5)]
    wrong = cfg.sensors[0].model_copy(update={"topic": "/nope"})
    with pytest.raises(Exception, match="/nope not in the bag"):
        from drivers.replay.driver import ReplayStep

        ReplayStep(wrong, cfg)  # type: ignore[arg-type]


def _ros_sample(msg: object, msgtype: str, topic: str, seq: int = 1) -> tuple[str, bytes, bytes]:
    return (wire.topic_key(0, topic, msgtype, types.type_hash(msgtype)), types.cdr(msg, msgtype),
            wire.attachment(seq, 5, b"p" * 16))


def _transform(parent: str, child: str, x: float, y: float, yaw: float) -> object:
    from service.ros2 import to_ros

    t = types.store().types
    return t["geometry_msgs/msg/TransformStamped"](
        header=to_ros.header(7_000_000_000, parent), child_frame_id=child,
        transform=t["geometry_msgs/msg/Transform"](translation=t["geometry_msgs/msg/Vector3"](x=x, y=y, z=0.0),
                                                   rotation=to_ros.quaternion((0, 0, np.sin(yaw / 2), np.cos(yaw / 2)))))


@pytest.mark.parametrize("source", ["/amcl_pose", "tf"])
def test_the_robots_pose_from_amcl_or_tf_puts_its_obstacles_in_the_map_as_it_moves(source: str) -> None:
    from schemas import Obstacles, Person, RobotPose
    from service.config.kinds import build_step
    from service.graph import build_graph
    from service.ros2 import to_ros
    from service.runtime.testnode import TestNode

    cfg = FusewatchConfig.model_validate({**ROS_ON, "ros2": {"enabled": True, "pose": source}})
    assert any(e.key == "pose" and (e.producer, e.reader) == ("ros2", "detect") for e in build_graph(cfg).edges)
    ros2 = TestNode(build_step("ros2", cfg), name="ros2", robot="robot1")  # type: ignore[arg-type]
    t = types.store().types
    if source == "tf":
        msgs = [(t[types.TF](transforms=[_transform("map", "odom", 10.0, 5.0, np.pi / 2)]), types.TF, "/tf"),
                (t[types.TF](transforms=[_transform("odom", "base_link", 1.0, 0.0, 0.0)]), types.TF, "/tf")]
    else:
        pose = t["geometry_msgs/msg/Pose"](position=t["geometry_msgs/msg/Point"](x=10.0, y=6.0, z=0.0),
                                           orientation=to_ros.quaternion((0, 0, np.sin(np.pi / 4), np.cos(np.pi / 4))))
        msgs = [(t[types.POSE](header=to_ros.header(7_000_000_000, "map"), pose=t["geometry_msgs/msg/PoseWithCovariance"](
            pose=pose, covariance=np.zeros(36))), types.POSE, "/amcl_pose")]
    out = []
    for i, (msg, msgtype, topic) in enumerate(msgs, 1):
        out += ros2.feed_sample(*_ros_sample(msg, msgtype, topic, i))
    (last,) = out[-1:]
    assert isinstance(last.body, RobotPose) and last.key == "pose"
    assert (last.body.x_m, last.body.y_m, last.body.yaw_rad) == pytest.approx((10.0, 6.0, np.pi / 2))

    detect = TestNode(build_step("detect", cfg), name="detect", robot="robot1")  # type: ignore[arg-type]
    detect.feed("pose", last.body, last.stamp_ns)
    from service.detect.worker import obstacles

    person = Person(id=1, stamp_ns=1, bbox=None, confidence=0.9, position_m=[2.0, 0.0, 1.0], velocity_mps=[1.0, 0.0])
    o = obstacles(People(people=[person]), cfg.workers.detect, detect.step.pose)  # type: ignore[attr-defined]
    assert isinstance(o, Obstacles) and o.frame == "map"
    assert o.obstacles[0].center_m == pytest.approx((10.0, 8.0))  # 2 m ahead of a robot facing +y at (10, 6)
    assert o.obstacles[0].velocity_mps == pytest.approx((0.0, 1.0))
