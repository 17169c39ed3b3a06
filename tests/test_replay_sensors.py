"""A recording in place of sensors: the default pipeline with its RGB-D and thermal drivers replaced
by a recording of them gives the people the live run gave; replay of a dataset folder goes to the
keys the workers read."""

from __future__ import annotations

import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from schemas import People, RGBDFrame, ThermalFrame, decode
from service.detect.measurement.boxes import iou_matrix
from service.recording import read_recording
from tests.conftest import ROOT, SHARED, session, wait_for, write_config

PIPELINE = ("[workers.radar]\nenabled = false\n[workers.detect]\nlaser = \"\"\nradar_targets = false\n")


def recorded_people(path: Path) -> dict[int, People]:
    return {env.header.stamp_ns: env.body for env in (decode(r.payload, People) for r in read_recording(path)
                                                      if r.key.endswith("/people"))}


def same_people(a: People, b: People) -> bool:
    if len(a.people) != len(b.people):
        return False
    if not a.people:
        return True
    ov = iou_matrix(np.array([p.bbox for p in a.people]), np.array([p.bbox for p in b.people]))
    if not (ov.max(axis=1) >= 0.8).all():
        return False
    for i, p in enumerate(a.people):
        q = b.people[int(np.argmax(ov[i]))]
        if (p.distance_m is None) != (q.distance_m is None):
            return False
        if p.distance_m is not None and q.distance_m is not None and abs(p.distance_m - q.distance_m) > 0.05:
            return False
    return True


@pytest.mark.exclusive  # a worker behind drops frames (its queue holds two), and a track is then confirmed a frame apart
def test_a_recording_stands_in_for_the_rgbd_and_thermal_cameras(tmp_path: Path, endpoint: str, spawn) -> None:
    live_cfg = write_config(tmp_path / "live.toml", endpoint, robot="live", extra=PIPELINE + (
        "[[sensors]]\nname = \"rgbd0\"\nkind = \"sim_rgbd\"\nrate_hz = 15\n"
        "[[sensors]]\nname = \"thermal0\"\nkind = \"sim_thermal\"\n"))
    live = spawn("run", "--config", str(live_cfg), name="live")
    rec = tmp_path / "live.mcap"
    with session(endpoint) as z:
        seen: list[int] = []
        z.declare_subscriber("fusewatch/live/people", lambda s: seen.append(1))
        wait_for(lambda: len(seen) > 10, 60, what="the live run's people")
    r = subprocess.run([sys.executable, "-m", "service.cli", "record", "--connect", endpoint, "--robot", "live", "--out",
                        str(rec), "--duration", "8", "--quiet", "raw/rgbd/rgbd0", "raw/thermal/thermal0", "people"],
                       cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    live.stop()
    want = recorded_people(rec)
    assert sum(1 for p in want.values() if p.people) > 40
    start_ns = next(iter(read_recording(rec))).log_time_ns

    port = int(endpoint.rsplit(":", 1)[1]) + 1
    ep2 = endpoint.rsplit(":", 1)[0] + f":{port}"
    epoch = time.time_ns() + int(2e9)
    cfg = write_config(tmp_path / "replay.toml", ep2, robot="rep", extra=PIPELINE + (
        f"[sim]\nepoch_ns = {epoch}\n"
        f"[[sensors]]\nname = \"rgbd0\"\nkind = \"replay\"\nsensor = \"rgbd\"\npath = \"{rec}\"\n"
        f"[[sensors]]\nname = \"thermal0\"\nkind = \"replay\"\nsensor = \"thermal\"\npath = \"{rec}\"\nsim_rig = true\n"))
    got: dict[int, People] = {}
    lock = threading.Lock()
    anchor = epoch + int(3e9)  # start_after_s

    def on_people(s) -> None:
        env = decode(s.payload.to_bytes(), People)
        with lock:  # back on the recording's clock: every stamp moved by the same amount
            got[env.header.stamp_ns - anchor + start_ns] = env.body

    replay = spawn("run", "--config", str(cfg), name="replay")
    with session(ep2) as z:
        z.declare_subscriber("fusewatch/rep/people", on_people)
        wait_for(lambda: time.time_ns() > anchor + (max(want) - start_ns) + int(2e9), 60, what="the replay to play out")
    replay.stop()
    with lock:
        common = sorted(set(want) & set(got))
    assert len(common) >= 0.8 * len(want), (len(common), len(want), replay.output()[-1500:])
    settled = [k for k in common if k - start_ns > 1.5e9]  # once the tracks have formed again
    same = sum(same_people(want[k], got[k]) for k in settled)
    # Pairing thermal by arrival order matched 79 of 97 in a CI run; by capture stamps, 93-97 of
    # 97 with a busy loop on one core beside, the rest where a worker behind dropped a frame.
    assert same >= 0.85 * len(settled), (same, len(settled))


def test_a_replay_missing_its_recording_or_sensor_fails_in_one_line(tmp_path: Path) -> None:
    cfg = tmp_path / "c.toml"
    cfg.write_text(f"[[sensors]]\nname = \"rgbd0\"\nkind = \"replay\"\nsensor = \"rgbd\"\npath = \"{tmp_path / 'no.mcap'}\"\n"
                   + PIPELINE)
    run = subprocess.run([sys.executable, "-m", "service.cli", "config", "check", str(cfg)], cwd=ROOT, capture_output=True,
                         text=True, timeout=60)
    assert run.returncode == 1 and "no.mcap: (path): no such file (sensor rgbd0)" in run.stdout


LLVIP = SHARED / "data" / "llvip_visible_thermal" / "annotated_pairs"


@pytest.mark.skipif(not LLVIP.is_dir(), reason="LLVIP pairs not present")
def test_a_dataset_folder_replays_on_the_keys_the_workers_read(tmp_path: Path, endpoint: str, spawn) -> None:
    import zenoh

    from service.bus import zenoh_config

    got: dict[str, list[object]] = {"rgbd": [], "thermal": []}
    with zenoh.open(zenoh_config("peer", listen=[endpoint])) as z:
        def slow(s: zenoh.Sample) -> None:  # a subscriber slower than the replay: the link backs up
            got["rgbd"].append(decode(s.payload.to_bytes()).body)
            time.sleep(0.05)

        z.declare_subscriber("fusewatch/ds/raw/rgbd/rgbd0", slow)
        z.declare_subscriber("fusewatch/ds/raw/thermal/thermal0",
                             lambda s: got["thermal"].append(decode(s.payload.to_bytes()).body))
        rp = spawn("replay", str(LLVIP), "--connect", endpoint, "--robot", "ds", "--fast", name="replay")
        wait_for(lambda: rp.popen.poll() is not None, 60, what="the dataset replay to finish")
        pairs = len(list((LLVIP / "visible").iterdir()))
        deadline = time.monotonic() + 10  # the slow subscriber is still taking what reached it
        while time.monotonic() < deadline and min(len(got["rgbd"]), len(got["thermal"])) < pairs:
            time.sleep(0.05)
    assert rp.popen.returncode == 0, rp.output()
    assert len(got["rgbd"]) == pairs and len(got["thermal"]) == pairs  # --fast loses nothing
    assert all(isinstance(f, RGBDFrame) and f.depth is None for f in got["rgbd"])
    assert all(isinstance(f, ThermalFrame) for f in got["thermal"])


def test_a_looping_replay_keeps_its_timeline_and_a_late_one_catches_up(tmp_path: Path) -> None:
    from drivers.replay.driver import Replay, ReplayStep
    from schemas import Header, encode
    from service.config import FusewatchConfig, SimScene
    from service.recording import Recorder
    from service.runtime import Context

    rec = tmp_path / "t.mcap"
    r = Recorder(rec)
    for i in range(5):  # 5 frames, 100 ms apart
        stamp = 1_000_000_000 + i * 100_000_000
        body = ThermalFrame(counts=np.full((4, 4), 30000 + i, np.uint16), celsius_per_count=0.01, celsius_offset=-273.15)
        payload = encode(body, Header(stamp_ns=stamp))
        r.add("fusewatch/x/raw/thermal/thermal0", "ThermalFrame/1", payload, stamp + 5_000_000, stamp)
    r.close()

    def run(epoch_ns: int, seconds: float) -> tuple[ReplayStep, list[int]]:
        cfg = FusewatchConfig(sim=SimScene(epoch_ns=epoch_ns))
        step = ReplayStep(Replay(name="thermal0", sensor="thermal", path=str(rec), loop=True, start_after_s=0.0), cfg)
        stamps: list[int] = []
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            stamps += [e.stamp_ns for e in step.poll(Context(now_ns=time.time_ns()))]
        return step, stamps

    step, stamps = run(time.time_ns(), 1.3)
    assert int(step.info["loops"]) >= 2 and len(stamps) >= 11  # 0.43 s a pass
    gaps = np.diff(stamps) / 1e6
    assert np.all(gaps > 0) and np.allclose(gaps[:4], 100, atol=1)  # the recorded spacing, pass after pass
    step, stamps = run(time.time_ns() - int(3600e9), 1.0)  # an hour late: whole passes skipped, then in step
    assert len(stamps) >= 5 and int(step.info["loops"]) <= 5
