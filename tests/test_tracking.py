"""The tracker's and the detector's handling of people who hide, cross and touch.

Each test builds the situation that once cost an identity or a person on the simulated scene.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from schemas.messages import Intrinsics
from service.config import SimScene
from service.detect.detectors.thermal import ThermalDetector
from service.detect.measurement.boxes import iou_matrix, quantiles
from service.detect.measurement.camera import CameraPose
from service.detect.measurement.measure import Measurement, VelocityReading
from service.detect.measurement.split import split_by_tracks
from service.detect.tracking.kalman import MAX_SPEED_MPS, GroundKalman
from service.detect.tracking.tracker import LOST_AFTER_S, Tracker
from service.evaluate.sim_run import SimChain, detect_step

FRAME_NS = 33_333_333
RIGS = Path(__file__).resolve().parents[1] / "deploy" / "rigs"
K = Intrinsics(fx=525.0, fy=525.0, cx=320.0, cy=240.0)


def _det(x: float, y: float, box_x: float = 100.0) -> Measurement:
    return Measurement(box=np.array([box_x, 100.0, 60.0, 180.0]), score=0.9, sources=["t"], distance_m=float(np.hypot(x, y)),
                       position_m=np.array([x, y, 1.0]))


def test_a_track_that_lost_its_person_does_not_take_a_detection_from_one_that_knows() -> None:
    t = Tracker(min_hits=2, timeout_s=4.0, jerk_sigma=12.0)
    stamp = 0
    for _ in range(10):  # A at y = 0, B at y = 1.2, both seen
        t.update([_det(3.0, 0.0, 100), _det(3.0, 1.2, 300)], stamp)
        stamp += FRAME_NS
    a, b = sorted(t.tracks, key=lambda tr: tr.kf.position[1])
    for _ in range(60):  # A hidden for 2 s: its filter grows uncertain
        t.update([_det(3.0, 1.2, 300)], stamp)
        stamp += FRAME_NS
    # B steps 20 cm aside: far in B's tight gate terms, close in A's wide ones
    t.update([_det(3.0, 1.0, 300)], stamp)
    assert b.time_since_update_s == 0.0 and a.time_since_update_s > 1.9
    assert np.hypot(*(b.kf.position - [3.0, 1.0])) < 0.15


def test_a_hidden_person_comes_back_to_their_own_track_not_a_new_one() -> None:
    t = Tracker(min_hits=2, timeout_s=4.0, jerk_sigma=12.0)
    stamp = 0
    for i in range(20):
        t.update([_det(4.0, -1.0 + 0.04 * i)], stamp)  # walking left at 1.2 m/s
        stamp += FRAME_NS
    (first,) = t.tracks
    for _ in range(45):  # 1.5 s behind someone
        t.update([], stamp)
        stamp += FRAME_NS
    # the filter did not run away while coasting
    assert np.hypot(*first.kf.velocity) <= MAX_SPEED_MPS
    t.update([_det(4.0, 0.9)], stamp)  # where a walker would be
    assert [tr.id for tr in t.tracks] == [first.id] and first.time_since_update_s == 0.0


def _noisy(rng: np.random.Generator, x: float, y: float) -> Measurement:
    return _det(x + rng.normal(0, 0.1), y + rng.normal(0, 0.1))


def test_a_person_lost_while_standing_is_held_where_they_stood_and_comes_back_to_the_same_track() -> None:
    """A Doppler radar loses people who stand still (TI's gtrack recording: one for 3 s)."""
    rng = np.random.default_rng(0)
    t = Tracker(min_hits=3, timeout_s=1.0, jerk_sigma=12.0, still_timeout_s=10.0)
    stamp = 0
    for i in range(30):  # walks 1 m/s, slows and stands, seen all the while (noisy, as a radar)
        t.update([_noisy(rng, 3.0 + min(i, 15) * 0.033 * (1 - i / 30), 0.5)], stamp)
        stamp += FRAME_NS
    for _ in range(30):
        t.update([_noisy(rng, 3.25, 0.5)], stamp)
        stamp += FRAME_NS
    (track,) = t.tracks
    for _ in range(150):  # 5 s with no points: longer than timeout_s, shorter than still_timeout_s
        t.update([], stamp)
        stamp += FRAME_NS
    assert t.tracks == [track] and track.still
    assert np.hypot(*(track.kf.position - [3.25, 0.5])) < 0.15 and np.hypot(*track.kf.velocity) == 0.0
    t.update([_det(3.4, 0.6)], stamp)  # walks off
    assert t.tracks == [track] and not track.still and track.time_since_update_s == 0.0


def test_a_person_lost_while_walking_is_not_held() -> None:
    t = Tracker(min_hits=3, timeout_s=1.0, jerk_sigma=12.0, still_timeout_s=10.0)
    stamp = 0
    for i in range(60):
        t.update([_det(3.0, -1.0 + 0.04 * i)], stamp)  # 1.2 m/s
        stamp += FRAME_NS
    for _ in range(40):
        t.update([], stamp)
        stamp += FRAME_NS
    assert t.tracks == []  # gone after timeout_s, as without still_timeout_s


@pytest.mark.parametrize("says_standing", [True, False])
def test_someone_seen_setting_off_is_not_held_where_they_stood(says_standing: bool) -> None:
    """Seen standing in the still part of the echo, then by a few moving targets as they set off,
    then lost: they walked off (the simulated scene's held people no one stood at), so they are
    not held, though the window still calls them standing. From a radar that never says who
    stands (TI's on-chip points), the same readings cannot tell, and they are held as before."""
    rng = np.random.default_rng(4)
    t = Tracker(min_hits=3, timeout_s=1.0, jerk_sigma=12.0, radial_sigma=0.3, still_timeout_s=10.0,
                speed_accel_sigma=3.0, speed_radial_sigma=0.15)
    stamp = 0
    for _ in range(60):  # 2 s standing 3 m out
        m = _noisy(rng, 3.0, 0.0)
        m.position_sigma_m, m.radar_velocity_mps = 0.25, 0.0
        m.standing_sigma_mps = 0.5 if says_standing else None
        t.update([m], stamp)
        stamp += FRAME_NS
    (track,) = t.tracks
    for i in range(1, 5):  # sets off across the beam: moving targets, then none
        m = _det(3.0, i * 0.03)
        m.position_sigma_m, m.radar_sigma_m, m.radar_velocity_mps = 0.25, (0.08, 0.12), 0.01 * i
        t.update([m], stamp)
        stamp += FRAME_NS
    for _ in range(45):  # 1.5 s unseen: longer than timeout_s
        t.update([], stamp)
        stamp += FRAME_NS
    if says_standing:
        assert t.tracks == [] and not track.still
    else:
        assert t.tracks == [track] and track.still


def test_coasting_acceleration_fades() -> None:
    kf = GroundKalman(np.zeros(2), 0.05, jerk_sigma=12.0)
    kf.x[4:6] = [1.5, 0.0]  # speeding up when last seen
    for _ in range(90):
        kf.predict(1 / 30)
    assert abs(kf.x[4]) < 0.1  # after 3 s the person is no longer accelerating
    assert np.hypot(*kf.velocity) <= MAX_SPEED_MPS


def test_a_doppler_reading_sets_the_velocity_along_the_line_of_sight_only() -> None:
    kf = GroundKalman(np.array([3.0, 0.0]), 0.2)  # straight ahead of the radar, velocity unknown
    for _ in range(10):
        kf.update_radial(np.array([1.0, 0.0]), -1.2, 0.3)  # walking towards the radar at 1.2 m/s
    assert kf.velocity[0] == pytest.approx(-1.2, abs=0.05)
    assert abs(kf.velocity[1]) < 1e-9 and np.allclose(kf.position, [3.0, 0.0])  # across the beam: unknown
    assert kf.P[2, 2] < 0.02 < kf.P[3, 3]


def test_a_warm_region_holding_two_tracked_people_is_cut_between_them() -> None:
    pose = CameraPose(height_m=1.0)
    depth = np.full((480, 640), 8.0, np.float32)  # a wall
    depth[100:400, 250:330] = 3.0  # person A, in front
    depth[100:400, 300:380] = np.where(depth[100:400, 300:380] == 3.0, 3.0, 3.3)  # B, half behind A
    region = np.flatnonzero((depth < 4).ravel())  # the warm region: both people
    xa = ((250 + 330) / 2 - K.cx) / K.fx * 3.0
    xb = ((330 + 380) / 2 - K.cx) / K.fx * 3.3
    people = np.array([[3.1, -xa], [3.4, -xb], [6.0, 3.0]])  # base frame: y is left
    parts = split_by_tracks(region, depth, K, pose, people, min_pixels=200)
    assert len(parts) == 2
    cols = [np.divmod(p, 640)[1] for p in parts]
    assert np.median(cols[0]) < 300 < np.median(cols[1])
    # one person predicted there: the region stays whole
    assert len(split_by_tracks(region, depth, K, pose, people[[0, 2]], min_pixels=200)) == 1


def test_a_small_far_person_beside_a_near_one_is_found() -> None:
    # seed 1 at 4.7 s: a walker at 5.4 m stands just beside one at 2.1 m in the thermal image
    chain = SimChain(SimScene(seed=1))
    step = chain.frame(141)
    far = next(g for g in step.truth.people if g.distance_m > 5.0 and g.visible_fraction > 0.9)
    f = step.fused
    det, _, _ = ThermalDetector().detect(f.thermal_c, f.depth_m, f.intrinsics, pose=detect_step().pipeline.pose)
    assert iou_matrix(np.array([far.boxes["rgbd"]]), det.boxes).max() >= 0.5


def test_quantiles_match_numpy_nearest_rank() -> None:
    v = np.random.default_rng(0).normal(size=1001)
    assert np.allclose(quantiles(v, (0.02, 0.5, 0.98)), np.percentile(v, (2, 50, 98), method="nearest"))



def test_a_missed_person_is_published_unless_someone_nearer_covers_them() -> None:
    from service.detect.tracking.records import published
    from service.detect.tracking.tracker import Track

    def track(tid: int, x: float, box_x: float, since: float) -> Track:
        m = _det(x, 0.0, box_x)
        kf = GroundKalman(m.ground_xy, 0.05)
        return Track(id=tid, kf=kf, box=m.box, first_ns=0, last_ns=0, last=m, confirmed=True, time_since_update_s=since)

    front = track(1, 2.0, 100, 0.0)
    behind = track(2, 4.0, 105, 0.1)  # missed for a moment, its box inside the nearer person's
    beside = track(3, 4.0, 130, 0.1)  # missed, but half of its box is clear
    gone = track(4, 4.0, 400, 0.5)  # missed too long
    assert [t.id for t in published([front, behind, beside, gone])] == [1, 3]


def test_a_range_and_bearing_reading_is_trusted_across_more_than_along() -> None:
    """A laser's range to swinging legs (0.35 m) on the box's bearing (0.05 m across): the filter
    (prior 0.5 m) moves most of the way across the bearing and part of the way along it."""
    kf = GroundKalman(np.zeros(2), 0.5)
    kf.update(np.array([1.0, 1.0]), 0.35, axis=np.array([1.0, 0.0]), across_sigma=0.05)
    assert kf.position[0] == pytest.approx(0.25 / (0.25 + 0.35**2), abs=1e-6)  # along: the usual gain
    assert kf.position[1] == pytest.approx(0.25 / (0.25 + 0.05**2), abs=1e-6)  # across: nearly all the way
    plain = GroundKalman(np.zeros(2), 0.5)
    plain.update(np.array([1.0, 1.0]), 0.35)
    assert plain.position[0] == pytest.approx(plain.position[1])  # no axis: the same every way


def test_a_laser_reading_seen_again_gives_only_its_new_bearing() -> None:
    """A 10 Hz scan under a 30 Hz camera: the frames after the scan carry its old range on the
    box's new bearing. The filter takes that bearing (the person moved across it) but not the
    old range again."""
    t = Tracker(min_hits=1, jerk_sigma=6.0)

    def seen(y: float, reading: int, stamp: int, x: float = 3.0) -> None:
        m = _det(x, y)
        m.position_sigma_m, m.position_axis, m.across_sigma_m = 0.35, np.array([x, y]) / np.hypot(x, y), 0.08
        m.position_reading = reading
        t.update([m], stamp)

    for i in range(30):  # standing at (3, 0), one reading a frame
        seen(0.0, i, i * FRAME_NS)
    (track,) = t.tracks
    before = track.kf.position.copy()
    seen(0.3, 29, 30 * FRAME_NS, x=3.5)  # the same reading: its range (3.5 m) is old, its bearing new
    after = track.kf.position
    # towards the new bearing (0.086 rad off) by as much as a fresh reading across would move it ...
    assert np.arctan2(after[1], after[0]) > np.arctan2(before[1], before[0]) + 0.015
    # ... while the old range (0.5 m further) counts for little
    assert np.hypot(*after) - np.hypot(*before) < 0.05


def test_a_track_born_where_a_person_is_held_is_that_person() -> None:
    """Radar alone: a person standing still is held where they stood; a track born on them as they
    move again (which the held one would take turns with) is merged into it, the older id kept.
    One further off is someone else."""
    from service.detect.tracking.tracker import SAME_AS_HELD_M, Track

    def radar(x: float, y: float) -> Measurement:
        m = _det(x, y)
        m.position_sigma_m = 0.25
        return m

    for gap, merged in ((SAME_AS_HELD_M - 0.1, True), (SAME_AS_HELD_M + 0.3, False)):
        t = Tracker(min_hits=1, timeout_s=3.0, still_timeout_s=10.0, jerk_sigma=12.0)
        stamp = 0
        for _ in range(40):  # standing at (3, 0) for 1.3 s
            t.update([radar(3.0, 0.0)], stamp)
            stamp += FRAME_NS
        for _ in range(10):  # out of the point cloud: held
            t.update([], stamp)
            stamp += FRAME_NS
        (held,) = t.tracks
        assert held.still
        newer = radar(3.0, gap)
        t.tracks.append(Track(id=99, kf=GroundKalman(newer.ground_xy, 0.25, jerk_sigma=12.0), box=newer.box,
                              first_ns=stamp, last_ns=stamp, confirmed=True, last=newer))
        t.update([radar(3.0, gap)], stamp)  # the newer track sees them this frame
        ids = sorted(tr.id for tr in t.tracks)
        if merged:
            assert ids == [held.id]  # one person, under the older id, where they are seen now
            assert t.tracks[0].kf.position[1] == pytest.approx(gap, abs=0.05)
            assert not t.tracks[0].still
        else:
            assert ids == [held.id, 99] and held.still


def test_speed_from_a_steadier_filter_is_nearer_the_truth_with_coarse_places() -> None:
    """With ``speed_accel_sigma`` the published velocity comes from a constant-velocity filter on
    the same readings: from places as coarse as a small radar's (0.2 m) it is steadier than the
    tracking filter's, and the tracking (the filter the gates use) is the same."""
    errors, places = {}, {}
    for speed_sigma in (None, 2.5):
        rng = np.random.default_rng(4)
        t = Tracker(min_hits=1, timeout_s=1.0, jerk_sigma=12.0, speed_accel_sigma=speed_sigma)
        stamp, sq = 0, []
        for i in range(150):  # walking 1 m/s across for 5 s, each place 0.15 m off
            m = _det(3.0 + rng.normal(0, 0.15), -2.5 + i / 30 + rng.normal(0, 0.15))
            m.position_sigma_m = 0.2
            (track,) = t.update([m], stamp)
            stamp += FRAME_NS
            if i >= 30:
                sq.append(float(np.sum((track.velocity - [0.0, 1.0]) ** 2)))
        assert (track.speed_kf is not None) == (speed_sigma is not None)
        errors[speed_sigma] = float(np.sqrt(np.mean(sq)))
        places[speed_sigma] = track.kf.position.copy()
    assert errors[2.5] < 0.7 * errors[None], errors
    assert places[2.5] == pytest.approx(places[None], abs=1e-12)  # the tracking filter is the same


def test_a_radar_target_of_someone_standing_steadies_their_published_speed() -> None:
    """Radar alone: noisy places of someone standing read as a little speed; a target found only
    in the still part of the echo (RadarTarget.still) says they are not walking."""
    speeds, places = {}, {}
    for still in (False, True):
        rng = np.random.default_rng(2)
        t = Tracker(min_hits=1, timeout_s=1.0, jerk_sigma=12.0, radial_sigma=0.3, speed_accel_sigma=2.5)
        tail = []
        for i in range(120):
            m = _det(3.0 + rng.normal(0, 0.12), 0.5 + rng.normal(0, 0.12))
            m.position_sigma_m, m.radar_velocity_mps = 0.25, 0.0
            m.standing_sigma_mps = 0.5 if still else None
            (track,) = t.update([m], i * FRAME_NS)
            if i >= 60:
                tail.append(float(np.hypot(*track.velocity)))
        speeds[still] = float(np.sqrt(np.mean(np.square(tail))))
        places[still] = track.kf.position.copy()
    assert speeds[True] < 0.5 * speeds[False], speeds
    assert places[True] == pytest.approx(places[False], abs=1e-12)  # the tracking filter is the same


def test_a_moving_radar_targets_finer_place_lets_the_speed_follow_someone_crossing_the_beam() -> None:
    """A moving target's range is good to centimetres and its bearing to a tenth of a metre at
    3 m (as measured against the simulator's truth): the speed filter that takes its place with
    that noise (``radar_sigma_m``), not the tracking filter's coarse 0.25 m every way, follows
    someone who walks across the line of sight, stops and walks back, nearer the truth; the
    tracking filter is the same."""
    errors, places = {}, {}
    for fine in (False, True):
        rng = np.random.default_rng(5)
        t = Tracker(min_hits=1, timeout_s=1.0, jerk_sigma=12.0, radial_sigma=0.3, speed_accel_sigma=3.0)
        sq, y = [], -1.0
        for i in range(180):  # 3 m out: 2 s at 1 m/s across the beam, 2 s standing, 2 s back
            v = 1.0 if i < 60 else 0.0 if i < 120 else -1.0
            y += v / 30
            xy = np.array([3.0 + rng.normal(0, 0.05), y + rng.normal(0, 0.12)])  # 0.05 m along, 0.12 across
            m = _det(*xy)
            m.position_sigma_m, m.radar_velocity_mps = 0.25, float(v * y / np.hypot(3.0, y))  # its Doppler
            m.radar_sigma_m = (0.08, 0.17) if fine else None
            (track,) = t.update([m], i * FRAME_NS)
            if i >= 15:
                sq.append(float(np.sum((track.velocity - [0.0, v]) ** 2)))
        errors[fine] = float(np.sqrt(np.mean(sq)))
        places[fine] = track.kf.position.copy()
    assert errors[True] < 0.95 * errors[False], errors  # 0.32 -> 0.30 m/s (0.89-0.96 of it with seeds 0-9)
    assert places[True] == pytest.approx(places[False], abs=1e-12)


def test_the_squared_innovation_weighs_each_way_by_its_own_noise() -> None:
    kf = GroundKalman(np.array([0.5, -0.2]), 0.3)
    xy, axis = np.array([1.1, 0.4]), np.array([0.6, 0.8])
    r = 0.1**2 * np.outer(axis, axis) + 0.4**2 * (np.eye(2) - np.outer(axis, axis))
    y = xy - kf.position
    assert kf.mahalanobis(xy, 0.1, axis, 0.4) == pytest.approx(float(y @ np.linalg.solve(kf.P[:2, :2] + r, y)))
    assert kf.mahalanobis(xy, 0.1) == pytest.approx(float(y @ y) / (0.3**2 + 0.1**2))


def test_a_doppler_reading_far_off_the_velocity_pulls_less_than_one_at_the_robust_limit() -> None:
    """An arm's or a leg's echo reads a velocity far from the body's: with ``robust_chi2`` its noise
    grows with its squared innovation beyond that limit (as the places' Huber test does), so it pulls
    the filter the right way, but less than a reading at the limit would; a reading within the
    limit is taken as it is."""
    u = np.array([0.6, 0.8])

    def shifted(reading: float, robust: float | None) -> float:
        kf = GroundKalman(np.array([3.0, 1.0]), 0.2)
        kf.x[2:] = [0.6, 0.8]  # 1 m/s along u
        kf.P[2:, 2:] = np.eye(2) * 0.05
        kf.update_radial(u, reading, 0.15, robust_chi2=robust)
        return float(kf.velocity @ u) - 1.0

    s = 0.05 + 0.15**2  # the innovation's variance
    limit = float(np.sqrt(4.0 * s))
    assert shifted(1.0 + 0.5 * limit, 4.0) == pytest.approx(shifted(1.0 + 0.5 * limit, None))
    far = shifted(1.0 + 5 * limit, 4.0)
    assert 0 < far < shifted(1.0 + limit, None)
    assert far < 0.2 * shifted(1.0 + 5 * limit, None)


def test_a_radar_only_person_is_published_where_the_steadier_filter_places_them() -> None:
    """A 2x2 radar's targets of someone standing scatter by tenths of a metre across the beam; the
    published place is the speed filter's, which averages that away (the raw target's was
    published before: people found 0.4-0.8 m off where they stood)."""
    from schemas import RadarTarget, RadarTargets
    from service.config import load_config
    from service.detect.pipeline import RadarPeople

    rng = np.random.default_rng(3)
    pipe = RadarPeople(load_config(RIGS / "radar-only.toml").workers.detect, "radar0")
    raw, published = [], []
    for i in range(150):
        xy = np.array([3.0, 0.5]) + rng.normal(0, 0.15, 2)
        target = RadarTarget(range_m=float(np.hypot(*xy)), radial_velocity_mps=0.0, azimuth_rad=0.0, elevation_rad=0.0,
                             xyz_m=(float(-xy[1]), float(xy[0]), 0.0), base_xyz_m=(float(xy[0]), float(xy[1]), 0.0),
                             snr_db=30.0, cells=6)
        people = pipe.people(RadarTargets(targets=[target]), i * 50_000_000).people
        if i >= 50:
            (person,) = people
            raw.append(np.hypot(*(xy - [3.0, 0.5])))
            published.append(np.hypot(*(np.array(person.position_m[:2]) - [3.0, 0.5])))  # type: ignore[index]
    assert np.sqrt(np.mean(np.square(published))) < 0.5 * np.sqrt(np.mean(np.square(raw)))


def test_a_faint_radar_targets_place_is_trusted_less_across_the_beam() -> None:
    """The azimuth's noise is set by the echo's strength (about twice as much each 10 dB fainter);
    the range's is not: a target at 20 dB is taken as coarser across the line of sight than one at
    40 dB at the same range, and alike along it, and a still-part target keeps the coarse noise."""
    from schemas import RadarTarget, RadarTargets
    from service.detect.measurement.radar_targets import radar_measurements

    def target(snr: float, still: bool = False) -> RadarTarget:
        return RadarTarget(range_m=3.0, radial_velocity_mps=0.8, azimuth_rad=0.0, elevation_rad=0.0, xyz_m=(0.0, 3.0, 0.0),
                           base_xyz_m=(3.0, 0.0, 0.0), snr_db=snr, cells=6, still=still)

    targets = RadarTargets(targets=[target(20.0), target(40.0), target(40.0, True)])
    faint, strong, still = radar_measurements(targets, "radar0", 0.5)
    assert faint.radar_sigma_m is not None and strong.radar_sigma_m is not None
    assert faint.radar_sigma_m[0] == strong.radar_sigma_m[0]
    assert faint.radar_sigma_m[1] > 3 * strong.radar_sigma_m[1]
    assert 0.05 < strong.radar_sigma_m[1] < 0.1 < 0.2 < faint.radar_sigma_m[1] < 0.5  # m, at 3 m
    assert still.radar_sigma_m is None
    # a sharper radar's noise model, carried by its targets, is the one taken
    sharp = target(20.0).model_copy(update={"azimuth_sigma_rad": 0.01})
    (m,) = radar_measurements(RadarTargets(targets=[sharp]), "radar0", 0.5)
    assert m.radar_sigma_m is not None and m.radar_sigma_m[1] == pytest.approx(0.02 + 3.0 * 0.01)


def test_a_person_held_where_they_stood_is_published_at_rest_then_with_no_speed() -> None:
    """Held where they stood, at rest; unseen past LOST_AFTER_S, they may have walked off across
    the beam (no Doppler), so their speed is not known, though their place is kept."""
    rng = np.random.default_rng(1)
    t = Tracker(min_hits=3, timeout_s=1.0, jerk_sigma=12.0, still_timeout_s=10.0, speed_accel_sigma=2.5)
    stamp = 0
    for _ in range(60):
        t.update([_noisy(rng, 3.0, 0.5)], stamp)
        stamp += FRAME_NS
    last_seen = stamp - FRAME_NS
    (track,) = t.tracks
    published = []
    for _ in range(30):
        t.update([], stamp)
        published.append((stamp - last_seen, track.still, track.velocity_at(stamp)))
        stamp += FRAME_NS
    assert t.tracks == [track]
    held = [v for dt, still, v in published if still and dt <= LOST_AFTER_S * 1e9]
    assert held and all(np.hypot(*v) == 0.0 for v in held)  # type: ignore[arg-type]
    assert all(v is None for dt, _, v in published if dt > LOST_AFTER_S * 1e9)
    assert track.still and np.hypot(*(track.speed_kf.position - [3.0, 0.5])) < 0.15  # type: ignore[union-attr]
    t.update([_noisy(rng, 3.0, 0.5)], stamp)  # seen again where they stood: a velocity again
    assert t.tracks == [track] and track.velocity_at(stamp) is not None


def test_someone_held_where_they_stood_who_walked_off_unseen_is_given_their_walking_speed() -> None:
    """Radar alone: someone who sets off across the beam has no Doppler, so they are lost and held
    where they stood; when a moving target finds them again 0.6 s and 0.6 m on, that distance is
    walked over those 0.6 s, not over one frame (which said 2-3 m/s of a 1 m/s walker)."""
    rng = np.random.default_rng(3)
    t = Tracker(min_hits=3, timeout_s=3.0, jerk_sigma=12.0, radial_sigma=0.3, still_timeout_s=10.0,
                speed_accel_sigma=3.0, speed_radial_sigma=0.15)
    stamp = 0
    for _ in range(60):  # 2 s standing 3 m out, seen in the still part of the echo
        m = _noisy(rng, 3.0, 0.0)
        m.position_sigma_m, m.radar_velocity_mps, m.standing_sigma_mps = 0.25, 0.0, 0.5
        t.update([m], stamp)
        stamp += FRAME_NS
    (track,) = t.tracks
    speeds = []
    for i in range(1, 46):  # walks off across the beam at 1 m/s: unseen for 0.6 s, then seen moving
        y = i / 30
        if i > 18:
            m = _det(3.0 + rng.normal(0, 0.05), y + rng.normal(0, 0.12))
            m.position_sigma_m, m.radar_sigma_m = 0.25, (0.08, 0.12)
            m.radar_velocity_mps = float(y / np.hypot(3.0, y))  # its Doppler
            t.update([m], stamp)
            speeds.append(float(np.hypot(*track.velocity)))  # type: ignore[arg-type]
        else:
            t.update([], stamp)
            assert i < 6 or track.still  # held where they stood
        stamp += FRAME_NS
    assert t.tracks == [track] and not track.still
    assert max(speeds) < 1.5, speeds  # 1.26 (2.8 before)
    assert float(np.sqrt(np.mean(np.square(np.subtract(speeds, 1.0))))) < 0.3, speeds


def test_a_person_seen_but_no_longer_placed_has_no_velocity_after_a_moment() -> None:
    """A box the laser cannot range (legs hidden behind someone nearer) keeps its track, but the
    filter's velocity is then of where the person was: it is not published after LOST_AFTER_S."""
    t = Tracker(min_hits=3, timeout_s=1.0, jerk_sigma=12.0)
    stamp = 0
    for i in range(30):  # walking at 1.2 m/s, placed every frame
        t.update([_det(3.0, -0.6 + 0.04 * i)], stamp)
        stamp += FRAME_NS
    (track,) = t.tracks
    assert np.hypot(*track.velocity_at(stamp - FRAME_NS)) > 0.9  # type: ignore[arg-type]
    unplaced = Measurement(box=track.box.copy(), score=0.9, sources=["t"])  # the box alone
    published = []
    for _ in range(15):
        t.update([unplaced], stamp)
        published.append(track.velocity_at(stamp))
        stamp += FRAME_NS
    assert track.time_since_update_s == 0.0 and t.tracks == [track]  # still seen, still tracked
    assert all(v is not None for v in published[:8]) and all(v is None for v in published[10:])
    t.update([_det(3.0, -0.6 + 0.04 * 45)], stamp)  # placed again, where they walked to: said again
    assert track.velocity_at(stamp) is not None


def test_a_box_bearing_is_the_ray_through_its_middle_column() -> None:
    from service.detect.measurement.measure import box_bearing

    k = Intrinsics(fx=500.0, fy=500.0, cx=320.0, cy=240.0)
    pose = CameraPose(height_m=1.0, pitch_rad=0.1, yaw_rad=0.3)
    ahead = box_bearing(np.array([300.0, 100.0, 40.0, 200.0]), k, pose)  # centred on cx
    assert ahead is not None and np.arctan2(ahead[1], ahead[0]) == pytest.approx(0.3, abs=1e-9)
    left = box_bearing(np.array([0.0, 100.0, 40.0, 200.0]), k, CameraPose(height_m=1.0))
    assert left is not None and np.arctan2(left[1], left[0]) == pytest.approx(np.arctan(300 / 500), abs=1e-9)


def test_a_reading_of_speed_across_the_line_of_sight_steadies_the_published_velocity() -> None:
    """A camera's torso flow (image_motion.py) says how fast a person crosses the line of sight:
    with it, the published velocity of someone placed as coarsely as by a laser on swinging legs
    (trusted to 0.35 m along the range, 0.08 m across) follows the truth far more closely; the tracking filter
    (gates, association, places) does not take it."""
    errors, places = {}, {}
    for with_flow in (False, True):
        rng, flow_rng = np.random.default_rng(5), np.random.default_rng(6)
        t = Tracker(min_hits=1, timeout_s=1.0, jerk_sigma=6.0, speed_accel_sigma=4.0)
        stamp, sq = 0, []
        for i in range(150):  # walking 1.2 m/s across the line of sight, 4 m off, for 5 s
            y = -3.0 + 1.2 * i / 30
            axis = np.array([4.0, y]) / np.hypot(4.0, y)
            across = np.array([-axis[1], axis[0]])
            xy = np.array([4.0, y]) + axis * rng.normal(0, 0.15) + across * rng.normal(0, 0.08)
            m = _det(*xy)
            m.position_sigma_m, m.position_axis, m.across_sigma_m = 0.35, axis, 0.08
            if with_flow:
                m.across_velocity = VelocityReading(across, float(across @ [0.0, 1.2]) + flow_rng.normal(0, 0.05), 0.1)
            (track,) = t.update([m], stamp)
            stamp += FRAME_NS
            if i >= 30:
                sq.append(float(across @ (track.velocity - [0.0, 1.2])) ** 2)
        errors[with_flow] = float(np.sqrt(np.mean(sq)))
        places[with_flow] = track.kf.position.copy()
    assert errors[True] < 0.5 * errors[False], errors  # across the line of sight
    assert places[True] == pytest.approx(places[False], abs=1e-12)


def test_a_reading_that_is_not_finite_is_not_taken_and_the_filter_goes_on() -> None:
    """A NaN flow (its spread NaN) once left a track's velocity NaN for good, and every frame that
    track was in failed to publish (found by a one-hour soak)."""
    from service.detect.tracking.kalman import GroundKalman

    k = GroundKalman(np.array([2.0, 1.0]), 0.1)
    k.update(np.array([2.1, 1.0]), 0.1)
    before = k.x.copy()
    k.update_radial(np.array([0.0, 1.0]), 0.5, float("nan"))
    k.update_radial(np.array([0.0, 1.0]), float("nan"), 0.2)
    k.update(np.array([float("nan"), 1.0]), 0.1)
    assert np.array_equal(k.x, before) and k.rejected == 3
    k.predict(0.1)
    k.update_radial(np.array([0.0, 1.0]), 0.5, 0.2)
    assert np.isfinite(k.x).all() and k.velocity[1] > 0  # and takes the next good one
