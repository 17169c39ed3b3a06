"""Scoring vegetation masks against labels, in the form of the paper's Table VIII and Figs. 13-14:
true-positive rate, false-positive rate, FP/TP, and the peak FP/TP over the images."""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from drivers.sim.frames import CENTIKELVIN, KELVIN_OFFSET_C
from service.config import FusewatchConfig
from service.errors import FusewatchError
from service.progress import progress
from service.runtime.testnode import START_S, TestNode
from service.terrain.analyze import Registered, TerrainAnalyzer
from service.terrain.vegetation import intensity_celsius


@dataclass(frozen=True)
class MaskRates:
    tp: int
    fp: int
    positives: int
    negatives: int

    @property
    def tpr(self) -> float:
        return self.tp / self.positives if self.positives else 0.0

    @property
    def fpr(self) -> float:
        return self.fp / self.negatives if self.negatives else 0.0

    @property
    def fp_per_tp(self) -> float:
        return self.fp / self.tp if self.tp else float("inf") if self.fp else 0.0


def mask_rates(predicted: np.ndarray, truth: np.ndarray, valid: np.ndarray | None = None) -> MaskRates:
    """Pixel counts of a predicted vegetation mask against the true one (within ``valid``)."""
    v = np.ones(truth.shape, bool) if valid is None else valid
    p, t = predicted & v, truth & v
    return MaskRates(int((p & t).sum()), int((p & ~t).sum()), int(t.sum()), int((~t & v).sum()))


def summary(rates: Sequence[MaskRates]) -> dict[str, float]:
    """Means over images (each image counts once, as the paper averages its datasets) and the peak FP/TP."""
    if not rates:
        return {"images": 0}
    ratios = [r.fp_per_tp for r in rates]
    return {"images": len(rates), "tpr": float(np.mean([r.tpr for r in rates])),
            "fpr": float(np.mean([r.fpr for r in rates])), "fp_per_tp": float(np.mean(ratios)),
            "peak_fp_per_tp": float(np.max(ratios))}


@dataclass
class LabelledPair:
    """A registered colour + far-IR pair with its vegetation labels, ready to segment."""

    name: str
    registered: Registered
    vegetation: np.ndarray  # bool


def sim_config(seed: int, view: str, terrain: dict[str, object] | None = None) -> FusewatchConfig:
    """The terrain rig on the simulated scene: both cameras through the simulator's mirrors
    (``view = "omni"``) or as ordinary cameras (``"camera"``), and the terrain worker."""
    from drivers.sim.terrain import SimTerrainColor, SimTerrainThermal, sim_mirror

    sensors: list[dict[str, object]] = [{"kind": "sim_terrain_rgb", "name": "omni_rgb", "view": view},
                                        {"kind": "sim_terrain_ir", "name": "omni_ir", "view": view}]
    worker: dict[str, object] = {"enabled": True, **(terrain or {})}
    if view == "omni":
        for name, spec in (("color_omni", SimTerrainColor), ("thermal_omni", SimTerrainThermal)):
            fields = spec.model_fields
            m = sim_mirror(int(fields["width"].default), int(fields["height"].default))
            worker[name] = {"centre_px": m.centre, "inner_px": m.inner_px, "outer_px": m.outer_px, "horizon_px": m.h_px}
    return FusewatchConfig.model_validate({
        "sim": {"seed": seed, "epoch_ns": int(START_S * 1e9)}, "sensors": sensors,
        "workers": {"terrain": worker, "fusion": {"enabled": False}, "radar": {"enabled": False},
                    "detect": {"enabled": False}}})



def sim_pairs(view: str, seeds: Sequence[int], terrain: dict[str, object] | None = None
              ) -> Iterator[tuple[LabelledPair, TerrainAnalyzer]]:
    """One frame of each seed's scene through the rig's own steps: the simulated cameras render,
    the terrain worker's analyzer registers (unwraps); the labels take the same way (nearest)."""
    from drivers.sim.terrain import SimTerrainColorStep, SimTerrainThermalStep
    from drivers.sim.terrain_scene import VEGETATION_LABELS, frame
    from service.config.kinds import build_step
    from service.terrain.worker import TerrainStep

    for seed in progress(seeds, "scenes"):
        cfg = sim_config(seed, view, terrain)
        rgb_step, ir_step, step = (build_step(n, cfg) for n in ("omni_rgb", "omni_ir", "terrain"))
        assert isinstance(rgb_step, SimTerrainColorStep) and isinstance(ir_step, SimTerrainThermalStep)
        assert isinstance(step, TerrainStep)
        rgb, ir = TestNode(rgb_step, now_s=START_S), TestNode(ir_step, now_s=START_S)
        ir.tick()
        color = next(e for e in rgb.tick() if e.key.startswith("raw/"))
        assert ir_step.last_celsius is not None
        reg = step.analyzer.register(color.body.color, ir_step.last_celsius)  # type: ignore[attr-defined]
        labels = rgb_step.render(frame(rgb_step.world, (color.stamp_ns - cfg.sim.epoch_ns) / 1e9)[2], cv2.INTER_NEAREST)
        if reg.panorama is not None:
            labels = reg.panorama.unwrap(labels, cv2.INTER_NEAREST)
        yield LabelledPair(f"sim{seed}_{view}", reg, np.isin(labels, VEGETATION_LABELS)), step.analyzer


def read_pairs(folder: Path, analyzer: TerrainAnalyzer) -> Iterator[LabelledPair]:
    """NAME_rgb.png, NAME_ir.png (8-bit: IR intensity; 16-bit: centikelvin) and NAME_mask.png
    (vegetation where nonzero), optionally NAME_valid.png (scored where nonzero) and NAME_nir.png
    (a near-IR band: the index is then the classical NDVI)."""
    cfg = analyzer.cfg
    for rgb_path in sorted(folder.glob("*_rgb.png")):
        stem = rgb_path.name[: -len("_rgb.png")]
        ir_path, mask_path = folder / f"{stem}_ir.png", folder / f"{stem}_mask.png"
        missing = [p.name for p in (ir_path, mask_path) if not p.is_file()]
        if missing:
            raise FusewatchError(f"{rgb_path}: no {' or '.join(missing)} beside it")
        bgr = cv2.imread(str(rgb_path), cv2.IMREAD_COLOR)
        ir = cv2.imread(str(ir_path), cv2.IMREAD_UNCHANGED)
        mask = cv2.imread(str(mask_path), cv2.IMREAD_GRAYSCALE)
        if bgr is None or ir is None or mask is None or ir.ndim != 2:
            raise FusewatchError(f"{folder}/{stem}_*.png: cannot read the images (the IR image must be one channel)")
        if ir.dtype == np.uint16:
            celsius = ir.astype(np.float32) * np.float32(CENTIKELVIN) + np.float32(KELVIN_OFFSET_C)
        else:
            celsius = intensity_celsius(ir, cfg.ir_low_c, cfg.ir_high_c)
        reg = analyzer.register(bgr, celsius)
        if mask.shape != reg.valid.shape:
            raise FusewatchError(f"{mask_path}: {mask.shape[1]}x{mask.shape[0]}, the colour image is "
                                 f"{reg.valid.shape[1]}x{reg.valid.shape[0]}")
        nir_path = folder / f"{stem}_nir.png"
        if nir_path.is_file():
            nir = cv2.imread(str(nir_path), cv2.IMREAD_GRAYSCALE)
            if nir is None or nir.shape != mask.shape:
                raise FusewatchError(f"{nir_path}: not a one-channel image the size of the colour image")
            reg.nir = nir
        valid_path = folder / f"{stem}_valid.png"
        if valid_path.is_file():
            v = cv2.imread(str(valid_path), cv2.IMREAD_GRAYSCALE)
            if v is not None and v.shape == mask.shape:
                reg.valid &= v > 0
        yield LabelledPair(stem, reg, mask > 0)


def write_pair(folder: Path, pair: LabelledPair, analyzer: TerrainAnalyzer) -> None:
    """A pair as the files read_pairs reads (IR as 8-bit intensity on the analyzer's span)."""
    from service.terrain.vegetation import ir_intensity

    r = pair.registered
    cv2.imwrite(str(folder / f"{pair.name}_rgb.png"), r.bgr)
    cv2.imwrite(str(folder / f"{pair.name}_ir.png"), ir_intensity(r.celsius, analyzer.cfg.ir_low_c, analyzer.cfg.ir_high_c))
    cv2.imwrite(str(folder / f"{pair.name}_mask.png"), pair.vegetation.astype(np.uint8) * 255)
    cv2.imwrite(str(folder / f"{pair.name}_valid.png"), r.valid.astype(np.uint8) * 255)


def score_pairs(pairs: Iterable[LabelledPair], analyzer: TerrainAnalyzer
                ) -> list[tuple[str, MaskRates, MaskRates]]:
    """(name, MNDVI alone, TRF) for each pair, segmented by the terrain worker's own code."""
    out = []
    for p in pairs:
        seg = analyzer.segment(p.registered)
        out.append((p.name, mask_rates(seg.index_mask, p.vegetation, p.registered.valid),
                    mask_rates(seg.trf, p.vegetation, p.registered.valid)))
    return out
