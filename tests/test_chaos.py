"""The short version of `make chaos`: the default rig (its laser a SICK LMS emulated on a
pseudo-terminal) for 45 s with a fault every 3-6 s (a child SIGKILLed or SIGSTOPped, the router
killed and started again, the laser unplugged and plugged back, a burst of malformed payloads),
measured from outside as bench/chaos.py measures the ten minutes."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from tests.conftest import ROOT


@pytest.mark.exclusive
def test_people_keep_coming_through_faults_nothing_is_given_up_and_nothing_outlives_the_stop() -> None:
    r = subprocess.run([sys.executable, "-m", "bench.chaos", "--seconds", "45", "--every", "3,6", "--seed", "3"],
                       cwd=ROOT, capture_output=True, text=True, timeout=240)
    out = json.loads(r.stdout.strip().splitlines()[-1])
    assert out["faults"] >= 7 and sum(1 for n in out["by_kind"].values() if n) >= 3, out["by_kind"]
    assert out["gave_up"] == [] and out["exit"] == 0 and out["left_running"] == 0, out
    # a fault every 4.5 s, each SIGSTOP of the people path ~2 s without people: 90 % (the long
    # run's target, 97 %, is for a fault every 12.5 s)
    assert out["people_seconds_share"] >= 0.9 and out["worst_gap_s"] < 5.0, out
    assert out["fleet_people_seconds_share"] >= 0.7, out  # back through the router after each restart
    if out["by_kind"]["unplug"]:
        assert out["laser_unplugs_said"] >= 1, out  # health said the scanner was gone
