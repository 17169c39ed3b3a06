"""Recordings that last: rotation by size and age with each file closed whole, a recording cut by a
kill rewritten whole for seeking readers, and a full disk that stops the recorder, not the service."""

from __future__ import annotations

import resource
import subprocess
import sys
import time
from pathlib import Path

from mcap.reader import make_reader

from schemas import Header, People, Person, encode
from service.recording import Recorder, RotatingRecorder, read_recording
from tests.conftest import ROOT, session, wait_for, write_config

ONLY_LASER = ("[workers.fusion]\nenabled = false\n[workers.radar]\nenabled = false\n[workers.detect]\nenabled = false\n"
              "[[sensors]]\nname = \"laser0\"\nkind = \"sim_laser\"\n")


def people(i: int) -> bytes:
    return encode(People(people=[Person(id=i, stamp_ns=i, bbox=(0, 0, 1, 1), confidence=0.5)]), Header(stamp_ns=i))


def seekable_count(path: Path) -> int:
    """Messages as mcap's standard (seeking) reader, which Foxglove's is like, finds them: it needs
    the file's footer and summary."""
    with open(path, "rb") as f:
        reader = make_reader(f)
        assert reader.get_summary() is not None
        return sum(1 for _ in reader.iter_messages())


def test_rotation_by_size_and_age_closes_every_file_whole_and_keeps_the_newest(tmp_path) -> None:
    now = [0.0]
    rec = RotatingRecorder(tmp_path / "s.mcap", max_bytes=5000, keep=3, clock=lambda: now[0])
    payload_size = len(people(0))
    for i in range(100):
        rec.add("fusewatch/r/people", "People/1", people(i), i, i)
    rec.close()
    files = sorted(tmp_path.glob("s-*.mcap"))
    per_file = 5000 // payload_size
    assert len(rec.files) == -(-100 // per_file) and [f.name for f in files] == [f.name for f in rec.files[-3:]]
    assert all(seekable_count(f) <= per_file for f in files)
    assert sum(1 for f in rec.files[-1:] for _ in read_recording(f)) == seekable_count(files[-1])

    aged = RotatingRecorder(tmp_path / "a.mcap", max_age_s=60, clock=lambda: now[0])
    for i in range(10):
        now[0] = i * 30.0  # a message every 30 s: a new file every two
        aged.add("fusewatch/r/people", "People/1", people(i), i, i)
    aged.close()
    assert [seekable_count(f) for f in aged.files] == [2, 2, 2, 2, 2]


def test_a_recording_cut_by_a_kill_is_rewritten_whole(tmp_path) -> None:
    cut = tmp_path / "cut.mcap"
    rec = Recorder(cut)
    for i in range(50):
        rec.add("fusewatch/r/people", "People/1", people(i), i, i)
    data = cut.read_bytes()  # no footer: the recorder was killed before it closed the file
    cut.write_bytes(data[: len(data) - 37])  # and the last message is cut short
    whole = [r.payload for r in read_recording(cut)]
    assert 40 < len(whole) < 50
    try:
        seekable_count(cut)
        raise AssertionError("the standard reader read a file without its footer")
    except Exception as exc:  # noqa: BLE001 - what it raises is the mcap package's business
        assert not isinstance(exc, AssertionError)
    r = subprocess.run([sys.executable, "-m", "service.cli", "record", "--recover", str(cut)], cwd=ROOT,
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert seekable_count(cut) == len(whole) and [x.payload for x in read_recording(cut)] == whole


def test_a_full_disk_stops_the_recorder_with_a_clear_error_and_the_service_goes_on(tmp_path, endpoint, spawn) -> None:
    cfg = write_config(tmp_path / "c.toml", endpoint, robot="disk", extra=ONLY_LASER)
    spawn("run", "--config", str(cfg), name="run")
    out = tmp_path / "full.mcap"
    limit = 300_000  # bytes: what a file may grow to (ulimit -f), as a full disk would stop it

    def small_disk() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    with session(endpoint) as s:
        heard: list[float] = []
        s.declare_subscriber("fusewatch/disk/health/laser0", lambda _smp: heard.append(time.monotonic()))
        wait_for(lambda: heard, 30, what="the service up")
        t0 = time.monotonic()
        r = subprocess.run([sys.executable, "-m", "service.cli", "record", "--out", str(out), "--connect", endpoint,
                            "--robot", "disk", "--quiet", "raw/laser/**", "health/*"], cwd=ROOT, capture_output=True,
                           text=True, timeout=120, preexec_fn=small_disk)
        assert r.returncode == 2, r.stderr
        assert f"cannot write {out}: File too large; stopped after" in r.stderr
        assert time.monotonic() - t0 < 90
        stopped = time.monotonic()
        wait_for(lambda: heard[-1] > stopped + 1.0, 5, what="the service still reporting")
    assert out.stat().st_size <= limit and len(list(read_recording(out))) > 10  # what was written replays
