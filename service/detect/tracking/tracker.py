"""Multi-person tracker: Kalman per person on the ground, two-stage association as ByteTrack.

High-score detections are matched first (Hungarian, on the ground: negative log-likelihood
gated by chi-square and by how far a person can have walked since last seen, with box overlap
to break ties); then low-score detections may extend tracks that are still unmatched, but never
start one. A track that has lost its person matches either where its filter says they went or
where they were last seen (they may have stopped), and never on top of someone seen a moment
ago. A track is confirmed after ``min_hits`` hits and dies after ``timeout_s`` without one.

With ``speed_accel_sigma``, each track's published velocity comes from a second filter on the same
readings, a constant-velocity one with that white acceleration: the tracking filter follows
people quickly, to keep hold of them; from places as coarse as a 2x2 radar's or swinging legs',
its velocity is noisier than a steadier filter's. A reading that says its person stands (a radar
target of the echo's still part, both legs still between laser scans) tells that filter they are
at rest; a camera's reading of how fast they cross the line of sight (their torso's flow across the
image) gives it that part of the velocity directly.

With ``still_timeout_s`` (a Doppler radar, which does not see people who stand still), a track
whose person was standing when it lost them is held where they stood, at rest, that long; a
track that appears on the spot where such a person is held is them, and the two become one. Found
again by a moving reading, they walked off over the time since they stood, not in one frame. Where
the sensor tells standing from moving (a radar target of the still part), a track whose last reading
was of someone moving is not held: its person had set off.
"""

from __future__ import annotations

import itertools
from collections import deque
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import linear_sum_assignment

from service.detect.measurement.boxes import iou_matrix
from service.detect.measurement.measure import Measurement
from service.detect.tracking.kalman import GroundKalman, huber_scale

GATE_CHI2 = 13.8  # 99.9 % for 2 degrees of freedom
WALK_GATE_MPS = 2.5  # a person cannot be further from where last seen than this speed allows
WALK_GATE_MARGIN_M = 0.5
MAX_COST = 1e6
BIRTH_CLEARANCE_M = 0.6  # no track is born this close to a live one
LOST_AFTER_S = 0.3  # a track missed this long has lost its person (for now)
SEEN_WITHIN_S = 0.1  # a track updated this recently knows where its person is
ROBUST_CHI2 = 6.0  # beyond this squared innovation a measurement counts for less (95 % for 2 dof)
DOPPLER_ROBUST_CHI2 = 4.0  # ... and a Doppler reading, for the speed filter (95 % for 1 dof): a limb's echo
HIDDEN_DRIFT_MPS = 1.0  # how fast a hidden person's place becomes uncertain, if they stopped or turned
STILL_WINDOW_S = 2.0  # a track's measured positions kept this long, to tell standing from walking
STILL_MIN_SPAN_S = 1.0  # ... spanning at least this, or the track is too young to tell
STILL_MPS = 0.3  # slower than this over the window (or by the filter) when lost: standing
STILL_AFTER_S = 0.15  # missed this long, a standing person is taken to have left the point cloud
STILL_REACH_M = 1.0  # a person held where they stood comes back within this of it
# A track this near a person held where they stood is them (radar-only, held out: P 0.914 -> 0.936)
SAME_AS_HELD_M = 0.3
# A slow reading's range seen again on a new camera frame (a 10 Hz laser under a 30 Hz camera) is
# old news, but the box's bearing is new: the filter takes the bearing, with the range this loose
# (camera-laser speed RMS, held out: 0.316 -> 0.280 m/s)
OLD_RANGE_SIGMA_M = 0.7
UNIT_AXES = (np.array([1.0, 0.0]), np.array([0.0, 1.0]))


def position_sigma(distance_m: float | None) -> float:
    """Depth-derived position noise grows with distance."""
    return 0.04 + 0.015 * (distance_m or 3.0)


def measurement_sigma(m: Measurement) -> float:
    """The measurement's own position noise when it says (radar), else depth's."""
    return m.position_sigma_m if m.position_sigma_m is not None else position_sigma(m.distance_m)


@dataclass
class Track:
    id: int
    kf: GroundKalman | None
    box: np.ndarray
    first_ns: int
    last_ns: int
    hits: int = 1
    confirmed: bool = False
    last: Measurement | None = None
    image_velocity: np.ndarray = field(default_factory=lambda: np.zeros(2))
    time_since_update_s: float = 0.0
    recent: deque[tuple[int, np.ndarray]] = field(default_factory=deque)  # (stamp, ground xy) measured
    still: bool = False  # held where its person stood when lost (see Tracker's still_timeout_s)
    last_reading: int | None = None  # the slow reading its filter last took (Measurement.position_reading)
    placed_ns: int = 0  # when a reading last placed its person on the ground
    stood_ns: int = 0  # held: when its person stood where it holds them (see _hold)
    speed_kf: GroundKalman | None = None  # the filter its velocity is published from, if not kf's own
    said_standing: bool = False  # a reading has said its person stands: its sensor tells standing from moving

    @property
    def filters(self) -> list[GroundKalman]:
        """Every filter that takes the track's readings."""
        return [k for k in (self.kf, self.speed_kf) if k is not None]

    @property
    def velocity(self) -> np.ndarray | None:
        """The velocity of the track's person (m/s, ground), from the filter it is published from."""
        k = self.speed_kf or self.kf
        return k.velocity if k is not None else None

    def velocity_at(self, stamp_ns: int) -> np.ndarray | None:
        """The velocity to publish at ``stamp_ns``: none once no reading has placed the person on
        the ground for LOST_AFTER_S (a box the laser cannot range: the filter's velocity is then of
        where they were, and it went on saying 1.8 m/s of someone who had stopped). A person held
        where they stood is no exception: unseen that long, a Doppler radar cannot tell one who
        stands from one who set off across the beam (radar-only, seeds 1-30, 60-69 and 100-129: of
        220 such frames, 147 standing, 57 walking at 0.5 m/s or more), so their place is published
        and their speed is not known."""
        if stamp_ns - self.placed_ns > LOST_AFTER_S * 1e9:
            return None
        return self.velocity

    @property
    def box_centre(self) -> np.ndarray:
        return self.box[:2] + self.box[2:] / 2


def _last_xy(t: Track) -> np.ndarray:
    """Where the track's person was last measured on the ground (the filter's position if never)."""
    if t.last is not None and t.last.ground_xy is not None:
        return t.last.ground_xy
    return t.kf.position  # type: ignore[union-attr]


class Tracker:
    def __init__(self, min_hits: int = 3, timeout_s: float = 1.0, high_score: float = 0.5, low_score: float = 0.2,
                 accel_sigma: float = 2.5, jerk_sigma: float | None = None, radial_sigma: float | None = None,
                 radar_xy: tuple[float, float] = (0.0, 0.0), still_timeout_s: float | None = None,
                 speed_accel_sigma: float | None = None, speed_radial_sigma: float | None = None) -> None:
        if min_hits < 1:
            raise ValueError(f"min_hits must be >= 1, got {min_hits}")
        if timeout_s <= 0:
            raise ValueError(f"timeout_s must be > 0, got {timeout_s}")
        if not 0 <= low_score <= high_score <= 1:
            raise ValueError(f"need 0 <= low_score ({low_score}) <= high_score ({high_score}) <= 1")
        if still_timeout_s is not None and still_timeout_s <= 0:
            raise ValueError(f"still_timeout_s must be > 0, got {still_timeout_s}")
        if speed_accel_sigma is not None and speed_accel_sigma <= 0:
            raise ValueError(f"speed_accel_sigma must be > 0, got {speed_accel_sigma}")
        self.speed_accel_sigma = speed_accel_sigma
        self.min_hits, self.timeout_s, self.still_timeout_s = min_hits, timeout_s, still_timeout_s
        self.high, self.low, self.accel_sigma, self.jerk_sigma = high_score, low_score, accel_sigma, jerk_sigma
        self.radial_sigma, self.radar_xy = radial_sigma, np.asarray(radar_xy, float)
        # the speed filter's trust in a Doppler reading, with a Huber test (the tracking filter's if not given)
        self.speed_radial_sigma = speed_radial_sigma if speed_radial_sigma is not None else radial_sigma
        self.tracks: list[Track] = []
        self._ids = itertools.count(1)
        self._last_ns: int | None = None

    def update(self, dets: list[Measurement], stamp_ns: int) -> list[Track]:
        """Advance to ``stamp_ns`` and take this frame's detections; returns the confirmed, live tracks."""
        dt = 0.0 if self._last_ns is None else max(0.0, (stamp_ns - self._last_ns) / 1e9)
        self._last_ns = stamp_ns
        # a person held where they stood does not move until seen again
        GroundKalman.predict_all([t.kf for t in self.tracks if t.kf is not None and not t.still], dt)
        GroundKalman.predict_all([t.speed_kf for t in self.tracks if t.speed_kf is not None and not t.still], dt)
        for t in self.tracks:
            t.time_since_update_s += dt
        high = [d for d in dets if d.score >= self.high]
        low = [d for d in dets if self.low <= d.score < self.high]
        unmatched_tracks = list(range(len(self.tracks)))
        unmatched_high: list[int] = []
        for group, births in ((high, True), (low, False)):
            pairs, rest_t, rest_d = self._match(unmatched_tracks, group)
            for ti, di in pairs:
                self._apply(self.tracks[ti], group[di], stamp_ns, dt)
            unmatched_tracks = rest_t
            if births:
                unmatched_high = rest_d
        for di in unmatched_high:
            if not self._crowded(high[di]):
                self._birth(high[di], stamp_ns)
        if self.still_timeout_s is not None:
            for t in self.tracks:
                if not t.still and t.confirmed and t.time_since_update_s > STILL_AFTER_S and _standing(t) \
                        and not _set_off(t):
                    _hold(t)
            self._merge_held()
        self.tracks = [t for t in self.tracks if t.time_since_update_s <= self._timeout(t)]
        return [t for t in self.tracks if t.confirmed]

    def _merge_held(self) -> None:
        """A person held where they stood and another confirmed track at that place (a new track
        born on them as they moved again, which the held one then takes turns with) are one
        person: the older track stays, with the filter of whichever saw them last."""
        gone: set[int] = set()
        live = [t for t in self.tracks if t.confirmed and t.kf is not None]
        for held in (t for t in live if t.still):
            for other in live:
                if other is held or other.id in gone or held.id in gone:
                    continue
                if float(np.hypot(*(held.kf.position - other.kf.position))) >= SAME_AS_HELD_M:  # type: ignore[union-attr]
                    continue
                old, new = (held, other) if held.first_ns <= other.first_ns else (other, held)
                if new.time_since_update_s < old.time_since_update_s:
                    old.kf, old.speed_kf, old.last, old.last_ns = new.kf, new.speed_kf, new.last, new.last_ns
                    old.recent = new.recent
                    old.last_reading, old.placed_ns, old.stood_ns = new.last_reading, new.placed_ns, new.stood_ns
                    old.time_since_update_s, old.still = new.time_since_update_s, new.still
                old.said_standing = old.said_standing or new.said_standing
                gone.add(new.id)
        if gone:
            self.tracks = [t for t in self.tracks if t.id not in gone]

    def _timeout(self, t: Track) -> float:
        return self.still_timeout_s if t.still and self.still_timeout_s is not None else self.timeout_s

    def predicted_xy(self, stamp_ns: int, max_coast_s: float = 1.0) -> np.ndarray:
        """[T, 2] where the confirmed tracks' people should be at ``stamp_ns`` (those seen within
        ``max_coast_s``), on the ground, without advancing the filters."""
        dt = 0.0 if self._last_ns is None else max(0.0, (stamp_ns - self._last_ns) / 1e9)
        pts = [t.kf.x[:2] + t.kf.x[2:4] * dt for t in self.tracks
               if t.confirmed and t.kf is not None and t.time_since_update_s + dt <= max_coast_s]
        return np.array(pts, float).reshape(-1, 2)

    def _costs(self, tracks: list[Track], dets: list[Measurement]) -> np.ndarray:
        """[T, D] association costs, vectorised: the negative log-likelihood on the ground
        (Mahalanobis plus log det S, so a track that has been coasting, and so is uncertain,
        does not take a detection from one that knows where its person is) plus box
        disagreement where both have positions, box overlap alone otherwise; MAX_COST outside
        the gates (chi-square, and walking distance from where the track's person was last seen)."""
        ious = iou_matrix(np.array([t.box for t in tracks]), np.array([d.box for d in dets]))
        cost = np.where(ious > 0.3, 10.0 * (1.0 - ious), MAX_COST)
        ti = [i for i, t in enumerate(tracks) if t.kf is not None]
        di = [j for j, d in enumerate(dets) if d.ground_xy is not None]
        if ti and di:
            x = np.array([tracks[i].kf.x[:2] for i in ti])  # type: ignore[union-attr]
            p = np.array([[tracks[i].kf.P[0, 0], tracks[i].kf.P[0, 1], tracks[i].kf.P[1, 1]] for i in ti])  # type: ignore[union-attr]
            z = np.array([dets[j].ground_xy for j in di])
            r = np.array([measurement_sigma(dets[j]) ** 2 for j in di])
            a = p[:, 0:1] + r[None, :]
            b = p[:, 1:2]  # broadcasts against a and c below
            c = p[:, 2:3] + r[None, :]
            det = a * c - b * b
            dx = z[None, :, 0] - x[:, None, 0]
            dy = z[None, :, 1] - x[:, None, 1]
            with np.errstate(divide="ignore", invalid="ignore"):
                m2 = (c * dx * dx - 2 * b * dx * dy + a * dy * dy) / det
            m2 = np.where(np.isfinite(m2) & (det > 0), m2, np.inf)
            seen = np.array([_last_xy(tracks[i]) for i in ti])
            missed = np.array([tracks[i].time_since_update_s for i in ti])
            reach = WALK_GATE_MPS * missed + WALK_GATE_MARGIN_M
            still = np.array([tracks[i].still for i in ti])
            if still.any():  # standing, they come back where they stood, however long it took
                missed = np.where(still, np.minimum(missed, STILL_REACH_M / HIDDEN_DRIFT_MPS), missed)
                reach = np.where(still, STILL_REACH_M, reach)
            walk = np.hypot(z[None, :, 0] - seen[:, None, 0], z[None, :, 1] - seen[:, None, 1])
            with np.errstate(divide="ignore", invalid="ignore"):
                nll = m2 + np.log(np.maximum(det, 1e-12))
            ok = (m2 <= GATE_CHI2) & (walk <= reach[:, None])
            lost = missed > LOST_AFTER_S
            if lost.any():
                # A person hidden for a while either walked on (the filter's prediction) or
                # stopped or turned (near where last seen): the likelier of the two.
                var = r[None, :] + (HIDDEN_DRIFT_MPS * missed[lost][:, None]) ** 2
                m2_seen = walk[lost] ** 2 / var
                nll[lost] = np.minimum(nll[lost], m2_seen + 2.0 * np.log(var))
                ok[lost] |= (m2_seen <= GATE_CHI2) & (walk[lost] <= reach[lost, None])
                # ... and does not take a detection on top of someone seen a moment ago: that is
                # a piece of them (as for births, _crowded).
                ok[lost] &= ~self._near_seen(z)[None, :]
            if len(ti) == len(tracks) and len(di) == len(dets):  # the usual case: no fancy indexing
                return np.where(ok, nll + 2.0 * (1.0 - ious), MAX_COST)
            cost[np.ix_(ti, di)] = np.where(ok, nll + 2.0 * (1.0 - ious[np.ix_(ti, di)]), MAX_COST)
        return cost

    def _near_seen(self, z: np.ndarray) -> np.ndarray:
        """[D] whether each ground position is within BIRTH_CLEARANCE_M of a track seen just now."""
        seen = np.array([t.kf.position for t in self.tracks
                         if t.kf is not None and t.time_since_update_s <= SEEN_WITHIN_S]).reshape(-1, 2)
        if not seen.size:
            return np.zeros(z.shape[0], bool)
        dist = np.hypot(z[:, None, 0] - seen[None, :, 0], z[:, None, 1] - seen[None, :, 1])
        result: np.ndarray = dist.min(axis=1) < BIRTH_CLEARANCE_M
        return result

    def _match(self, tracks: list[int], dets: list[Measurement]) -> tuple[list[tuple[int, int]], list[int], list[int]]:
        if not tracks or not dets:
            return [], tracks, list(range(len(dets)))
        cost = self._costs([self.tracks[ti] for ti in tracks], dets)
        rows, cols = linear_sum_assignment(cost)
        pairs = [(tracks[r], int(c)) for r, c in zip(rows, cols, strict=True) if cost[r, c] < MAX_COST]
        used_t = {p[0] for p in pairs}
        used_d = {p[1] for p in pairs}
        return pairs, [t for t in tracks if t not in used_t], [i for i in range(len(dets)) if i not in used_d]

    def _apply(self, t: Track, d: Measurement, stamp_ns: int, dt: float) -> None:
        walked_off = self._walked_off(t, d, stamp_ns)
        if d.ground_xy is not None:
            self._place(t, d, d.ground_xy)
            self._radial(t, d)
        self._book(t, d, stamp_ns, walked_off)

    def _walked_off(self, t: Track, d: Measurement, stamp_ns: int) -> bool:
        """A moving reading of someone held where they stood: they set off some time since they
        were last seen standing, so the speed filter's velocity starts from a walking pace either
        way, predicted over that time (over one frame it said 2-3 m/s of a walker; radar-only speed
        RMS 0.214 -> 0.207 on make eval's 60-69, docs/PERFORMANCE.md)."""
        if not (t.still and t.speed_kf is not None and d.ground_xy is not None and d.standing_sigma_mps is None):
            return False
        t.speed_kf.forget_velocity()
        t.speed_kf.predict(max(t.time_since_update_s, (stamp_ns - t.stood_ns) / 1e9))
        return True

    def _place(self, t: Track, d: Measurement, xy: np.ndarray) -> None:
        """The reading's place into the track's filters (a new reading, or an old one's axis)."""
        sigma = measurement_sigma(d)
        if t.kf is None:
            t.kf, t.speed_kf = self._filters(xy, sigma)
        elif d.position_reading is None or d.position_reading != t.last_reading:
            # an unlikely jump (half the person hidden, depth from what is behind them):
            # trusted less, so one bad frame does not throw the velocity off
            scale = huber_scale(t.kf.mahalanobis(xy, sigma), ROBUST_CHI2)
            sigma *= scale
            across = d.across_sigma_m * scale if d.across_sigma_m is not None else None
            for k in t.filters:
                if k is t.speed_kf and d.radar_sigma_m is not None:
                    self._radar_place(k, xy, d.radar_sigma_m)
                else:
                    k.update(xy, sigma, d.position_axis, across)
        elif d.position_axis is not None and d.across_sigma_m is not None:
            for k in t.filters:
                k.update(xy, OLD_RANGE_SIGMA_M, d.position_axis, d.across_sigma_m)

    def _radial(self, t: Track, d: Measurement) -> None:
        """Velocity readings along one axis: the radar's Doppler, the flow across the line of
        sight, and standing still."""
        assert t.kf is not None
        if self.radial_sigma is not None and d.radar_velocity_mps is not None:
            los = t.kf.position - self.radar_xy
            norm = float(np.hypot(*los))
            if norm > 0.3:
                t.kf.update_radial(los / norm, d.radar_velocity_mps, self.radial_sigma)
                if t.speed_kf is not None and self.speed_radial_sigma is not None:
                    t.speed_kf.update_radial(los / norm, d.radar_velocity_mps, self.speed_radial_sigma,
                                             DOPPLER_ROBUST_CHI2)
        if d.across_velocity is not None and t.speed_kf is not None:
            # the published velocity only: the tracking filter follows its person by place
            # (taking it there too cost camera-laser precision: 0.972 -> 0.969)
            v = d.across_velocity
            t.speed_kf.update_radial(v.axis, v.mps, v.sigma_mps)
        fresh = d.position_reading is None or d.position_reading != t.last_reading
        if d.standing_sigma_mps is not None and t.speed_kf is not None and fresh:
            for axis in UNIT_AXES:  # at rest, every way (the published velocity only)
                t.speed_kf.update_radial(axis, 0.0, d.standing_sigma_mps)

    def _book(self, t: Track, d: Measurement, stamp_ns: int, walked_off: bool) -> None:
        """The track's record of this hit: box, image motion, hits, stillness, birth."""
        frame_dt = max((stamp_ns - t.last_ns) / 1e9, 1e-3)
        v_img = (d.box[:2] + d.box[2:] / 2 - t.box_centre) / frame_dt
        t.image_velocity = 0.7 * t.image_velocity + 0.3 * v_img  # smoothed image-plane motion
        if d.ground_xy is not None:
            t.last_reading = d.position_reading
            t.placed_ns = stamp_ns
        t.box, t.last, t.last_ns = d.box.copy(), d, stamp_ns
        t.hits += 1
        t.said_standing = t.said_standing or d.standing_sigma_mps is not None
        t.time_since_update_s = 0.0
        if t.still:
            t.still = False
            for k in t.filters:
                if not (walked_off and k is t.speed_kf):  # (that filter has already been told so)
                    k.forget_velocity()
        if d.ground_xy is not None and self.still_timeout_s is not None:
            t.recent.append((stamp_ns, np.asarray(d.ground_xy, float)))
            while stamp_ns - t.recent[0][0] > STILL_WINDOW_S * 1e9:
                t.recent.popleft()
        if t.hits >= self.min_hits:
            t.confirmed = True

    def _crowded(self, d: Measurement) -> bool:
        """A new detection on top of a live track is two people seen as one (they are crossing),
        or a piece of a person, not a newcomer: it starts no track."""
        for t in self.tracks:
            if t.time_since_update_s > 0.3:  # a track that lost its person must not block its return
                continue
            if t.kf is not None and d.ground_xy is not None:
                if float(np.hypot(*(t.kf.position - d.ground_xy))) < BIRTH_CLEARANCE_M:
                    return True
            elif float(iou_matrix(t.box[None], d.box[None])[0, 0]) > 0.3:
                return True
        return False

    def _radar_place(self, k: GroundKalman, xy: np.ndarray, sigma_m: tuple[float, float]) -> None:
        """A radar target's place, as the speed filter takes it: with its own noise along the line
        of sight and across it, and trusted less the more unlikely it is (Huber, as above: the
        finer noise makes a stray target the likelier, so the test is the filter's own)."""
        los = np.asarray(xy, float) - self.radar_xy
        norm = float(np.hypot(*los))
        along, across = sigma_m
        axis = los / norm if norm > 1e-6 else None
        scale = huber_scale(k.mahalanobis(xy, along, axis, across), ROBUST_CHI2)
        k.update(xy, along * scale, axis, across * scale)

    def _filters(self, xy: np.ndarray, sigma: float) -> tuple[GroundKalman, GroundKalman | None]:
        """A new track's filters: the tracking one, and the one its velocity is published from."""
        kf = GroundKalman(xy, sigma, self.accel_sigma, self.jerk_sigma)
        speed = GroundKalman(xy, sigma, self.speed_accel_sigma) if self.speed_accel_sigma is not None else None
        return kf, speed

    def _birth(self, d: Measurement, stamp_ns: int) -> None:
        kf, speed_kf = self._filters(d.ground_xy, measurement_sigma(d)) if d.ground_xy is not None else (None, None)
        t = Track(id=next(self._ids), kf=kf, box=d.box.copy(), first_ns=stamp_ns, last_ns=stamp_ns, last=d,
                  speed_kf=speed_kf, placed_ns=stamp_ns if kf is not None else 0)
        t.confirmed = self.min_hits <= 1
        self.tracks.append(t)


def _standing(t: Track) -> bool:
    """Whether the track's person was standing when last seen: the filter says they were slow,
    or their measured positions barely moved over the last window (the filter's velocity from a
    few noisy radar points can say 0.3 m/s of someone who stands)."""
    if len(t.recent) < 4 or (t.recent[-1][0] - t.recent[0][0]) / 1e9 < STILL_MIN_SPAN_S:
        return False  # too young to tell (a new filter's velocity is its prior, not a measurement)
    if t.kf is not None and float(np.hypot(*t.kf.velocity)) < STILL_MPS:
        return True
    stamps = np.array([s for s, _ in t.recent], float) / 1e9
    xy = np.array([p for _, p in t.recent])
    half = len(stamps) // 2  # the mean place of the window's later half against its earlier half's
    dt = float(stamps[half:].mean() - stamps[:half].mean())
    moved = float(np.hypot(*(xy[half:].mean(axis=0) - xy[:half].mean(axis=0))))
    return moved / dt < STILL_MPS


def _set_off(t: Track) -> bool:
    """Whether the track's last reading was of its person moving, from a sensor that says when
    they stand (it has said so of them before): the window can still call them standing, as they
    stood for most of it, but they had set off (radar-only precision, held out: 0.943 -> 0.954).
    TI's on-chip point cloud never says, so its people are held as before."""
    return t.said_standing and t.last is not None and t.last.standing_sigma_mps is None


def _hold(t: Track) -> None:
    """Hold a lost, standing person where they stood, at rest."""
    t.still = True
    # where they stood, not the filter's last guess
    later = list(t.recent)[len(t.recent) // 2:]
    stood = np.mean([p for _, p in later], axis=0) if later else None
    t.stood_ns = int(np.mean([s for s, _ in later])) if later else t.last_ns
    for k in t.filters:
        if stood is not None:
            k.x[:2] = stood
        k.x[2:] = 0.0
        n = k.x.shape[0]
        pos = k.P[:2, :2].copy()
        k.P = np.zeros((n, n))
        k.P[:2, :2] = pos
        k.P[2:, 2:] = np.diag(np.full(n - 2, 1e-4))
