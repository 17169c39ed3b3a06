"""The arm64 wheel check CI runs before the tests (.ci/arm64-wheels, `make arm64-wheels`; there it
checks JetPack 6's, bookworm's and trixie's Pythons): on Pi OS bookworm's Python it passes on the
project as it is, and fails, naming the requirement, when a dependency has no manylinux aarch64
wheel. Resolves against PyPI (as CI's install does)."""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

from tests.conftest import ROOT

UV = Path(ROOT) / ".venv" / "bin" / "uv"


def check(root: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([str(root / ".ci" / "arm64-wheels")], cwd=root, capture_output=True, text=True, timeout=240,
                          env={**os.environ, "UV": str(UV), "TARGETS": "3.11:aarch64-manylinux_2_36"})


def test_every_dependency_is_an_arm64_wheel_and_one_that_is_not_fails_the_check(tmp_path: Path) -> None:
    (tmp_path / ".ci").mkdir()
    shutil.copy(Path(ROOT) / ".ci" / "arm64-wheels", tmp_path / ".ci")
    pyproject = (Path(ROOT) / "pyproject.toml").read_text()
    (tmp_path / "pyproject.toml").write_text(pyproject)
    ok = check(tmp_path)
    assert ok.returncode == 0, ok.stderr[-2000:]
    assert "arm64 Python 3.11 (aarch64-manylinux_2_36):" in ok.stdout and "every one a wheel" in ok.stdout
    # Intel's RealSense wheels stop at 3.10 for aarch64: as a core dependency it must fail 3.11
    core = pyproject.replace("dependencies = [\n", 'dependencies = [\n    "pyrealsense2>=2.54",\n', 1)
    (tmp_path / "pyproject.toml").write_text(core)
    bad = check(tmp_path)
    assert bad.returncode == 1
    assert "arm64 Python 3.11 (aarch64-manylinux_2_36): a dependency has no wheel" in bad.stderr and "pyrealsense2" in bad.stderr
