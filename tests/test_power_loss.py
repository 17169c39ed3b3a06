"""Power loss: every process of the machine killed at once (SIGKILL, no handler runs) while the
service runs, a recorder rotates its files and a calibration is being written. Afterwards the
calibration file is the old or the new one, never half; every recording opens in mcap's seeking
reader (the one cut open after `record --recover`); the service starts again cleanly."""

from __future__ import annotations

import json
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

from mcap.reader import make_reader

from service.fusion.calibration import load_calibration
from service.runtime.children import descendants
from tests.conftest import ROOT, alive, session, wait_for, write_config

# a calibration writer that never stops: each version a bigger file, so a kill lands mid-write
WRITER = """
import sys
from service.fusion.calibration import update_calibration
for i in range(10**9):
    update_calibration(sys.argv[1], "sim", "radiometric", {"celsius_per_count": 0.01, "celsius_offset": float(i),
                       "samples": list(range(20000 + i % 7 * 3000))}, key="thermal0")
"""


def seekable(path: Path) -> int:
    with open(path, "rb") as f:
        reader = make_reader(f)
        assert reader.get_summary() is not None, path
        return sum(1 for _ in reader.iter_messages())


def test_power_loss_leaves_calibration_whole_recordings_recoverable_and_the_service_starts_again(
        tmp_path: Path, endpoint: str, spawn) -> None:
    cfg = write_config(tmp_path / "c.toml", endpoint, robot="pl1")
    calib = tmp_path / "calibration.json"
    run = spawn("run", "--config", str(cfg), name="run")
    with session(endpoint) as z:
        people: list[int] = []
        z.declare_subscriber("fusewatch/pl1/people", lambda s: people.append(1))
        wait_for(lambda: len(people) > 10, 60, what="people before the power loss")
    rec = spawn("record", "--connect", endpoint, "--robot", "pl1", "--out", str(tmp_path / "rec.mcap"),
                "--rotate-s", "1.5", "--quiet", name="record")
    writer = subprocess.Popen([sys.executable, "-c", WRITER, str(calib)], cwd=ROOT, start_new_session=True)
    wait_for(lambda: len(list(tmp_path.glob("rec-*.mcap"))) >= 3 and calib.exists(), 30, what="files rotating")
    time.sleep(random.Random(7).uniform(0.2, 1.2))
    victims = [p for root in (run.popen.pid, rec.popen.pid, writer.pid) for p in descendants(root)]
    for pid in victims:  # as near to at once as user space can
        os.kill(pid, signal.SIGKILL)
    writer.wait()
    wait_for(lambda: not any(alive(p) for p in victims), 10, what="every process gone")

    doc = load_calibration(calib).doc  # old or new, never half
    assert doc["radiometric"]["thermal0"]["celsius_offset"] >= 0 and len(doc["radiometric"]["thermal0"]["samples"]) >= 20000
    files = sorted(tmp_path.glob("rec-*.mcap"))
    cut = []
    for f in files:
        try:
            assert seekable(f) > 0
        except Exception:  # noqa: BLE001 - the one open at the kill has no footer
            cut.append(f)
    assert len(cut) <= 1, cut
    for f in cut:
        r = subprocess.run([sys.executable, "-m", "service.cli", "record", "--recover", str(f)], cwd=ROOT,
                           capture_output=True, text=True, timeout=60)
        assert r.returncode == 0, r.stderr
        seekable(f)
    assert sum(seekable(f) for f in files) > 50

    again = spawn("run", "--config", str(cfg), name="again")  # the same endpoint, files, everything
    with session(endpoint) as z:
        after: list[int] = []
        z.declare_subscriber("fusewatch/pl1/people", lambda s: after.append(1))
        wait_for(lambda: len(after) > 10, 60, what="people after the restart")
    assert again.popen.poll() is None and "Traceback" not in again.output()
    json.dumps(doc)  # and it is plain JSON a tool can read


def test_a_calibration_killed_mid_write_any_number_of_times_is_the_old_or_the_new_one(tmp_path: Path) -> None:
    """One kill lands mid-write about a third of the time (measured with a writer that writes in
    place: it failed 1 run in 3); fifteen make a half file all but certain to be seen."""
    calib, rng = tmp_path / "calibration.json", random.Random(3)
    for _ in range(15):
        writer = subprocess.Popen([sys.executable, "-c", WRITER, str(calib)], cwd=ROOT)
        wait_for(lambda: calib.exists(), 30, what="a first calibration")
        time.sleep(rng.uniform(0.05, 0.4))
        writer.kill()
        writer.wait()
        assert len(load_calibration(calib).doc["radiometric"]["thermal0"]["samples"]) >= 20000
