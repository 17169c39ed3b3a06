"""The systemd unit is valid under its hardening, and the example configuration checks clean."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from tests.conftest import ROOT

UNIT = ROOT / "deploy" / "fusewatch.service"
FLEET_UNIT = ROOT / "deploy" / "fusewatch-fleet.service"
SYSTEMD_ANALYZE = shutil.which("systemd-analyze")


@pytest.mark.skipif(SYSTEMD_ANALYZE is None, reason="Debian's systemd is not installed (.ci/run installs it)")
@pytest.mark.parametrize("source", [UNIT, FLEET_UNIT], ids=["robot", "fleet"])
def test_the_unit_passes_systemd_analyze_verify(tmp_path: Path, source: Path) -> None:
    # verify checks that ExecStart is executable: point it at this checkout's command
    fusewatch = Path(sys.executable).parent / "fusewatch"
    unit = tmp_path / source.name
    unit.write_text(source.read_text().replace("/opt/fusewatch/.venv/bin/fusewatch", str(fusewatch)))
    r = subprocess.run([str(SYSTEMD_ANALYZE), "verify", str(unit)], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and r.stderr.strip() == "", r.stderr  # warnings (an unknown key, a bad value) too


def test_the_unit_runs_hardened_with_a_watchdog_and_somewhere_to_write() -> None:
    keys = dict(line.split("=", 1) for line in UNIT.read_text().splitlines() if "=" in line and not line.startswith("#"))
    assert keys["Type"] == "notify" and int(keys["WatchdogSec"]) >= 3
    assert keys["ProtectSystem"] == "strict" and keys["NoNewPrivileges"] == "yes" and keys["User"] == "fusewatch"
    # temporary files: a runtime directory, and TMPDIR pointing there
    assert keys["RuntimeDirectory"] == "fusewatch" and keys["Environment"].endswith("TMPDIR=/run/fusewatch")
    assert keys["StateDirectory"] == "fusewatch"


def test_the_fleet_example_configuration_checks_clean() -> None:
    r = subprocess.run([sys.executable, "-m", "service.cli", "config", "check", str(ROOT / "deploy" / "fleet.toml")],
                       cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and r.stdout.strip().splitlines()[-1].endswith("fleet.toml: ok"), r.stdout + r.stderr


def test_the_example_configuration_checks_clean() -> None:
    r = subprocess.run([sys.executable, "-m", "service.cli", "config", "check", str(ROOT / "deploy" / "fusewatch.toml")],
                       cwd=ROOT, capture_output=True, text=True, timeout=60)
    # it names the TI radar's serial ports, which this machine does not have: warned of (the driver
    # waits for them), and nothing else
    lines = r.stdout.strip().splitlines()
    assert r.returncode == 0 and lines[-1].endswith("fusewatch.toml: ok"), r.stdout
    assert all(("(cli_port): no such device" in p or "(data_port): no such device" in p) and p.startswith("warning: ")
               for p in lines[:-1] if not p.startswith("info: ")), lines


def test_install_sh_puts_everything_in_its_place_in_a_throwaway_root(tmp_path: Path) -> None:
    root = tmp_path / "root"

    def install() -> subprocess.CompletedProcess[str]:
        return subprocess.run(["sh", str(ROOT / "deploy" / "install.sh"), "--root", str(root), "--python", sys.executable],
                              capture_output=True, text=True, timeout=600)

    r = install()
    assert r.returncode == 0, r.stderr
    assert (root / "etc/systemd/system/fusewatch.service").read_text() == UNIT.read_text()
    assert (root / "etc/systemd/system/fusewatch-fleet.service").read_text() == FLEET_UNIT.read_text()
    assert (root / "etc/udev/rules.d/99-fusewatch.rules").is_file() and (root / "var/lib/fusewatch/recordings").is_dir()
    installed = root / "opt/fusewatch/.venv/bin/fusewatch"
    show = subprocess.run([str(installed), "config", "show", "--config", str(root / "etc/fusewatch/fusewatch.toml")],
                          capture_output=True, text=True, timeout=120)
    assert show.returncode == 0 and '"robot": "robot1"' in show.stdout  # the installed command reads the installed file
    # the operator's configuration survives a reinstall
    (root / "etc/fusewatch/fusewatch.toml").write_text('robot = "mine"\n[workers.detect]\nenabled = false\n'
                                                       '[workers.fusion]\nenabled = false\n[workers.radar]\nenabled = false\n')
    assert install().returncode == 0
    assert 'robot = "mine"' in (root / "etc/fusewatch/fusewatch.toml").read_text()
