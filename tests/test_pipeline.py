"""The whole service on the simulated scene: people match the truth; missing and stalled sensors show."""

from __future__ import annotations

import os
import signal
import threading

import numpy as np

from schemas import FusedFrame, Health, People, SimTruth, decode
from service.detect.measurement.boxes import iou_matrix
from tests.conftest import MODEL, local_endpoint, requires_model, session, wait_for, write_config


def test_people_match_the_truth_of_the_same_frame(tmp_path, endpoint, spawn) -> None:
    cfg = write_config(tmp_path / "c.toml", endpoint, robot="e2e")
    spawn("run", "--config", str(cfg), name="run")
    people: dict[int, tuple] = {}
    truths: dict[int, SimTruth] = {}
    lock = threading.Lock()

    def on_people(s) -> None:
        env = decode(s.payload.to_bytes(), People)
        with lock:
            people[env.header.stamp_ns] = (env.header, env.body)

    def on_truth(s) -> None:
        env = decode(s.payload.to_bytes(), SimTruth)
        with lock:
            truths[env.header.stamp_ns] = env.body

    with session(endpoint) as z:
        z.declare_subscriber("fusewatch/e2e/people", on_people)
        z.declare_subscriber("fusewatch/e2e/sim/truth", on_truth)
        wait_for(lambda: sum(1 for k, (_, p) in list(people.items()) if p.people and k in truths) >= 60, 90,
                 what="60 frames of people with their truth")
        from service.bus import Bus

        bus = Bus(z, "e2e", "test")
        hist = bus.get("fusewatch/e2e/q/people/history?since=-3s;limit=5", timeout=3)
        assert 1 <= len(hist) <= 5 and all(env.schema == "People/1" for _, env in hist)
        assert [env.header.stamp_ns for _, env in hist] == sorted(env.header.stamp_ns for _, env in hist)
        procs = {env.body.process for _, env in bus.get("fusewatch/e2e/q/health", timeout=3)}
        assert {"supervisor", "rgbd0", "fusion", "detect"} <= procs
        (_, cal), = bus.get("fusewatch/e2e/q/calibration", timeout=3)
        assert cal.body.version == "sim-truth" and "magnification" in cal.body.sections["thermal"]
        (_, conf), = bus.get("fusewatch/e2e/q/config", timeout=3)
        assert conf.body.config["robot"] == "e2e"
        (_, bad), = bus.get("fusewatch/e2e/q/people/history?limit=0", timeout=3)
        assert isinstance(bad, str) and "limit must be positive" in bad
    with lock:
        frames = [(people[k], truths[k]) for k in people if k in truths]
    header = frames[-1][0][0]
    assert {"rgbd0", "fusion", "detect"} <= set(header.stages)  # every stage stamped its passing
    assert header.stages["rgbd0"] <= header.stages["fusion"] <= header.stages["detect"]
    dist_err, temp_err, matched, total = [], [], 0, 0
    for (_, p), t in frames:
        gts = [g for g in t.people if g.visible and g.visible_fraction > 0.8 and g.distance_m < 6 and "rgbd" in g.boxes]
        if not gts or not p.people:
            total += len(gts)
            continue
        ov = iou_matrix(np.array([g.boxes["rgbd"] for g in gts]), np.array([d.bbox for d in p.people]))
        for i, g in enumerate(gts):
            total += 1
            j = int(np.argmax(ov[i]))
            if ov[i, j] >= 0.4:
                matched += 1
                d = p.people[j]
                if d.distance_m is not None:
                    dist_err.append(abs(d.distance_m - g.distance_m))
                if d.temperature_c is not None:
                    temp_err.append(abs(d.temperature_c - g.temperature_c))
                assert "thermal0" in d.sources  # (age_s >= 0 is the schema's own guarantee)
    assert matched / total >= 0.8
    assert np.median(dist_err) <= 0.05 and np.median(temp_err) <= 0.5



@requires_model()
def test_run_with_a_model_finds_people_with_it(tmp_path, endpoint, spawn) -> None:
    """`fusewatch run --model M.onnx`: the live detector is the ONNX model on the RGB image."""
    cfg = write_config(tmp_path / "c.toml", endpoint, robot="onnx")
    spawn("run", "--config", str(cfg), "--model", str(MODEL), name="run")
    seen: list = []

    def on_people(s) -> None:
        seen.extend(decode(s.payload.to_bytes(), People).body.people)

    with session(endpoint) as z:
        z.declare_subscriber("fusewatch/onnx/people", on_people)
        wait_for(lambda: sum(1 for p in list(seen) if "rgbd0" in p.sources) >= 30, 120,
                 what="30 people found by the model on rgbd0")
        from service.bus import Bus

        (_, conf), = Bus(z, "onnx", "test").get("fusewatch/onnx/q/config", timeout=3)
    assert conf.body.config["workers"]["detect"]["detector"] == "onnx"
    by_model = [p for p in list(seen) if "rgbd0" in p.sources]
    assert all("thermal0" not in p.sources for p in by_model)  # the model alone, not the thermal detector
    assert np.median([p.distance_m for p in by_model if p.distance_m is not None]) < 6.0

def test_without_calibration_and_with_a_stalled_camera_it_says_so(tmp_path, endpoint, spawn) -> None:
    cfg = write_config(tmp_path / "c.toml", endpoint, robot="deg",
                       extra="[workers.fusion]\nsim_truth_calibration = false\n[workers.radar]\nenabled = false\n"
                             "[workers.detect]\ndetector = \"hog\"\nlaser = \"\"\nradar_targets = false\n"
                             "[[sensors]]\nname = \"rgbd0\"\nkind = \"sim_rgbd\"\nrate_hz = 10\n"
                             "[[sensors]]\nname = \"thermal0\"\nkind = \"sim_thermal\"\n")
    first = spawn("run", "--config", str(cfg), name="run")
    health: dict[str, Health] = {}
    fused: list[FusedFrame] = []
    with session(endpoint) as z:
        z.declare_subscriber("fusewatch/deg/health/*", lambda s: health.__setitem__(
            decode(s.payload.to_bytes(), Health).body.process, decode(s.payload.to_bytes(), Health).body))
        z.declare_subscriber("fusewatch/deg/fused/rgbd0", lambda s: fused.append(decode(s.payload.to_bytes(), FusedFrame).body))
        wait_for(lambda: "fusion" in health and "thermal-uncalibrated" in health["fusion"].degraded, 60,
                 what="fusion to report thermal-uncalibrated")
        wait_for(lambda: len(fused) >= 3, 20, what="fused frames")
        assert all(f.thermal_c is None and f.calibration_version == "" for f in fused[-3:])
        assert health["fusion"].status == "degraded"
    first.stop()  # its load would only slow the second robot on a small machine

    # a camera that stalls (alive but silent) is reported, not waited for; on a port of its own
    # (the first robot's port + 1 may be one its processes or the OS handed out since)
    ep2 = local_endpoint()
    cfg2 = write_config(tmp_path / "c2.toml", ep2,
                        robot="stall", extra="[sim]\none_process = false\n"  # a sensor process to stop
                                             # ... that the supervisor leaves stopped while this looks (its
                                             # stall detection, tested in test_supervision, would restart it)
                                             "[supervisor]\nstall_after_s = 60\nstopped_after_s = 60\n"
                                             "[workers.radar]\nenabled = false\n[workers.detect]\ndetector = \"late\"\n"
                                             "laser = \"\"\nradar_targets = false\n"
                                             "[[sensors]]\nname = \"rgbd0\"\nkind = \"sim_rgbd\"\nrate_hz = 10\n"
                                             "[[sensors]]\nname = \"thermal0\"\nkind = \"sim_thermal\"\n")
    second = spawn("run", "--config", str(cfg2), name="run2")
    health.clear()
    people: list[People] = []
    with session(ep2) as z:
        z.declare_subscriber("fusewatch/stall/health/*", lambda s: health.__setitem__(
            decode(s.payload.to_bytes(), Health).body.process, decode(s.payload.to_bytes(), Health).body))
        z.declare_subscriber("fusewatch/stall/people", lambda s: people.append(decode(s.payload.to_bytes(), People).body))
        try:
            wait_for(lambda: "thermal0" in health and any(p.people for p in people[-5:]), 60,
                     what="people from the stall robot")
        except AssertionError as e:
            raise AssertionError(f"{e}: health from {sorted(health)}, {len(people)} people messages; "
                                 f"run's log ends {second.output()[-1500:]}") from None
        stopped = health["thermal0"].pid
        os.kill(stopped, signal.SIGSTOP)
        try:
            wait_for(lambda: "thermal-stale" in health.get("fusion", Health(process="x")).degraded, 10,
                     what="fusion to report the stalled thermal camera")
            n = len(people)
            wait_for(lambda: len(people) > n + 5, 10, what="people to keep coming")
            wait_for(lambda: any(m.people for m in people[-5:]), 10, what="people seen by RGB alone")
            recent = [p for msg in people[-5:] for p in msg.people]
            assert recent and all("thermal" in p.degraded for p in recent)
        finally:
            os.kill(stopped, signal.SIGCONT)
