"""Detection on the simulated scene against sim/truth, on real image pairs, and the detectors' decoding."""

from __future__ import annotations

import json
import math
import multiprocessing
import subprocess
import sys
from concurrent.futures import ProcessPoolExecutor

import numpy as np
import pytest

from schemas import People, Person
from service import keys
from service.config import SimScene
from service.detect.detectors.detections import Detections
from service.detect.detectors.late_fusion import merge
from service.detect.detectors.onnx import OnnxDetector
from service.detect.measurement.boxes import iou_matrix, nms, sample_median
from service.detect.measurement.measure import Measurement
from service.detect.tracking.history import PeopleHistory, parse_window
from service.detect.tracking.tracker import Tracker
from service.evaluate.scoring import Score
from service.evaluate.sim_run import SimChain, detect_step, score_scene
from service.runtime import Emit
from tests.conftest import MODEL, ROOT, requires_model

LLVIP = ROOT.parent / "shared" / "data" / "llvip_visible_thermal" / "annotated_pairs"


def run_scene(scenario: str, frames: int, seed: int | None = None, score: Score | None = None, **overrides) -> Score:
    scene = SimScene(scenario=scenario) if seed is None else SimScene(scenario=scenario, seed=seed)
    return score_scene(scene, frames, score, **overrides)


def _default_scene(seed: int) -> Score:
    return run_scene("default", 600, seed=seed)


@pytest.fixture(scope="module")
def default_scene() -> Score:
    """Two seeded scenes of four walkers who cross, pass behind one another and pause, 20 s each
    (as `make eval`'s people_sim), side by side (independent scenes; CI has two cores). Seeds 1, 2
    pooled: P / R 0.982 / 0.987, heading 0.061 rad, speed RMS 0.089 m/s, 0.80 switches per 100
    track-s; seeds 3, 4: 0.976 / 0.975, 0.064, 0.090, 0 (30 s scenes each alone: P 0.976-0.992,
    R 0.967-0.992, heading 0.061-0.069, speed 0.085-0.096)."""
    s = Score()
    with ProcessPoolExecutor(2, mp_context=multiprocessing.get_context("spawn")) as pool:
        for part in pool.map(_default_scene, (1, 2)):
            s.add(part)
    return s


def test_people_are_found_with_distance_and_temperature(default_scene) -> None:
    s = default_scene.summary()
    assert s["precision"] >= 0.95, s
    assert s["recall"] >= 0.95, s
    assert s["distance_median_err_m"] <= 0.05, s
    assert s["temperature_median_err_c"] <= 0.5, s


def test_speed_and_heading_follow_the_walkers(default_scene) -> None:
    s = default_scene.summary()
    assert s["heading_mean_err_rad"] <= 0.10, s
    # 0.091 with the torso's flow and its speed filter (the default), about 0.135 without them
    assert s["speed_rms_err_mps"] <= 0.12, s


def test_ids_stay_stable_when_people_cross(default_scene) -> None:
    s = default_scene.summary()
    assert s["track_seconds"] > 100  # two scenes of four walkers: about 60 track-seconds each
    assert s["id_switches_per_100_track_s"] <= 1.0, s


def test_dark_scene_is_seen_through_thermal() -> None:
    s = run_scene("dark", 150)
    assert s.recall >= 0.85 and s.precision >= 0.95, s.summary()


def test_glass_scene_is_seen_through_rgb_and_flagged() -> None:
    """People behind a pane of glass (clear to light, opaque to far infrared) are found in RGB, and
    their records say the thermal camera did not see them: not among the sources, no temperature."""
    chain = SimChain(SimScene(scenario="glass"), detect={"detector": "late"})  # thermal cannot see through glass; HOG on RGB can
    behind = seen = cold = 0
    sources: set[str] = set()
    for step in chain.frames(120):
        if step.t < 0.5:
            continue
        dets = step.people.people
        for g in step.truth.people:
            # in full view of the RGB-D camera, and hidden from the thermal camera by the glass
            if not (g.visible and g.visible_fraction > 0.8 and "rgbd" in g.boxes and "thermal" not in g.boxes):
                continue
            behind += 1
            ov = iou_matrix(np.array([g.boxes["rgbd"]]), np.array([d.bbox for d in dets]))[0] if dets else np.zeros(1)
            if ov.max() >= 0.3:
                seen += 1
                best = dets[int(np.argmax(ov))]
                sources |= set(best.sources)
                cold += best.temperature_c is None
    assert behind > 50
    assert seen / behind >= 0.9
    assert sources == {"rgbd0"}
    # a reading is kept for half a second: a person who just stepped behind the pane still has one
    assert cold / seen >= 0.85, (cold, seen, behind)


def test_radar_targets_are_attached_to_people() -> None:
    chain = SimChain(SimScene(), radar=True, detect={})
    with_radar = total = 0
    for step in chain.frames(90):
        for p in step.people.people:
            total += 1
            if p.radial_velocity_mps is not None:
                with_radar += 1
                assert "radar0" in p.sources
    assert total > 50 and with_radar / total > 0.3


def test_tracker_checks_its_arguments_and_guards_degenerate_boxes() -> None:
    with pytest.raises(ValueError, match="min_hits"):
        Tracker(min_hits=0)
    with pytest.raises(ValueError, match="low_score"):
        Tracker(low_score=0.9, high_score=0.5)
    assert iou_matrix(np.array([[0, 0, 0, 0]]), np.array([[0, 0, 0, 0]]))[0, 0] == 0.0
    assert np.isfinite(iou_matrix(np.array([[np.nan, 0, 1, 1]]), np.array([[0, 0, 1, 1]]))).all()
    t = Tracker(min_hits=2, timeout_s=0.5)
    m = lambda x: Measurement(box=np.array([100.0 + x * 10, 100, 50, 150]), score=0.9, sources=["t"],  # noqa: E731
                              distance_m=3.0, position_m=np.array([3.0, x, 1.0]))
    assert t.update([m(0.0)], 0) == []
    assert [tr.id for tr in t.update([m(0.03)], 33_000_000)] == [1]
    assert t.update([], 2_000_000_000) == []  # gone after the timeout


def test_nms_and_late_merge() -> None:
    boxes = np.array([[0, 0, 10, 10], [1, 1, 10, 10], [50, 50, 10, 10]], float)
    assert nms(boxes, np.array([0.9, 0.8, 0.7]), 0.5).tolist() == [0, 2]
    a = Detections(np.array([[0, 0, 10, 20.0]]), np.array([0.6]))
    b = Detections(np.array([[1, 0, 10, 20.0], [100, 0, 10, 20.0]]), np.array([0.5, 0.4]))
    out = merge(a, b, ("thermal", "rgb"))
    assert out[0][1] == pytest.approx(1 - 0.4 * 0.5) and out[0][2] == ["thermal", "rgb"]
    assert len(out) == 2 and out[1][2] == ["rgb"]
    assert sample_median(np.array([np.nan, 3.0, 1.0, 2.0])) == 2.0 and np.isnan(sample_median(np.array([np.nan])))


def test_history_window_and_latest() -> None:
    h = PeopleHistory(keep_s=10)
    for i in range(30):
        h.add(Emit(keys.PEOPLE, People(people=[Person(id=1, stamp_ns=i, bbox=(0, 0, 1, 1), confidence=1)]), i * 1_000_000_000))
    assert h.latest().stamp_ns == 29_000_000_000
    assert len(h.window(0, 10**20, 100)) == 11  # older than 10 s are gone
    since, until, limit = parse_window("since=-5s;limit=3", now_ns=29_000_000_000)
    assert since == 24_000_000_000 and limit == 3 and len(h.window(since, until, limit)) == 3
    with pytest.raises(ValueError):
        parse_window("limit=0")
    # a window answers at most 2000 messages, however many are held and asked for
    many = PeopleHistory(keep_s=1000)
    for i in range(2500):
        many.add(Emit(keys.PEOPLE, People(people=[]), i * 10_000_000))
    since, until, limit = parse_window("limit=99999999", now_ns=10**12)
    got = many.window(since, until, limit)
    assert limit == 2000 and len(got) == 2000 and got[-1].stamp_ns == 2499 * 10_000_000


@requires_model()
def test_yolox_decoding_finds_people_in_coco_photos() -> None:
    import cv2

    det = OnnxDetector(MODEL)
    assert det.layout == "yolox"
    img = cv2.imread(str(next((ROOT.parent / "shared" / "data" / "coco_person_subset" / "images").glob("*.jpg"))))
    d = det.detect(img)
    assert len(d) >= 1 and d.scores.max() > 0.5
    assert (d.boxes[:, 2] > 0).all() and (d.boxes[:, 0] + d.boxes[:, 2] <= img.shape[1] + 1).all()


@requires_model()
def test_detect_command_prints_people_json() -> None:
    vis = sorted((LLVIP / "visible").glob("*.jpg"))[0]
    ir = LLVIP / "infrared" / vis.name
    r = subprocess.run([sys.executable, "-m", "service.cli", "detect", "--visible", str(vis), "--thermal", str(ir),
                        "--input", "late", "--model", str(MODEL), "--json"],
                       cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    people = json.loads(r.stdout)["people"]
    assert people and all(len(p["bbox"]) == 4 and 0 < p["confidence"] <= 1 for p in people)


@requires_model()
def test_eval_reports_each_input_form_and_late_fusion_beats_either_alone() -> None:
    r = subprocess.run([sys.executable, "-m", "service.cli", "eval", str(LLVIP), "--model", str(MODEL), "--json",
                        "--inputs", "rgb", "thermal", "fused:gray:0.3", "late"],
                       cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    rows = {x["input"]: x for x in map(json.loads, r.stdout.splitlines())}
    assert set(rows) == {"rgb", "thermal", "fused:gray:0.3", "late"}
    assert rows["late"]["f1"] > max(rows["rgb"]["f1"], rows["thermal"]["f1"])
    assert rows["late"]["f1"] >= 0.80


def test_without_depth_the_laser_gives_distance_and_position() -> None:
    from drivers.sim.frames import LASER_ANGLES, laser_scan
    from schemas import LaserScan

    chain = SimChain(SimScene())
    pipe = detect_step(laser=True, min_hits=1).pipeline
    errs = []
    for k in range(30, 60, 3):
        step = chain.frame(k)  # the chain runs on to capture k
        f = step.fused.model_copy(update={"depth_m": np.full_like(step.fused.depth_m, np.nan)})
        scan = LaserScan(angle_min_rad=float(LASER_ANGLES[0]), angle_increment_rad=float(LASER_ANGLES[1] - LASER_ANGLES[0]),
                         range_min_m=0.05, range_max_m=10, ranges_m=laser_scan(chain.scene, step.t, np.random.default_rng(k)))
        people = pipe.people(f, step.stamp_ns, laser=scan)
        for p in people.people:
            gts = [g for g in step.truth.people if g.visible_fraction > 0.9 and "rgbd" in g.boxes]
            if not gts:
                continue
            ov = iou_matrix(np.array([p.bbox]), np.array([g.boxes["rgbd"] for g in gts]))[0]
            if ov.max() >= 0.3 and "laser0" in p.sources:
                g = gts[int(np.argmax(ov))]
                errs.append(abs(p.distance_m - g.distance_m))
                assert "depth" not in p.degraded
    assert len(errs) >= 5
    assert np.median(errs) <= 0.25  # legs at knee height vs the torso surface: a few tens of cm


@requires_model()
def test_an_execution_provider_this_onnxruntime_lacks_falls_back_to_cpu_and_says_so() -> None:
    from service.config import FusewatchConfig
    from tests.helpers.steps import node

    cfg = FusewatchConfig.model_validate({"workers": {"detect": {
        "detector": "onnx", "model": str(MODEL), "providers": ["TensorrtExecutionProvider", "CUDAExecutionProvider",
                                                                "CPUExecutionProvider"]}}})
    detect = node("detect", cfg)
    health = detect.health()
    assert health.info["provider"] == "CPUExecutionProvider"
    assert "TensorrtExecutionProvider" in str(health.info["provider_note"]) and "provider-fallback" in health.degraded


def test_cross_validation_scores_a_choice_on_images_it_was_not_made_on() -> None:
    """Two input forms: 'good' finds everyone on even images only, 'odd' on odd images only. Any
    choice made on some folds is wrong on about half the others: the cross-validated F1 is far
    below the in-sample best, which a choice per image would reach."""
    from service.evaluate.dataset import cross_validate

    truth = [np.array([[10.0, 10.0, 20.0, 40.0]]) for _ in range(10)]
    hit = Detections(np.array([[10.0, 10.0, 20.0, 40.0]]), np.array([0.9]))
    miss = Detections.empty()
    dets = {"even": [hit if i % 2 == 0 else miss for i in range(10)],
            "all": [hit for _ in range(10)]}
    cv = cross_validate(dets, truth, folds=5)
    assert cv.f1 == pytest.approx(1.0) and all(p[0] == "all" for p in cv.picks)  # the right choice holds out too
    dets = {"even": dets["even"], "odd": [miss if i % 2 == 0 else hit for i in range(10)]}
    cv = cross_validate(dets, truth, folds=2, blocks=False)  # interleaved: fold 0 the even images, fold 1 the odd
    assert cv.in_sample[2] == pytest.approx(2 / 3)  # either form: precision 1, recall 1/2
    assert cv.f1 == pytest.approx(0.0)  # chosen on the even images, "even" misses every odd one, and back


def test_folds_by_blocks_are_runs_of_consecutive_frames_with_their_neighbours_kept_out_of_training() -> None:
    """LLVIP's 33 annotated pairs are consecutive video frames: a fold is a run of them, each frame
    tested once, and no frame within two of a test block trains the choice scored on it."""
    from service.evaluate.dataset import fold_split

    tested = []
    for k in range(5):
        train, test = fold_split(33, 5, k)
        assert np.array_equal(test, np.arange(test[0], test[-1] + 1))  # one run
        assert not set(train) & set(range(test[0] - 2, test[-1] + 3))  # the gap either side
        assert len(train) + len(test) + sum(1 for i in (test[0] - 2, test[0] - 1, test[-1] + 1, test[-1] + 2)
                                            if 0 <= i < 33) == 33
        tested += list(test)
    assert tested == list(range(33))
    train, test = fold_split(33, 5, 0, blocks=False)
    assert list(test) == list(range(0, 33, 5)) and 1 in train  # interleaved: a test frame's neighbour trains


def test_a_box_the_laser_misses_is_placed_from_the_image_where_its_feet_meet_the_floor() -> None:
    """A camera 1 m up, level: a person 4 m ahead and 1 m to the left stands where the ray through
    their box's bottom meets the floor; a box cut at the bottom is placed by its top at a head's
    height; one cut at both ends is not placed (nothing in the image says how far)."""
    from schemas.messages import Intrinsics
    from service.detect.measurement.camera import CameraPose
    from service.detect.measurement.measure import PERSON_HEIGHT_M, ground_measure

    k = Intrinsics(fx=525.0, fy=525.0, cx=320.0, cy=240.0)
    camera = CameraPose(height_m=1.0)
    # the person's feet at (4, 1) on the floor: optical x = -1 / 4, y = 1 / 4 (1 m below the camera)
    u, foot_v, head_v = 320.0 - 525.0 * 1.0 / 4.0, 240.0 + 525.0 * 1.0 / 4.0, 240.0 - 525.0 * (PERSON_HEIGHT_M - 1.0) / 4.0
    whole = Measurement(box=np.array([u - 30, head_v, 60.0, foot_v - head_v]), score=0.9, sources=["rgbd0"])
    assert ground_measure(whole, k, camera, 480)
    assert whole.distance_m == pytest.approx(math.hypot(4.0, 1.0), rel=0.01)
    assert whole.position_m is not None and whole.position_m[:2] == pytest.approx([4.0, 1.0], abs=0.05)
    assert whole.position_sigma_m is not None and whole.position_sigma_m >= 0.5  # trusted less than a laser
    cut = Measurement(box=np.array([u - 30, head_v, 60.0, 480.0 - head_v]), score=0.9, sources=["rgbd0"])
    assert ground_measure(cut, k, camera, 480) and cut.distance_m == pytest.approx(math.hypot(4.0, 1.0), rel=0.01)
    both = Measurement(box=np.array([u - 30, 0.0, 60.0, 480.0]), score=0.9, sources=["rgbd0"])
    assert not ground_measure(both, k, camera, 480) and both.position_m is None


def test_the_laser_ranges_a_whole_person_by_the_thing_at_their_boxs_range_not_the_legs_in_front() -> None:
    """Someone nearer stands across the middle of a far person's box: the box's height says the
    person is about 4 m away, so the points at 4 m are theirs; a box cut by the image's edge
    (a near person, height unknown) takes the nearest thing."""
    from schemas.messages import Intrinsics
    from service.detect.measurement.camera import CameraPose
    from service.detect.measurement.measure import TORSO_AHEAD_OF_LEGS_M, laser_in_image, laser_measure

    k = Intrinsics(fx=525.0, fy=525.0, cx=320.0, cy=240.0)
    step = math.radians(0.5)
    angles = -math.pi / 2 + step * np.arange(361)
    ranges = np.full(361, np.inf)
    ranges[np.abs(angles) < math.radians(3.0)] = 4.0  # the far person's legs, straight ahead
    ranges[np.abs(angles - math.radians(0.5)) < math.radians(1.2)] = 1.5  # someone nearer, in front of them
    h = 525.0 * 1.72 / 4.0

    def ranged(box: tuple[float, float, float, float]) -> float | None:
        m = Measurement(box=np.array(box), score=0.9, sources=["rgbd0"])
        camera = CameraPose(height_m=1.0)
        scan = laser_in_image(ranges, -math.pi / 2, step, CameraPose(height_m=0.3), camera, k)
        ok = laser_measure(m, scan, k, camera, 480)
        return m.distance_m if ok else None

    assert ranged((287.0, 120.0, 66.0, h)) == pytest.approx(4.0 - TORSO_AHEAD_OF_LEGS_M, abs=0.02)
    assert ranged((287.0, 0.0, 66.0, 400.0)) == pytest.approx(1.5 - TORSO_AHEAD_OF_LEGS_M, abs=0.02)
    assert ranged((287.0, 120.0, 66.0, 525.0 * 1.72 / 8.0)) is None  # a person at 8 m: the laser has nothing there
    # a box the detector is unsure of needs the laser to agree: cut by the image's edge and 400 px
    # tall, its person is at most 525 * 1.72 / 400 * 1.35 = 3.0 m away, so legs at 4 m are not theirs
    ranges[np.abs(angles - math.radians(0.5)) < math.radians(1.2)] = 4.0  # nobody nearer now

    def unsure(box: tuple[float, float, float, float]) -> float | None:
        m = Measurement(box=np.array(box), score=0.1, sources=["rgbd0"])
        camera = CameraPose(height_m=1.0)
        scan = laser_in_image(ranges, -math.pi / 2, step, CameraPose(height_m=0.3), camera, k)
        return m.distance_m if laser_measure(m, scan, k, camera, 480, strict=True) else None

    assert ranged((287.0, 0.0, 66.0, 400.0)) == pytest.approx(4.0 - TORSO_AHEAD_OF_LEGS_M, abs=0.02)  # sure: nearest
    assert unsure((287.0, 0.0, 66.0, 400.0)) is None
    assert unsure((287.0, 0.0, 66.0, 250.0)) == pytest.approx(4.0 - TORSO_AHEAD_OF_LEGS_M, abs=0.02)  # at most 4.9 m
    assert unsure((287.0, 120.0, 66.0, h)) == pytest.approx(4.0 - TORSO_AHEAD_OF_LEGS_M, abs=0.02)  # whole, at its range


def test_flip_tta_fuses_the_two_views_boxes_and_halves_what_only_one_saw() -> None:
    from service.detect.detectors.tta import FlipAveraged, fuse_boxes

    class OneSided:
        """Sees a person at x 100-150 in both views, and a ghost only in the unmirrored one."""

        def detect(self, image: np.ndarray) -> Detections:
            w = image.shape[1]
            person = [100.0, 50.0, 50.0, 120.0] if image[0, 0] == 0 else [w - 150.0 + 4.0, 50.0, 50.0, 120.0]
            if image[0, 0] == 0:
                return Detections(np.array([person, [400.0, 10.0, 30.0, 60.0]]), np.array([0.8, 0.6]))
            return Detections(np.array([person]), np.array([0.4]))

    image = np.zeros((240, 640), np.uint8)
    image[0, -1] = 1  # the mirror image starts with a 1: the fake detector knows which view it sees
    d = FlipAveraged(OneSided()).detect(image)
    order = np.argsort(-d.scores)
    assert d.scores[order] == pytest.approx([0.6, 0.3])  # both views: the mean; one view: half
    # the fused box: the score-weighted mean of 100 and the mirror's 96, back in the image's columns
    assert d.boxes[order[0]][0] == pytest.approx((0.8 * 100 + 0.4 * 96) / 1.2)
    assert fuse_boxes([Detections.empty(), Detections.empty()]).scores.shape == (0,)
