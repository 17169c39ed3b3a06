"""The Seek thermal driver, through a pyusb backend that emulates the camera: frames, corrections,
faults, radiometric calibration, and the whole service with it in place of the simulated camera."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from drivers.seek.driver import SeekStep, SeekThermal
from drivers.seek.emulator import SeekEmulator
from drivers.seek.protocol import COMPACT, COMPACT_PRO, Model
from schemas import Header, ThermalFrame, encode
from service.config import FusewatchConfig
from service.recording import Recorder
from service.runtime import Context, Emit
from tests.conftest import ROOT, session, write_config
from tests.helpers.people_truth import PeopleAndTruth, score
from tests.helpers.steps import polls_for


def uniform_scene(model: Model, celsius: float) -> np.ndarray:
    w, h = model.size
    return np.full((h, w), celsius, np.float32)


def frames(step: SeekStep, count: int, timeout: float = 10.0) -> list[Emit]:
    out: list[Emit] = []
    deadline = time.monotonic() + timeout
    while len(out) < count and time.monotonic() < deadline:
        out += step.poll(Context(now_ns=time.time_ns()))
    return out



@pytest.mark.parametrize("model", [COMPACT, COMPACT_PRO], ids=lambda m: m.name)
def test_images_are_flat_fielded_dead_pixels_filled_and_cropped(model: Model) -> None:
    w, h = model.size
    scene = uniform_scene(model, 22.0)
    scene[h // 4: h // 2, w // 4: w // 2] = 34.0  # a warm patch
    emu = SeekEmulator(model, lambda: scene, unit=3, rate_hz=40)
    gain, offset = emu.true_model()
    step = SeekStep(SeekThermal(name="thermal0", model=model.name, celsius_per_count=gain, celsius_offset=offset),
                    FusewatchConfig(), backend=emu)
    out = frames(step, 4)
    assert len(out) == 4 and emu.faults.served["first"] == 1 and emu.faults.served["shutter"] == 1
    frame = out[-1].body
    assert isinstance(frame, ThermalFrame) and frame.counts.shape == (h, w)
    celsius = frame.celsius()
    x, y, ww, hh = model.active
    dead = emu.dead[y:y + hh, x:x + ww]
    assert step.info["dead_pixels"] == int(dead.sum()) > 0
    # Away from the patch's edge every pixel, dead ones included, reads its temperature: the
    # fixed-pattern noise (hundreds of counts, several °C) is gone.
    inner = np.zeros_like(dead)
    inner[2:-2, 2:-2] = True
    edge = np.zeros_like(dead)
    edge[h // 4 - 2: h // 2 + 2, w // 4 - 2: w // 2 + 2] = True
    edge[h // 4 + 2: h // 2 - 2, w // 4 + 2: w // 2 - 2] = False
    check = inner & ~edge
    assert np.abs(celsius - scene)[check].max() < 0.05
    assert np.abs(celsius - scene)[check & dead].max() < 0.05
    assert np.std(emu.fpn) * gain > 2.0  # the noise the flat field took out
    assert out[-1].stamp_ns <= time.time_ns() and out[-1].frame_id == "thermal0"


def test_faults_are_counted_and_said_within_a_second_and_the_camera_comes_back() -> None:
    model = COMPACT_PRO
    emu = SeekEmulator(model, lambda: uniform_scene(model, 25.0), unit=2, rate_hz=20)
    step = SeekStep(SeekThermal(name="thermal0"), FusewatchConfig(), backend=emu)
    assert frames(step, 3)
    emu.faults.short_frames = 2
    assert polls_for(step, 1.5)  # images again after two re-initialisations
    assert step.decode_errors["short-frame"] == 2
    emu.faults.pipe_errors = 1
    assert polls_for(step, 1.0)
    assert step.decode_errors["usb-pipe"] == 1

    emu.faults.stalled_until = time.monotonic() + 3.0  # alive on USB, sending nothing
    t0 = time.monotonic()
    while not step.degraded and time.monotonic() - t0 < 2.0:
        step.poll(Context(now_ns=time.time_ns()))
    assert step.degraded and time.monotonic() - t0 <= 1.0 and step.decode_errors["usb-timeout"] >= 1
    assert polls_for(step, 5.0) and not step.degraded  # reopened once the camera answers

    emu.unplug()
    t0 = time.monotonic()
    while "camera-unplugged" not in step.degraded and time.monotonic() - t0 < 2.0:
        step.poll(Context(now_ns=time.time_ns()))
    assert time.monotonic() - t0 <= 1.0 and step.decode_errors["usb-unplugged"] == 1
    assert not polls_for(step, 1.0)
    opens = step.info["camera_opens"]
    emu.replug()
    assert polls_for(step, 6.0) and not step.degraded and step.info["camera_opens"] == opens + 1
    step.close()


def test_a_camera_missing_at_start_is_waited_for() -> None:
    model = COMPACT_PRO
    emu = SeekEmulator(model, lambda: uniform_scene(model, 25.0), unit=2, rate_hz=20)
    emu.unplug()
    step = SeekStep(SeekThermal(name="thermal0"), FusewatchConfig(), backend=emu)  # no exception: a state
    assert not polls_for(step, 0.5) and "camera-unplugged" in step.degraded
    emu.replug()
    assert polls_for(step, 6.0) and not step.degraded


def record_reference(path: Path, model: Model, unit: int, celsius: float, count: int = 6) -> None:
    emu = SeekEmulator(model, lambda: uniform_scene(model, celsius), unit=unit, rate_hz=40)
    step = SeekStep(SeekThermal(name="thermal0", model=model.name), FusewatchConfig(), backend=emu)
    rec = Recorder(path)
    for e in frames(step, count):
        payload = encode(e.body, Header(robot="r", source="thermal0", frame_id=e.frame_id, stamp_ns=e.stamp_ns))
        rec.add("fusewatch/r/raw/thermal/thermal0", "ThermalFrame/1", payload, e.stamp_ns, e.stamp_ns)
    rec.close()
    step.close()


def calibrate(tmp_path: Path, unit: int) -> Path:
    """Two references (a cold and a warm bath filling the view) -> the unit's model in a calibration file."""
    cold, warm = tmp_path / "cold.mcap", tmp_path / "warm.mcap"
    record_reference(cold, COMPACT_PRO, unit, 15.0)
    record_reference(warm, COMPACT_PRO, unit, 40.0)
    out = tmp_path / "calibration.json"
    run = subprocess.run([sys.executable, "-m", "service.cli", "calibrate", "radiometric", f"{cold}=15",
                          f"{warm}@100,80,40,40=40", "--out", str(out)], cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert run.returncode == 0, run.stderr
    assert "thermal0: °C = counts x" in run.stdout
    return out


def test_radiometric_calibration_finds_the_units_response(tmp_path: Path) -> None:
    out = calibrate(tmp_path, unit=5)
    entry = json.loads(out.read_text())["radiometric"]["thermal0"]
    gain, offset = SeekEmulator(COMPACT_PRO, lambda: uniform_scene(COMPACT_PRO, 0.0), unit=5).true_model()
    counts = np.array([15000.0, 17000.0])  # the fitted model gives the unit's temperatures over its range
    assert np.allclose(entry["celsius_per_count"] * counts + entry["celsius_offset"], gain * counts + offset, atol=0.05)
    # one reference cannot fix a slope: one line, non-zero exit
    bad = subprocess.run([sys.executable, "-m", "service.cli", "calibrate", "radiometric", f"{tmp_path / 'cold.mcap'}=15",
                          "--out", str(out)], cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "two or more" in bad.stderr and len(bad.stderr.strip().splitlines()) == 1


def test_the_service_with_the_seek_driver_finds_people_at_their_temperature(tmp_path: Path, endpoint: str, spawn) -> None:
    """The emulated Seek Pro shows the simulated scene: people distance and temperature (within 1 °C
    after radiometric calibration) against the simulator's truth; uncalibrated they are off."""
    cal = calibrate(tmp_path, unit=7)
    cfg = write_config(tmp_path / "c.toml", endpoint, robot="seek", extra=(
        "[workers.radar]\nenabled = false\n[workers.detect]\nlaser = \"\"\nradar_targets = false\n"
        "[[sensors]]\nname = \"rgbd0\"\nkind = \"sim_rgbd\"\n"
        f"[[sensors]]\nname = \"thermal0\"\nkind = \"seek\"\nemulate = true\nemulate_unit = 7\ncalibration = \"{cal}\"\n"))
    run = spawn("run", "--config", str(cfg), name="run")
    with session(endpoint) as z:
        seen = PeopleAndTruth(z, "seek").wait(40, 120)
    # from the first people the service published: before it, the emulated camera was still starting
    # (its USB initialisation takes a second or more on a loaded machine) and every frame is empty
    seen = seen[next(i for i, (p, _) in enumerate(seen) if p.people):]
    result = score(seen)
    assert result.recall >= 0.8, run.output()[-2000:]
    assert "thermal0" in result.sources
    assert np.median(result.distance_errors) <= 0.05
    assert len(result.temperature_errors) >= 20 and np.median(result.temperature_errors) <= 1.0
