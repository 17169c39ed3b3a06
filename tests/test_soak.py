"""The short version of `make soak`: the default rig with YOLOX-Nano for 80 s beside a recorder
rotating its files, sampled every 10 s from outside as bench/soak.py samples the hour."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from tests.conftest import MODEL, ROOT, requires_model


@requires_model()
@pytest.mark.exclusive
def test_a_short_soak_samples_every_process_and_every_rotated_file_opens() -> None:
    r = subprocess.run([sys.executable, "-m", "bench.soak", "--minutes", "1.35", "--sample-s", "10", "--model", str(MODEL)],
                       cwd=ROOT, capture_output=True, text=True, timeout=300)
    out = json.loads(r.stdout.strip().splitlines()[-1])
    assert out["exit"] == 0 and out["samples"] >= 8, out
    names = set(out["processes"])
    assert {"fw-detect", "fw-fusion", "fw-sim"} <= names, names  # followed by name, every sample
    assert out["files"] >= 5 and out["files_not_opening"] == [], out  # rotated every 10 s, each closed whole
    for name, p in out["processes"].items():
        first, last = p["fds_first_last"]
        assert last <= first + 4, (name, p)  # nothing opened and left open
        assert p["pss_last_mb"] < 1.5 * p["pss_first_mb"] + 20, (name, p)
        assert p["private_slope_mb_per_h"] is not None, (name, p)  # what a process grows by itself
    assert all(v is not None for v in out["people_p99_ms_first_last"]), out
    assert out["rate_kept"], out["people_rate_hz_first_last"]  # people as often at the end as at the start
