"""fusewatch's radar people against TI's group tracker on TI's own people-counting recording
(../shared/data/radar_ti_gtrack_people_counting: point clouds and gtrack's tracks, frame by
frame): in how many frames the person count is the same, and how far apart the matched
positions are. gtrack is TI's tracker, not the truth.

Live (``live_agreement``) the recording's point clouds go out as RadarPoints through a replay in
place of the rig's radar, every process its own, and the people are scored as a subscriber
receives them; in one process (``agreement_in_process``) the same steps are fed frame by frame.
"""

from __future__ import annotations

import tempfile
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import zenoh
from scipy.optimize import linear_sum_assignment

from schemas import People, Person, RadarPoints, SchemaError, decode
from service import keys
from service.config import FusewatchConfig, replace_sensors
from service.errors import FusewatchError

if TYPE_CHECKING:
    from service.evaluate.live import Service

TI_FRAME_S = 0.05  # the people-counting demo's frame period (the replay's rate for a TI .mat)
START_AFTER_S = 5.0  # the replay starts this long after the run: every process up to take frame 0


def recording(root: Path) -> Path:
    """The fHist .mat of a gtrack recording folder."""
    mats = sorted(root.glob("fHist*.mat"))
    if not mats:
        raise FusewatchError(f"{root}: no fHist*.mat (TI people-counting recording with gtrack's tracks)")
    return mats[0]


def gtrack_tracks(mat: Path) -> list[np.ndarray]:
    """gtrack's people in each frame, [N, 2] on the ground in the base frame (x forward, y left)."""
    from scipy.io import loadmat

    out = []
    for fr in np.atleast_1d(loadmat(str(mat), squeeze_me=True, struct_as_record=False)["fHist"]):
        s = np.atleast_2d(np.asarray(fr.targetList3d.S, float).T) if np.size(fr.targetList3d.S) else np.zeros((0, 9))
        if int(fr.numTargets) == 0:
            s = np.zeros((0, 9))
        out.append(np.stack([s[:, 1], -s[:, 0]], axis=1))  # radar frame (x right, y forward) -> base
    return out


@dataclass
class Agreement:
    frames: int  # frames compared (those fusewatch published people for)
    of: int  # frames in the recording
    same_count: int
    distances_m: list[float] = field(default_factory=list)  # matched positions, every frame

    @property
    def count_agreement(self) -> float:
        return self.same_count / max(self.frames, 1)

    @property
    def position_median_diff_m(self) -> float:
        return float(np.median(self.distances_m)) if self.distances_m else float("nan")

    def summary(self) -> dict[str, Any]:
        return {"frames": self.frames, "of": self.of, "count_agreement": round(self.count_agreement, 4),
                "position_median_diff_m": round(self.position_median_diff_m, 4), "matched": len(self.distances_m)}


def agreement(ours: dict[int, list[Person]], theirs: list[np.ndarray]) -> Agreement:
    """OURS (people per frame index) against gtrack's tracks of the same frames."""
    a = Agreement(frames=len(ours), of=len(theirs), same_count=0)
    for i, people in ours.items():
        t = theirs[i]
        a.same_count += len(people) == len(t)
        placed = np.array([p.position_m[:2] for p in people if p.position_m is not None]).reshape(-1, 2)
        if len(t) and len(placed):
            d = np.linalg.norm(t[:, None] - placed[None], axis=2)
            r, c = linear_sum_assignment(d)
            a.distances_m += d[r, c].tolist()
    return a


def agreement_in_process(cfg: FusewatchConfig, mat: Path) -> Agreement:
    """The rig's radar and detection steps fed the recording's point clouds frame by frame."""
    from service.config.workers import LevelMount
    from service.datasets import ti_points
    from service.detect.pipeline import RadarPeople
    from service.radar.worker import points_to_targets, to_message

    pipe = RadarPeople(cfg.workers.detect, cfg.workers.radar.radar)
    ours = {}
    for i, (_, points, _) in enumerate(ti_points(mat)):
        assert isinstance(points, RadarPoints)
        targets = to_message(points_to_targets(points, cfg.workers.radar.eps_m), LevelMount(),
                             cfg.workers.radar.azimuth_noise)
        ours[i] = pipe.people(targets, int(i * TI_FRAME_S * 1e9)).people
    return agreement(ours, gtrack_tracks(mat))


def replayed(cfg: FusewatchConfig, root: Path, robot: str) -> FusewatchConfig:
    """CFG with its radar replaced by a replay of the recording folder ROOT, as ROBOT."""
    name = cfg.workers.radar.radar
    if not any(s.name == name for s in cfg.sensors):
        raise FusewatchError(f"workers.radar.radar: no sensor {name!r} in the configuration to replay the recording as")
    out = replace_sensors(cfg, {name: {"kind": "replay", "sensor": "radar", "path": str(root),
                                       "start_after_s": START_AFTER_S}})
    out.robot = robot
    return out


@dataclass
class LiveAgreement:
    agreement: Agreement
    people: list[Person]  # every person record received


def frame_numbers(mat: Path) -> dict[int, int]:
    """The recording's frame numbers (as its RadarPoints carry them) -> frame index."""
    from service.datasets import ti_points

    return {int(p.frame_number): i for i, (_, p, _) in enumerate(ti_points(mat)) if isinstance(p, RadarPoints)}


def live_agreement(cfg: FusewatchConfig, root: Path, robot: str = "gtrack") -> LiveAgreement:
    """The rig through real processes with the recording replayed as its radar; its people, as a
    subscriber receives them, against gtrack's."""
    mat = recording(root)
    return watch_agreement(replayed(cfg, root, robot), gtrack_tracks(mat), frame_numbers(mat))


class _Watch:
    """What a subscriber beside the rig keeps: each radar frame's index and each frame's people,
    by capture stamp (written by Zenoh's threads, read by the waiting one)."""

    def __init__(self, index: dict[int, int]) -> None:
        self.index = index
        self.frame_of: dict[int, int] = {}  # capture stamp -> frame index
        self.people: dict[int, list[Person]] = {}  # capture stamp -> people
        self.lock = threading.Lock()

    def on_points(self, s: zenoh.Sample) -> None:
        try:
            env = decode(s.payload.to_bytes(), RadarPoints)
        except SchemaError:
            return  # not a frame that can be told: its people are not compared
        with self.lock:
            self.frame_of[env.header.stamp_ns] = self.index.get(env.body.frame_number, -1)

    def on_people(self, s: zenoh.Sample) -> None:
        try:
            env = decode(s.payload.to_bytes(), People)
        except SchemaError:
            return  # a frame without people: not compared (Agreement.frames says how many were)
        with self.lock:
            self.people[env.header.stamp_ns] = env.body.people

    def last_frame(self, last: int) -> tuple[bool, bool]:
        """(the last frame's points went out, and its people came)."""
        with self.lock:
            stamp = next((t for t, i in self.frame_of.items() if i == last), None)
            return stamp is not None, stamp is not None and stamp in self.people

    def wait(self, last: int, deadline: float, svc: Service) -> None:
        """Until the last frame's people come (or 3 s after its points did)."""
        last_seen: float | None = None
        while True:
            sent, done = self.last_frame(last)
            if sent and last_seen is None:
                last_seen = time.monotonic()
            if done or (last_seen is not None and time.monotonic() - last_seen > 3.0):
                return
            if time.monotonic() > deadline or svc.popen.poll() is not None:
                with self.lock:
                    got = len(self.people)
                raise FusewatchError(f"the replay did not reach its last frame ({got} people messages); "
                                     f"the run's log ends:\n{svc.log_tail()}")
            time.sleep(0.1)


def watch_agreement(rig: FusewatchConfig, theirs: list[np.ndarray], index: dict[int, int],
                    ready: Callable[[zenoh.Session], object] | None = None) -> LiveAgreement:
    """RIG through real processes, its radar sending the recording's point clouds (a replay, or a
    sensor emulated behind its driver); the people a subscriber receives against gtrack's tracks
    THEIRS. Frames are told apart by the RadarPoints' frame numbers (INDEX: number -> frame) and
    capture stamps, which each people message keeps. ``ready(session)`` is called once the
    subscribers are declared."""
    from service.evaluate.live import Service

    watch = _Watch(index)
    with tempfile.TemporaryDirectory(prefix="fusewatch-gtrack-") as tmp, Service(rig, Path(tmp)) as svc, \
            svc.session() as z:
        z.declare_subscriber(keys.key(rig.robot, keys.raw("radar", rig.workers.radar.radar)), watch.on_points)
        z.declare_subscriber(keys.key(rig.robot, keys.PEOPLE), watch.on_people)
        if ready is not None:
            ready(z)
        watch.wait(len(theirs) - 1, time.monotonic() + START_AFTER_S + len(theirs) * TI_FRAME_S + 60, svc)
    with watch.lock:
        ours = {watch.frame_of[t]: p for t, p in watch.people.items() if watch.frame_of.get(t, -1) >= 0}
        seen = [q for p in watch.people.values() for q in p]
    return LiveAgreement(agreement(ours, theirs), seen)
