"""The simulated scene's physics: depth, thermal, radar and laser agree with the truth."""

from __future__ import annotations

import math

import numpy as np
import pytest

from drivers.sim import rig
from drivers.sim.body import body_capsules, leg_points, torso_center
from drivers.sim.frames import KINECT, LASER_ANGLES, laser_scan, make_cache, rgbd_frame, thermal_frame, truth
from drivers.sim.radar_cube import ChirpParams, base_to_radar, radar_cube
from drivers.sim.render import rgb_view, thermal_view
from drivers.sim.scene import Scene, Walker, build_scene, walker_state
from service.config import SimScene
from tests.conftest import MODEL, requires_model


def lone_walker(x: float, y: float = 0.0, to: tuple[float, float] | None = None, speed: float = 0.0, skin: float = 34.0) -> Scene:
    # standing still facing the rig (towards -x), unless walking somewhere
    w = Walker(id=1, start=(x, y), end=to or (x - 1e-3, y), speed_mps=speed, pause_s=1.0, phase_s=0.0, height_m=1.75,
               skin_c=skin, shirt_bgr=(40, 40, 180), pants_bgr=(90, 50, 30), skin_bgr=(140, 170, 225),
               hair_bgr=(20, 20, 25), stripes=False)
    return Scene(cfg=SimScene(scenario="empty"), walkers=[w])


def test_a_person_at_two_metres_reads_two_metres_at_their_centre() -> None:
    scene = lone_walker(2.0 + 0.17)  # torso front surface at 2.00 m
    cache = make_cache(rgb_view(), scene, True, False)
    color, depth, ids = rgbd_frame(scene, cache, 0.0, 0)
    tr = truth(scene, 0.0, ids)
    assert tr.people[0].distance_m == pytest.approx(2.0, abs=0.01)
    k = rig.RGB_INTRINSICS
    c = rig.base_to_optical(torso_center(scene.people(0.0)[0]))
    u, v = int(round(k.fx * c[0] / c[2] + k.cx)), int(round(k.fy * c[1] / c[2] + k.cy))
    z = depth[v, u] / 1000.0
    rng = z * math.sqrt(1 + ((u - k.cx) / k.fx) ** 2 + ((v - k.cy) / k.fy) ** 2)
    assert rng == pytest.approx(2.00, abs=0.02)
    assert ids[v, u] == 1


def test_kinect_raw_depth_decodes_to_the_same_metres() -> None:
    """The simulated Kinect's raw frames, decoded by the fusion worker with the model they carry."""
    from schemas import RGBDFrame
    from service.config.forms import parse_form
    from service.fusion.fuse import Fuser

    scene = lone_walker(3.0)
    cache = make_cache(rgb_view(), scene, True, False)
    _, mm, ids = rgbd_frame(scene, cache, 0.0, 0, "mm")
    color, raw, _ = rgbd_frame(scene, cache, 0.0, 0, "kinect_raw")
    person = ids == 1
    assert np.all(raw <= 2047)
    frame = RGBDFrame(color=color, depth=raw, depth_encoding="kinect_raw", kinect_model=KINECT,
                      intrinsics=rig.RGB_INTRINSICS)
    fused = Fuser(None, parse_form("none"), 80.0).fuse(0, frame, {})
    err = np.abs(fused.depth_m[person] - mm[person] / 1000.0)
    assert np.median(err) < 0.01  # raw steps are about 1 cm at 3 m


def test_thermal_pixels_convert_back_to_the_set_temperature() -> None:
    scene = lone_walker(3.0, skin=34.2)
    cache = make_cache(thermal_view(), scene, False, True)
    counts, ids = thermal_frame(scene, cache, 0.0, 0)
    celsius = counts.astype(float) * 0.01 - 273.15
    s = scene.people(0.0)[0]
    face = next(c for c in body_capsules(s) if c.part == "face")
    p = rig.base_to_optical(face.p0)
    uv = thermal_view().project(p[None])[0]
    x, y = int(round(uv[0])), int(round(uv[1]))
    assert ids[y, x] == 1
    assert celsius[y, x] == pytest.approx(34.2, abs=0.2)
    background = celsius[ids == 0]
    assert np.median(background) == pytest.approx(scene.ambient_c, abs=1.5)


def test_radar_range_and_doppler_peaks_match_the_truth() -> None:
    scene = lone_walker(3.4, 0.0, to=(1.0, 0.0), speed=1.0)
    p = ChirpParams()
    t = 1.2  # cruising towards the radar
    s = scene.people(t)[0]
    cube = radar_cube(scene, t, p, np.random.default_rng(0))
    r_true = float(np.linalg.norm(base_to_radar(torso_center(s))))
    s2 = walker_state(s.walker, t + 0.01)
    v_true = (float(np.linalg.norm(base_to_radar(torso_center(s2)))) - r_true) / 0.01
    assert v_true < -0.5
    spec = np.fft.rfft(cube * np.hanning(64), axis=-1)[..., :32]
    spec = spec - spec.mean(axis=1, keepdims=True)
    profile = np.abs(spec).mean(axis=(0, 1))
    bin_m = 3e8 / (2 * p.bandwidth_hz)
    assert abs(int(np.argmax(profile)) - r_true / bin_m) <= 1.0
    rb = int(np.argmax(profile))
    dop = np.fft.fftshift(np.fft.fft(spec[:, :, rb] * np.hanning(24)[None, :], axis=1), axes=1)
    k = int(np.argmax(np.abs(dop).sum(axis=0))) - 12
    v_res = p.wavelength_m / (2 * 24 * p.chirp_period_s)
    assert abs(k * v_res - v_true) <= v_res


def test_laser_sees_two_legs_where_they_are() -> None:
    scene = lone_walker(3.0, 0.6)
    scan = laser_scan(scene, 0.0, np.random.default_rng(0))
    legs = leg_points(scene.people(0.0)[0], rig.LASER_HEIGHT_M)
    assert len(legs) == 2
    for c in legs:
        i = int(np.argmin(np.abs(LASER_ANGLES - math.atan2(c[1], c[0]))))
        assert scan[i] == pytest.approx(float(np.hypot(*c)) - 0.06, abs=0.05)
    assert np.isfinite(scan).sum() > 300  # walls are in range too


def test_the_same_seed_gives_the_same_scene() -> None:
    a, b, c = (build_scene(SimScene(seed=s)) for s in (5, 5, 6))
    assert a.walkers == b.walkers and a.walkers != c.walkers
    ca, cb = make_cache(rgb_view(), a, True, False), make_cache(rgb_view(), b, True, False)
    fa, fb = rgbd_frame(a, ca, 7.3, 3), rgbd_frame(b, cb, 7.3, 3)
    assert all(np.array_equal(x, y) for x, y in zip(fa, fb))


def test_default_scene_has_walkers_that_cross_within_a_minute() -> None:
    scene = build_scene(SimScene())
    assert 3 <= len(scene.walkers) <= 5
    assert all(0.8 <= w.speed_mps <= 1.6 for w in scene.walkers)
    ts = np.arange(0, 60, 0.05)
    gaps = [float(np.hypot(*(walker_state(scene.walkers[0], t).xy - walker_state(scene.walkers[1], t).xy))) for t in ts]
    assert min(gaps) < 0.8
    for w in scene.walkers:
        r = [float(np.hypot(*walker_state(w, t).xy)) for t in ts]
        assert 0.5 <= min(r) and max(r) <= 6.5


def test_low_light_darkens_rgb_but_not_thermal() -> None:
    normal, dark = build_scene(SimScene()), build_scene(SimScene(scenario="dark"))
    c_n, c_d = make_cache(rgb_view(), normal, True, False), make_cache(rgb_view(), dark, True, False)
    assert rgbd_frame(dark, c_d, 2.0, 0)[0].mean() < 0.3 * rgbd_frame(normal, c_n, 2.0, 0)[0].mean()
    t_n, t_d = make_cache(thermal_view(), normal, False, True), make_cache(thermal_view(), dark, False, True)
    assert np.array_equal(thermal_frame(normal, t_n, 2.0, 0)[0], thermal_frame(dark, t_d, 2.0, 0)[0])


def test_glass_hides_people_from_thermal_only() -> None:
    scene = build_scene(SimScene(scenario="glass"))
    t = 2.0
    th = make_cache(thermal_view(), scene, False, True)
    counts, ids = thermal_frame(scene, th, t, 0)
    celsius = counts * 0.01 - 273.15
    behind = [s for s in scene.people(t) if s.xy[0] > scene.room.glass_x and abs(s.xy[1]) < 1.0]
    assert behind
    rgb = make_cache(rgb_view(), scene, True, False)
    _, _, rgb_ids = rgbd_frame(scene, rgb, t, 0)
    for s in behind:
        assert np.count_nonzero(rgb_ids == s.id) > 200  # seen in RGB
    assert celsius.max() < 50 and np.percentile(celsius, 99.5) < 30  # no skin-warm people behind the pane


def _recall(detector, frames: int = 12) -> float:
    from service.detect.measurement.boxes import iou_matrix

    scene = build_scene(SimScene())
    cache = make_cache(rgb_view(), scene, True, False)
    hit = total = 0
    for i in range(frames):
        t = 1.0 + i * 1.37
        color, _, ids = rgbd_frame(scene, cache, t, i)
        tr = truth(scene, t, ids)
        from drivers.sim.frames import unoccluded_pixels

        alone = unoccluded_pixels(scene, cache, t)
        tr = truth(scene, t, ids, alone_px=alone)
        gts = [p for p in tr.people if p.visible and p.visible_fraction > 0.8 and 1.0 <= p.distance_m <= 6.0]
        det = detector.detect(color)
        for g in gts:
            total += 1
            if len(det) and iou_matrix(np.array([g.boxes["rgbd"]]), det.boxes).max() >= 0.5:
                hit += 1
    return hit / max(total, 1)


@requires_model()
def test_a_coco_detector_finds_most_simulated_people() -> None:
    from service.detect.detectors.onnx import OnnxDetector

    assert _recall(OnnxDetector(MODEL)) >= 0.6


def test_opencv_hog_finds_most_simulated_people() -> None:
    from service.detect.detectors.hog import HogDetector

    assert _recall(HogDetector()) >= 0.6
