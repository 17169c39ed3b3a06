"""The radar chain on the real recordings in ../shared/data, against what each SOURCE.md says of
its scene (none has positions): a person breathing in front of a BGT60TR13C, two and three corner
reflectors, and TI's OpenRadar frame with a target moving near range bin 40. Targets found, their
ranges, the recording's frame rate, and the chain's time per frame."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from schemas import RadarCube
from service.radar.chain import ChainConfig, RadarChain
from service.radar.worker import cube_params

OPENRADAR_MOVER_BIN = 40  # the notebook: "a target moving towards the radar near range bin ~40"


def _run(msgs: list[RadarCube], cfg: ChainConfig) -> tuple[list[np.ndarray], float, dict[str, object]]:
    """Every frame's target ranges, the chain's ms a frame, and the middle frame's range-Doppler map."""
    chain = RadarChain(cube_params(msgs[0]), cfg)
    ranges, t0 = [], time.perf_counter()
    middle = None
    for i, m in enumerate(msgs):
        out = chain.process(m.adc)
        ranges.append(np.asarray(out.targets.range_m, float))
        if i == len(msgs) // 2:
            middle = out.power
    ms = (time.perf_counter() - t0) / len(msgs) * 1000
    assert middle is not None
    return ranges, ms, range_doppler(middle, chain)


def range_doppler(power: np.ndarray, chain: RadarChain) -> dict[str, object]:
    """A frame's range-Doppler map for the report: dB over the median cell, zero velocity in the middle."""
    db = 10 * np.log10(np.fft.fftshift(power, axes=0) / (np.median(power) + 1e-20) + 1e-12)
    return {"range_doppler_db": np.round(db, 1).tolist(), "range_max_m": round(float(chain.ranges[-1]), 3),
            "velocity_max_mps": round(float(np.abs(chain.velocities).max()), 3)}


def bgt60(root: Path, cfg: ChainConfig) -> tuple[list[RadarCube], float]:
    from service.datasets import ifx_cubes

    gen, hz = ifx_cubes(root)
    msgs = [m for _, m, _ in gen]
    assert all(isinstance(m, RadarCube) for m in msgs)
    return msgs, hz  # type: ignore[return-value]


def person_breathing(root: Path) -> dict[str, object]:
    msgs, hz = bgt60(root, ChainConfig())
    # a person breathing is still within a frame: only the average over frames removes the room
    ranges, ms, rd = _run(msgs, ChainConfig(max_range_m=0.87, min_range_m=0.05, threshold_db=10, clutter="frame_average"))
    found = [r for r in ranges if r.size]
    # what moves between frames, in plain numpy (range FFT minus the mean over frames): the
    # recording's only reference for where the person is
    res = cube_params(msgs[0]).range_resolution_m
    adc = np.stack([m.adc for m in msgs])
    spec = np.fft.rfft(adc - adc.mean(axis=-1, keepdims=True), axis=-1)
    moving = (np.abs(spec - spec.mean(axis=0, keepdims=True)) ** 2).mean(axis=(0, 1, 2))
    nearest = np.concatenate([r[:1] for r in found]) if found else np.zeros(0)
    return {"recording": "bgt60_person_breathing", "frames": len(msgs), "frame_rate_hz": round(hz, 2),
            "frames_with_target": round(len(found) / len(msgs), 3),
            "median_range_m": round(float(np.median(nearest)), 3) if nearest.size else None,
            "moving_energy_peak_m": round((int(np.argmax(moving[2:])) + 2) * res, 3), "range_resolution_m": round(res, 4),
            "chain_ms_per_frame": round(ms, 3), **rd}


def reflectors(root: Path, count: int) -> dict[str, object]:
    msgs, hz = bgt60(root, ChainConfig())
    ranges, ms, _ = _run(msgs, ChainConfig(max_range_m=4.0, min_range_m=0.2, clutter="none"))
    per_frame = [len(r) for r in ranges]
    return {"recording": f"bgt60_{count}_reflectors", "frames": len(msgs), "frame_rate_hz": round(hz, 2),
            "reflectors_said": count, "targets_per_frame_median": float(np.median(per_frame)),
            "frames_with_that_many": round(float(np.mean([n == count for n in per_frame])), 3),
            "ranges_m": sorted(round(float(v), 2) for v in (ranges[len(ranges) // 2] if ranges else [])),
            "chain_ms_per_frame": round(ms, 3)}


def signed16(v: np.ndarray) -> np.ndarray:
    """The assets' 16-bit two's-complement codes, stored as unsigned numbers (their SOURCE.md)."""
    return np.asarray(((v.astype(np.int64) + 32768) % 65536) - 32768)


def openradar(path: Path) -> dict[str, object]:
    """simple_frame_1: one antenna's 128 chirps of 128 samples, the frame the notebook describes."""
    raw = np.load(path)
    cube = (signed16(raw.real) + 1j * signed16(raw.imag)).astype(np.complex64)[None]  # [rx, chirps, samples]
    # the notebooks' parameters: 2.5 Msps, 60 MHz/us, 128 samples, 77.42 GHz
    msg = RadarCube(adc=cube, carrier_hz=77.42e9, bandwidth_hz=60e12 * 128 / 2.5e6, sample_rate_hz=2.5e6,
                    chirp_duration_s=128 / 2.5e6, chirp_period_s=92e-6, num_tx=1, rx_positions_lambda=[(0.0, 0.0)])
    (ranges,), ms, rd = _run([msg], ChainConfig(max_range_m=8.0))
    res = cube_params(msg).range_resolution_m
    mover_m = OPENRADAR_MOVER_BIN * res
    return {"recording": "openradar_simple_frame_1", "frames": 1, "targets": len(ranges),
            "ranges_m": sorted(round(float(v), 2) for v in ranges), "mover_said_m": round(mover_m, 2),
            "nearest_to_mover_m": round(float(ranges[np.argmin(np.abs(ranges - mover_m))]), 2) if ranges.size else None,
            "range_resolution_m": round(res, 4), "chain_ms_per_frame": round(ms, 3), **rd}


def evaluate(data: Path) -> list[dict[str, object]]:
    out: list[dict[str, object]] = []
    person = data / "radar_bgt60tr13c_person_breathing"
    if person.exists():
        out.append(person_breathing(person))
    for n in (2, 3):
        found = sorted((data / "radar_bgt60tr13c_corner_reflectors").glob(f"{n}_reflectors*"))
        if found:
            out.append(reflectors(found[0], n))
    ti = data / "radar_ti_openradar_adc" / "simple_frame_1.npy"
    if ti.exists():
        out.append(openradar(ti))
    return out
