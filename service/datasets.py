"""Real recordings under ../shared/data republished as fusewatch frames.

Each message comes with its sensor class (rgbd, thermal, radar); whoever publishes it picks the key.

- LLVIP-style paired folders (``visible/`` + ``infrared/`` with the same file names, already
  registered): RGBDFrame (no depth) and ThermalFrame. The infrared JPEGs hold 8-bit display
  values, not temperatures; they are mapped linearly onto 15-40 °C so that thermal detection and
  unified images work, and the frames say so by that radiometric model.
- Infineon ifxdaq recordings (``RadarIfxAvian_00/radar.npy`` + ``config.json``): RadarCube.
- TI people-counting frame histories (``fHist*.mat``): RadarPoints.
"""

from __future__ import annotations

import json
import time
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING

import cv2
import numpy as np

from schemas import Message, RadarCube, RadarPoints, RGBDFrame, ThermalFrame
from schemas.messages import Intrinsics
from service import keys
from service.errors import FusewatchError
from service.runtime.process import Process

if TYPE_CHECKING:
    from service.config.models import FusewatchConfig

DISPLAY_MIN_C, DISPLAY_SPAN_C = 15.0, 25.0
C = 299_792_458.0


def paired_images(root: Path) -> list[tuple[Path, Path]]:
    """(visible, infrared) pairs with the same name, under root or its */ subfolders."""
    out = []
    for base in [root, *sorted(p for p in root.iterdir() if p.is_dir())]:
        vis, ir = base / "visible", base / "infrared"
        if vis.is_dir() and ir.is_dir():
            out += [(v, ir / v.name) for v in sorted(vis.glob("*.jpg")) if (ir / v.name).exists()]
    return out


def image_frames(pairs: list[tuple[Path, Path]]) -> Iterator[tuple[str, Message, str]]:
    for vis, ir in pairs:
        color = cv2.imread(str(vis), cv2.IMREAD_COLOR)
        gray = cv2.imread(str(ir), cv2.IMREAD_GRAYSCALE)
        if color is None or gray is None:
            continue
        h, w = color.shape[:2]
        k = Intrinsics(fx=float(w), fy=float(w), cx=w / 2, cy=h / 2)  # nominal: the dataset gives no intrinsics
        yield "rgbd", RGBDFrame(color=color, intrinsics=k), vis.stem
        yield "thermal", ThermalFrame(counts=gray.astype(np.uint16), celsius_per_count=DISPLAY_SPAN_C / 255,
                                                            celsius_offset=DISPLAY_MIN_C), ir.stem


def ifx_cubes(root: Path) -> tuple[Iterator[tuple[str, Message, str]], float]:
    npy = next(root.rglob("radar.npy"))
    cfg = json.loads((npy.parent / "config.json").read_text())["device_config"]["fmcw_single_shape"]
    data = np.load(npy)  # [frames, rx, chirps, samples] uint16 12-bit codes
    bw = cfg["end_frequency_Hz"] - cfg["start_frequency_Hz"]
    fs, n = cfg["sample_rate_Hz"], cfg["num_samples_per_chirp"]
    # BGT60TR13C: RX1 and RX3 side by side, RX2 above RX3 (L shape), half a wavelength apart.
    pos = [(0.0, 0.0), (0.5, 0.5), (0.5, 0.0)][: data.shape[1]]

    def gen() -> Iterator[tuple[str, Message, str]]:
        for i, frame in enumerate(data):
            x = frame.astype(np.float32) / 4095.0
            x -= x.mean(axis=-1, keepdims=True)
            yield "radar", RadarCube(
                adc=x, carrier_hz=float(cfg["start_frequency_Hz"]), bandwidth_hz=float(bw), sample_rate_hz=float(fs),
                chirp_duration_s=n / fs, chirp_period_s=float(cfg["chirp_repetition_time_s"]), num_tx=1,
                rx_positions_lambda=pos), f"frame{i}"

    return gen(), 1.0 / float(cfg["frame_repetition_time_s"])


def ti_points(mat: Path) -> Iterator[tuple[str, Message, str]]:
    from scipy.io import loadmat

    hist = loadmat(str(mat), squeeze_me=True, struct_as_record=False)["fHist"]
    for i, fr in enumerate(np.atleast_1d(hist)):
        pc = np.atleast_2d(np.asarray(getattr(fr, "pointCloud", np.zeros((4, 0))), float))
        if pc.shape[0] != 4:
            pc = pc.reshape(4, -1) if pc.size % 4 == 0 else np.zeros((4, 0))
        r, az, dop, snr = pc
        # TI convention: azimuth from boresight, positive to the right; the sensor looks along +y
        xyz = np.stack([r * np.sin(az), r * np.cos(az), np.zeros_like(r)], axis=1).astype(np.float32)
        yield "radar", RadarPoints(xyz_m=xyz, radial_velocity_mps=dop.astype(np.float32),
                                                       snr_db=snr.astype(np.float32),
                                                       frame_number=int(getattr(fr, "targetFrameNum", i))), f"frame{i}"


def dataset_source(root: Path) -> tuple[Iterator[tuple[str, Message, str]], float]:
    """Messages of a dataset folder and their base rate (Hz)."""
    pairs = paired_images(root)
    if pairs:
        return image_frames(pairs), 10.0  # two messages per pair: 5 pairs a second
    if any(root.rglob("radar.npy")):
        return ifx_cubes(root)
    mats = sorted(root.glob("fHist*.mat"))
    if mats:
        return ti_points(mats[0]), 20.0
    raise FusewatchError(f"{root}: not a dataset fusewatch can replay (paired visible/infrared images, "
                         "an ifxdaq radar.npy, or a TI fHist .mat)")


def dataset_keys(cfg: FusewatchConfig) -> dict[str, str]:
    """Where a dataset's messages go: the keys the workers read (the configured sensor names)."""
    return {"rgbd": keys.raw("rgbd", cfg.workers.fusion.rgbd), "thermal": keys.raw("thermal", cfg.workers.fusion.thermal),
            "radar": keys.raw("radar", cfg.workers.radar.radar)}


def replay_dataset(node: Process, root: Path, rate: float, fast: bool, loop: bool) -> int:
    where = dataset_keys(node.cfg)
    sent = 0
    pubs: dict[str, object] = {}
    while True:
        source, hz = dataset_source(root)
        period = 1.0 / (hz * rate)
        due = time.perf_counter()
        for cls, msg, frame_id in source:
            key = where[cls]
            if node.stop.is_set():
                return sent
            if not fast:
                wait = due - time.perf_counter()
                if wait > 0 and node.stop.wait(wait):
                    return sent
                due += period
            pub = pubs.get(key)
            if pub is None:
                pub = pubs[key] = node.bus.publisher(key, type(msg), lossless=fast)
            pub.put(msg, time.time_ns(), frame_id=frame_id)  # type: ignore[attr-defined]
            sent += 1
        if not loop:
            return sent
