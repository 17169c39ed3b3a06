"""Record the running scene to MCAP, replay it: same messages, same timing; a killed recorder's file replays."""

from __future__ import annotations

import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
import zenoh

from service.bus import zenoh_config
from service.recording import read_recording
from tests.conftest import ROOT, wait_for, write_config

DRIVERS_ONLY = ("[workers.fusion]\nenabled = false\n[workers.radar]\nenabled = false\n[workers.detect]\nenabled = false\n")
KEYS = ["raw/thermal/**", "raw/laser/**", "raw/radar/**", "sim/truth"]


def _cli(*args: str, timeout: float = 60) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "service.cli", *args], cwd=ROOT, capture_output=True, text=True,
                          timeout=timeout)


@pytest.mark.exclusive
def test_record_then_replay_gives_the_same_messages_with_the_same_timing(tmp_path, endpoint, spawn) -> None:
    cfg = write_config(tmp_path / "c.toml", endpoint, robot="rec", extra=DRIVERS_ONLY)
    run = spawn("run", "--config", str(cfg), name="run")
    out = tmp_path / "scene.mcap"
    time.sleep(4)
    r = _cli("record", "--connect", endpoint, "--robot", "rec", "--out", str(out), "--duration", "10", *KEYS)
    assert r.returncode == 0, r.stderr
    assert "messages" in r.stderr  # the progress line
    run.stop()
    recorded = list(read_recording(out))
    assert len(recorded) > 300
    assert {x.key.split("/")[2] for x in recorded} >= {"raw", "sim"}

    got: list[tuple[str, bytes, int]] = []
    lock = threading.Lock()

    def on_sample(s: zenoh.Sample) -> None:
        if "/health/" in str(s.key_expr):  # the replay tool's own health is not part of the recording
            return
        with lock:
            got.append((str(s.key_expr), s.payload.to_bytes(), time.perf_counter_ns()))

    with zenoh.open(zenoh_config("peer", listen=[endpoint])) as s:
        s.declare_subscriber("fusewatch/rec/**", on_sample)
        rp = spawn("replay", str(out), "--connect", endpoint, "--robot", "rec", name="replay")
        wait_for(lambda: rp.popen.poll() is not None, 40, what="replay to finish")
        assert rp.popen.returncode == 0, rp.output()
        time.sleep(0.3)
    assert [g[1] for g in got] == [x.payload for x in recorded]
    assert [g[0] for g in got] == [x.key for x in recorded]
    # Each message when it arrived against when it was recorded, from the start: a replay that
    # paced each gap alone would drift, one that did not pace would be seconds early. The bounds
    # hold on a loaded 2-core machine (a gap's own error reached 6.9 ms there at the 95th percentile).
    want = (np.array([x.log_time_ns for x in recorded]) - recorded[0].log_time_ns) / 1e6
    have = (np.array([g[2] for g in got]) - got[0][2]) / 1e6
    late = have - want
    late -= np.median(late)  # the first message's own delay is not the replay's
    gap_err = np.abs(np.diff(have) - np.diff(want))
    assert np.median(gap_err) <= 1.0 and np.percentile(np.abs(late), 95) <= 10.0, (
        np.percentile(gap_err, [50, 95]), np.percentile(np.abs(late), [50, 95, 100]))


def test_a_recorder_killed_with_sigkill_leaves_a_file_that_replays(tmp_path, endpoint, spawn) -> None:
    cfg = write_config(tmp_path / "c.toml", endpoint, robot="kill", extra=DRIVERS_ONLY)
    spawn("run", "--config", str(cfg), name="run")
    out = tmp_path / "cut.mcap"
    time.sleep(3)
    rec = spawn("record", "--connect", endpoint, "--robot", "kill", "--out", str(out), "raw/thermal/**", "raw/laser/**",
                name="rec")
    wait_for(lambda: out.exists() and out.stat().st_size > 3_000_000, 20, what="some data recorded")
    rec.stop(signal.SIGKILL)
    msgs = list(read_recording(out))
    assert len(msgs) > 5
    r = _cli("replay", str(out), "--fast", "--connect", endpoint, "--robot", "kill")
    assert r.returncode == 0, r.stderr
    assert f"replayed {len(msgs)} messages" in r.stderr


def test_dataset_folders_replay_as_frames(tmp_path, endpoint) -> None:
    shared = ROOT.parent / "shared" / "data"
    from service.datasets import dataset_source

    msgs, hz = dataset_source(shared / "llvip_visible_thermal" / "annotated_pairs")
    first = [next(msgs) for _ in range(2)]
    assert {type(m).__name__ for _, m, _ in first} == {"RGBDFrame", "ThermalFrame"}
    assert first[0][1].color.shape == (1024, 1280, 3)
    cubes, hz = dataset_source(shared / "radar_bgt60tr13c_person_breathing")
    cube = next(cubes)[1]
    assert cube.adc.shape == (3, 8, 64) and 12 < hz < 14 and cube.bandwidth_hz == 5.5e9
    pts = list(dataset_source(shared / "radar_ti_gtrack_people_counting")[0])
    assert len(pts) == 400 and any(p[1].xyz_m.shape[0] > 0 for p in pts)
