"""Vegetation from colour + far-IR: the paper's index, thresholds and region fusion on hand-made
images, then TRF against MNDVI alone on the simulated terrain scene (ordinary and omni rigs,
seeds tuned on and seeds held out), and people on the panorama."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import cv2
import numpy as np
import pytest

from service.config import FusewatchConfig
from service.detect.detectors.detections import Detections
from service.detect.detectors.panorama_tiles import bearing_of_box, detect_panorama
from service.evaluate.terrain import score_pairs, sim_pairs, summary
from service.terrain.thermal_regions import (
    genetic_thresholds,
    grow,
    histogram,
    otsu_threshold,
    three_class_objective,
    three_class_thresholds,
    triangle_threshold,
    within_class_variance,
)
from service.terrain.trf import TrfParams, segment
from service.terrain.vegetation import mndvi, ndvi
from tests.conftest import MODEL
from tests.test_rigs import rig_config

TUNED_SEEDS = range(0, 4)  # the index threshold and spread were chosen looking at these
HELD_OUT_SEEDS = range(100, 106)


def test_mndvi_is_eq_6_and_ndvi_eq_5() -> None:
    ir = np.array([[200, 100, 0]], np.uint8)
    red = np.array([[50, 100, 0]], np.uint8)
    assert mndvi(ir, red) == pytest.approx(np.array([[0.6, 0.0, 0.0]]))
    assert ndvi(red, ir)[0, 0] == pytest.approx(-0.6)


def bimodal(rng: np.random.Generator, means: tuple[int, ...], n: int = 4000) -> np.ndarray:
    return np.clip(np.concatenate([rng.normal(m, 6, n) for m in means]), 0, 255).astype(np.uint8)


def test_eq_11_minimised_is_otsu_and_three_classes_split_three_materials() -> None:
    rng = np.random.default_rng(0)
    img = bimodal(rng, (60, 170)).reshape(80, 100)
    t_cv, _ = cv2.threshold(img, 0, 255, cv2.THRESH_BINARY | cv2.THRESH_OTSU)
    assert abs(otsu_threshold(histogram(img)) - (t_cv + 1)) <= 1
    # eq. (11) by its definition at one split, against the vectorised form
    t = 100
    lo, hi = img[img < t].astype(float), img[img >= t].astype(float)
    by_hand = (lo.size * lo.var() + hi.size * hi.var()) / img.size
    assert within_class_variance(histogram(img))[t - 1] == pytest.approx(by_hand, rel=1e-9)
    assert 80 < triangle_threshold(img) < 170

    sky_veg_pavement = bimodal(rng, (10, 120, 200)).reshape(120, 100)
    t1, t2 = three_class_thresholds(histogram(sky_veg_pavement))
    assert 25 < t1 < 105 and 135 < t2 < 185
    hist = histogram(sky_veg_pavement)
    g1, g2 = genetic_thresholds(hist, seed=3, budget_s=1.0)
    # any split in the empty gaps between the modes is as good: the GA finds one as good as the search's
    assert 25 < g1 < 105 and 135 < g2 < 185
    assert three_class_objective(hist, g1, g2) <= 1.01 * three_class_objective(hist, t1, t2)
    assert genetic_thresholds(histogram(sky_veg_pavement), seed=3, budget_s=1.0) == (g1, g2)  # seeded


def test_region_growing_keeps_only_the_seeded_parts() -> None:
    img = np.zeros((40, 40), np.uint8)
    img[5:15, 5:15] = 100  # seeded
    img[25:35, 25:35] = 100  # same temperature, not connected, no seed
    seeds = np.zeros_like(img, bool)
    seeds[8, 8] = True
    region = grow(img, seeds, 90, 110)
    assert region[5:15, 5:15].all() and not region[25:35, 25:35].any() and region.sum() == 100


def test_trf_drops_what_fools_the_index() -> None:
    """Grass (cool, low red), pavement (warm, high red), and a red-absorbing painted panel (warm, low
    red): MNDVI marks the grass and the panel; TRF keeps the grass."""
    red = np.full((60, 90), 150, np.uint8)
    ir = np.full((60, 90), 200, np.uint8)
    red[:, :30], ir[:, :30] = 50, 130  # grass
    red[:, 60:], ir[:, 60:] = 35, 215  # paint
    red[:10], ir[:10] = 160, 0  # sky
    rng = np.random.default_rng(1)
    ir = np.clip(ir + rng.normal(0, 2, ir.shape), 0, 255).astype(np.uint8)
    s = segment(red, ir, TrfParams())
    assert s.index_mask[20:, :30].all() and s.index_mask[20:, 60:].all()
    assert s.trf[20:, :30].mean() > 0.98 and not s.trf[:, 60:].any()
    nonveg = segment(red, ir, TrfParams(fusion="nonvegetation"))
    assert not nonveg.trf[:, 60:].any() and nonveg.trf.sum() <= s.trf.sum()


def terrain_scores(view: str, seeds: range) -> tuple[dict[str, float], dict[str, float]]:
    """MNDVI alone and TRF against the scene's labels, through the rig's own steps (what
    `fusewatch eval-terrain --sim` runs)."""
    pairs = list(sim_pairs(view, seeds))
    rows = score_pairs([p for p, _ in pairs], pairs[0][1])
    return summary([m for _, m, _ in rows]), summary([t for _, _, t in rows])


@pytest.mark.parametrize("rig", ["omni", "camera"])
def test_trf_has_fewer_false_positives_than_mndvi_at_the_same_true_positives(rig: str) -> None:
    for seeds in (TUNED_SEEDS, HELD_OUT_SEEDS):
        index, fused = terrain_scores(rig, seeds)
        print(f"{rig} seeds {seeds.start}-{seeds.stop - 1}: MNDVI {index}  TRF {fused}")
        assert fused["fpr"] < 0.5 * index["fpr"] and fused["fp_per_tp"] < 0.5 * index["fp_per_tp"]
        assert fused["tpr"] > index["tpr"] - 0.05


def test_panorama_detection_wraps_across_the_seam() -> None:
    """A fake detector that finds the one dark figure in whatever tile it is given: the figure
    standing on the seam comes back once, whole, centred within the panorama."""
    pano = np.full((100, 800, 3), 200, np.uint8)
    pano[30:90, 790:] = 0
    pano[30:90, :12] = 0  # 22 px wide, across column 0

    def dark(tile: np.ndarray) -> Detections:
        n, _, stats, _ = cv2.connectedComponentsWithStats((tile[..., 0] == 0).astype(np.uint8))
        whole = [s for s in stats[1:] if s[0] > 0 and s[0] + s[2] < tile.shape[1]]  # cut by the tile edge: no one
        return Detections(np.array([s[:4] for s in whole], float).reshape(-1, 4), np.full(len(whole), 0.9))

    found = detect_panorama(dark, pano)
    assert len(found) == 1
    x, _, w, _ = found.boxes[0]
    assert w == 22 and 0 <= x + w / 2 < 800 and x == -10
    bearings = (np.arange(800) * 2 * np.pi / 800).astype(np.float32)
    assert bearing_of_box(found.boxes[0], bearings) == pytest.approx(np.deg2rad(0.45), abs=1e-6)


needs_model = pytest.mark.skipif(not MODEL.exists(), reason="../shared/models/yolox_nano.onnx is not there")


@needs_model
def test_people_on_the_simulated_omni_rig_have_their_bearings() -> None:
    """The rig's steps (cameras, terrain worker, detector with YOLOX-Nano on the panorama) over
    6 s on two scenes: every person in view counted, matched to the truth by bearing (5 deg)."""
    from service import keys
    from tests.helpers.steps import START_S, node, only

    tp = fp = fn = 0
    for seed in (3, 104):
        cfg = rig_config("omni-terrain", seed, lambda raw: raw["workers"]["detect"].update(model=str(MODEL)))
        rgb, ir, terrain, detect = (node(n, cfg) for n in ("omni_rgb", "omni_ir", "terrain", "detect"))
        rgb.subscribed.add(keys.SIM_TRUTH)
        for k in range(60):
            for n in (rgb, ir, terrain, detect):
                n.now_s = START_S + k / 10
            assert ir.core.ticker is not None
            if ir.core.ticker.next_ns <= ir.now_s * 1e9:  # the IR camera at its own 8.7 Hz
                for e in ir.tick():
                    terrain.feed(e.key, e.body, e.stamp_ns)
            out = rgb.tick()
            f = only(out, keys.raw("rgbd", "omni_rgb"))
            pano = only(terrain.feed(f.key, f.body, f.stamp_ns), keys.fused("omni_rgb"))
            people = only(detect.feed(pano.key, pano.body, pano.stamp_ns), keys.PEOPLE).body.people
            if k < 10:  # tracks are born after min_hits frames
                continue
            truth = [np.arctan2(p.position_m[1], p.position_m[0]) for p in only(out, keys.SIM_TRUTH).body.people]
            found = [p.bearing_rad for p in people]
            assert all(b is not None for b in found)
            unmatched = list(truth)
            for b in found:
                d = [abs((b - t + np.pi) % (2 * np.pi) - np.pi) for t in unmatched]  # type: ignore[operator]
                if d and min(d) < np.deg2rad(5):
                    unmatched.pop(int(np.argmin(d)))
                    tp += 1
                else:
                    fp += 1
            fn += len(unmatched)
    precision, recall = tp / max(tp + fp, 1), tp / max(tp + fn, 1)
    print(f"omni rig people: P {precision:.3f} R {recall:.3f} ({tp} matched, {fp} false, {fn} missed)")
    assert precision >= 0.9 and recall >= 0.9


def test_a_terrain_worker_without_its_cameras_is_one_line() -> None:
    with pytest.raises(ValueError, match=r"workers.terrain.thermal: reads raw/thermal/omni_ir, which no enabled process "):
        FusewatchConfig.model_validate({"sensors": [{"kind": "sim_terrain_rgb", "name": "omni_rgb"}],
                                        "workers": {"terrain": {"enabled": True}, "fusion": {"enabled": False},
                                                    "radar": {"enabled": False}, "detect": {"enabled": False}}})
    with pytest.raises(ValueError, match=r"outer_px 10.0 must be larger than inner_px 20.0"):
        FusewatchConfig.model_validate({"workers": {"terrain": {"color_omni": {"inner_px": 20, "outer_px": 10}}}})
    with pytest.raises(ValueError, match=r"set color_omni and thermal_omni together"):
        FusewatchConfig.model_validate({"workers": {"terrain": {"color_omni": {"outer_px": 200}}}})


@needs_model
def test_the_omni_terrain_rig_runs_through_real_processes(tmp_path: Path, endpoint: str, spawn) -> None:
    """`fusewatch run` on deploy/rigs/omni-terrain.toml: a subscriber gets Terrain at the configured
    2 Hz (vegetation mask as PNG, passability per sector) and people with bearings."""
    import threading
    import time

    from schemas import People, Terrain, decode
    from tests.conftest import session
    from tests.test_rigs import rig

    cfg = rig("omni-terrain", endpoint, tmp_path, "omni")
    spawn("run", "--config", str(cfg), "--model", str(MODEL), name="run")
    got: dict[str, list[tuple[float, object]]] = {"terrain": [], "people": []}
    lock = threading.Lock()

    def on(kind: str, cls: type) -> Callable[[object], None]:
        def cb(s: object) -> None:
            with lock:
                got[kind].append((time.monotonic(), decode(s.payload.to_bytes(), cls).body))  # type: ignore[attr-defined]
        return cb

    with session(endpoint) as z:
        z.declare_subscriber("fusewatch/omni/terrain", on("terrain", Terrain))
        z.declare_subscriber("fusewatch/omni/people", on("people", People))
        deadline = time.monotonic() + 90
        while time.monotonic() < deadline:
            with lock:
                if len(got["terrain"]) >= 12 and any(p.people for _, p in got["people"][-5:]):  # type: ignore[attr-defined]
                    break
            time.sleep(0.5)
    with lock:
        terrain = [t for _, t in got["terrain"]]
        stamps = [s for s, _ in got["terrain"]]
        people = [q for _, p in got["people"] for q in p.people]  # type: ignore[attr-defined]
    assert len(terrain) >= 12, len(terrain)
    rate = (len(stamps) - 1) / (stamps[-1] - stamps[1])
    assert 1.0 <= rate <= 5.0, rate
    last = terrain[-1]
    assert isinstance(last, Terrain) and last.panorama and len(last.sector_passable) == 12
    assert 0.05 < last.vegetation_fraction < last.index_fraction < 0.6
    mask = cv2.imdecode(np.frombuffer(last.mask_png or b"", np.uint8), cv2.IMREAD_GRAYSCALE)
    assert mask.shape == (181, 1760) and abs((mask > 0).mean() - last.vegetation_fraction) < 0.05
    assert people and all(q.bearing_rad is not None and q.distance_m is None for q in people)


def test_config_check_names_a_missing_or_bad_mirror_calibration(tmp_path: Path) -> None:
    import subprocess
    import sys

    from tests.conftest import ROOT

    bad = tmp_path / "mirror.yaml"
    bad.write_text("K: [1, 2]\nD: [0, 0, 0, 0]\nXi: [1.5]\n")
    rig = (ROOT / "deploy" / "rigs" / "omni-terrain.toml").read_text()
    cfg = tmp_path / "omni.toml"
    cfg.write_text(rig.replace("[workers.terrain.color_omni]   # the simulated mirror of a 640x480 image",
                               f'[workers.terrain.color_omni]\nmodel = "{bad}"'))
    r = subprocess.run([sys.executable, "-m", "service.cli", "config", "check", str(cfg)], cwd=ROOT, capture_output=True,
                       text=True, timeout=60)
    assert r.returncode == 1, r.stdout + r.stderr  # config check: 1 when the configuration has problems
    assert f"{bad}: not an OCamCalib or Mei calibration (K needs 9 numbers, D 4 (k1 k2 p1 p2), Xi 1) " \
           "(workers.terrain.color_omni.model)" in r.stdout + r.stderr


def test_eval_terrain_on_a_folder_of_labelled_pairs_matches_the_simulated_run(tmp_path: Path) -> None:
    """`eval-terrain --sim --write DIR` saves the pairs it scored; `eval-terrain DIR` reads them back and
    scores the same; a folder with a pair missing its mask is one line."""
    import json
    import subprocess
    import sys

    from tests.conftest import ROOT

    def run(*args: str) -> subprocess.CompletedProcess[str]:
        return subprocess.run([sys.executable, "-m", "service.cli", "eval-terrain", *args], cwd=ROOT, capture_output=True,
                              text=True, timeout=120)

    sim = run("--sim", "--view", "camera", "--seeds", "100", "101", "--write", str(tmp_path / "pairs"), "--json")
    assert sim.returncode == 0, sim.stderr
    folder = run(str(tmp_path / "pairs"), "--json")
    assert folder.returncode == 0, folder.stderr

    def table(out: str) -> dict[str, dict[str, float]]:
        return [json.loads(line) for line in out.splitlines() if line.startswith('{"summary"')][0]["summary"]

    a, b = table(sim.stdout), table(folder.stdout)
    assert a["TRF"]["images"] == 2 and a["TRF"]["fpr"] < a["MNDVI"]["fpr"]
    for method in ("MNDVI", "TRF"):
        assert abs(a[method]["tpr"] - b[method]["tpr"]) < 0.01 and abs(a[method]["fpr"] - b[method]["fpr"]) < 0.01
    (tmp_path / "pairs" / "sim100_camera_mask.png").unlink()
    bad = run(str(tmp_path / "pairs"))
    assert bad.returncode != 0 and "sim100_camera_rgb.png: no sim100_camera_mask.png beside it" in bad.stderr + bad.stdout


def test_a_mirror_left_out_of_the_configuration_is_found_in_the_first_image() -> None:
    from drivers.sim.terrain import sim_mirror
    from service.config.workers import OmniCamera
    from service.terrain.analyze import omni_panorama

    ((_, analyzer),) = sim_pairs("omni", [100])
    donut = analyzer.color_pano
    assert donut is not None
    image = np.zeros((480, 640, 3), np.uint8)
    cv2.circle(image, (320, 240), 230, (150, 160, 170), -1)  # the mirror's disc, as in the simulated frame
    cv2.circle(image, (320, 240), 40, (0, 0, 0), -1)
    found = omni_panorama(OmniCamera(inner_px=40, horizon_px=160), image, 181, 1760, "color_omni")
    given = sim_mirror(640, 480)
    assert np.abs(found.src_xy - donut.src_xy).max() < 0.02 * given.outer_px  # within 2 % of the mirror's radius


def test_on_the_thermal_rgbd_rig_terrain_reads_the_fused_frames_and_reports_a_quiet_thermal_camera() -> None:
    """source = "fused": the fusion worker's registered frames (of an indoor room: its bluish walls at
    room temperature look like vegetation to both, the failure the paper names for the index)."""
    from schemas import Terrain
    from service import keys
    from tests.helpers.steps import START_S, node, only
    from tests.helpers.steps import config as sim_config

    cfg = sim_config()
    cfg.workers.terrain = cfg.workers.terrain.model_copy(update={"enabled": True, "source": "fused"})
    thermal, rgbd, fusion, terrain = (node(n, cfg) for n in ("thermal0", "rgbd0", "fusion", "terrain"))
    th = only(thermal.tick(), keys.raw("thermal", "thermal0"))
    fusion.feed(th.key, th.body, th.stamp_ns)
    rgbd.now_s = fusion.now_s = terrain.now_s = START_S + 0.03
    frame = only(rgbd.tick(), keys.raw("rgbd", "rgbd0"))
    fused = only(fusion.feed(frame.key, frame.body, frame.stamp_ns), keys.fused("rgbd0"))
    out = only(terrain.feed(fused.key, fused.body, fused.stamp_ns), keys.TERRAIN).body
    assert isinstance(out, Terrain) and not out.panorama and out.sector_passable == []
    assert out.vegetation_fraction <= out.index_fraction and len(out.thresholds) == 2
    mask = cv2.imdecode(np.frombuffer(out.mask_png or b"", np.uint8), cv2.IMREAD_GRAYSCALE)
    assert mask.shape == fused.body.color.shape[:2]
    # no thermal in the fused frames: nothing to fuse, and health says so
    fusion.advance(1.5)
    rgbd.now_s = terrain.now_s = fusion.now_s
    frame = only(rgbd.tick(), keys.raw("rgbd", "rgbd0"))
    fused = only(fusion.feed(frame.key, frame.body, frame.stamp_ns), keys.fused("rgbd0"))
    assert terrain.feed(fused.key, fused.body, fused.stamp_ns) == []
    assert "no-thermal" in terrain.health().degraded


def test_a_near_ir_band_makes_the_index_the_classical_ndvi(tmp_path: Path) -> None:
    """With NAME_nir.png beside a pair, eval-terrain scores NDVI (eq. 5): near-IR is high on leaves
    (chlorophyll) and low on the paint, so the index alone no longer marks the paint."""
    from service.config.workers import TerrainWorker
    from service.evaluate.terrain import read_pairs
    from service.terrain.analyze import TerrainAnalyzer

    red = np.full((40, 60), 150, np.uint8)
    red[:, :20], red[:, 40:] = 50, 35  # grass, paint
    ir = np.full((40, 60), 200, np.uint8)
    ir[:, :20] = 130
    ir[:, 40:] = 215
    nir = np.full((40, 60), 120, np.uint8)
    nir[:, :20], nir[:, 40:] = 200, 30
    truth = np.zeros((40, 60), np.uint8)
    truth[:, :20] = 255
    bgr = np.dstack([np.full_like(red, 90), np.full_like(red, 120), red])
    for name, img in (("p_rgb", bgr), ("p_ir", ir), ("p_mask", truth)):
        cv2.imwrite(str(tmp_path / f"{name}.png"), img)
    analyzer = TerrainAnalyzer(TerrainWorker())
    (without,) = read_pairs(tmp_path, analyzer)
    assert analyzer.segment(without.registered).index_mask[:, 40:].all()  # MNDVI is fooled by the paint
    cv2.imwrite(str(tmp_path / "p_nir.png"), nir)
    (with_nir,) = read_pairs(tmp_path, analyzer)
    seg = analyzer.segment(with_nir.registered)
    assert seg.index_mask[:, :20].all() and not seg.index_mask[:, 20:].any()
