"""Tracking scored with py-motmetrics (MOTA, IDF1, identity switches) and TrackEval (HOTA) on the
simulated scene: for fusewatch's tracker, and for peers from PyPI (motpy, norfair) fed the very
detections fusewatch's tracker got, frame by frame. Ground truth is every person in the RGB-D
view with a box."""

from __future__ import annotations

import importlib.util
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from schemas import SimTruth
from service.config import SimScene
from service.detect.measurement.boxes import iou_matrix
from service.progress import progress

METRICS = ("mota", "idf1", "num_switches", "precision", "recall", "num_frames", "num_objects")
MAX_IOU_DISTANCE = 0.5  # a hypothesis matches a person at IoU >= 0.5


def distances(truth_boxes: np.ndarray, boxes: np.ndarray) -> np.ndarray:
    """motmetrics' distance matrix: 1 - IoU, NaN (cannot match) beyond MAX_IOU_DISTANCE. (Its own
    iou_matrix calls numpy.asfarray, which numpy 2 removed.)"""
    d = 1.0 - iou_matrix(truth_boxes.reshape(-1, 4), boxes.reshape(-1, 4))
    return np.where(d > MAX_IOU_DISTANCE, np.nan, d)


def in_view(truth: SimTruth) -> tuple[list[int], np.ndarray]:
    """Every person in the RGB-D view with a box: their ids and xywh boxes."""
    gt = [(g.id, g.boxes["rgbd"]) for g in truth.people if g.visible and "rgbd" in g.boxes]
    return [i for i, _ in gt], np.array([b for _, b in gt], float).reshape(-1, 4)


def summarise(accs: dict[str, Any]) -> dict[str, dict[str, float]]:
    import motmetrics as mm

    mh = mm.metrics.create()
    table = mh.compute_many(list(accs.values()), metrics=list(METRICS), names=list(accs))
    return {name: {m: float(table.loc[name, m]) for m in METRICS} for name in accs}


@dataclass
class HotaSequence:
    """One scene as TrackEval's HOTA takes it: per frame the true and the tracker's ids (numbered
    from 0 in the scene) and their IoU."""

    gt_ids: list[np.ndarray] = field(default_factory=list)
    tracker_ids: list[np.ndarray] = field(default_factory=list)
    similarity: list[np.ndarray] = field(default_factory=list)
    _gt: dict[object, int] = field(default_factory=dict)
    _tracker: dict[object, int] = field(default_factory=dict)

    def add(self, gt: Sequence[object], gt_boxes: np.ndarray, tracks: Sequence[object], boxes: np.ndarray) -> None:
        self.gt_ids.append(np.array([self._gt.setdefault(g, len(self._gt)) for g in gt], int))
        self.tracker_ids.append(np.array([self._tracker.setdefault(t, len(self._tracker)) for t in tracks], int))
        self.similarity.append(iou_matrix(gt_boxes.reshape(-1, 4), boxes.reshape(-1, 4)))

    def data(self) -> dict[str, Any]:
        return {"num_timesteps": len(self.gt_ids), "num_gt_ids": len(self._gt), "num_tracker_ids": len(self._tracker),
                "num_gt_dets": int(sum(len(g) for g in self.gt_ids)),
                "num_tracker_dets": int(sum(len(t) for t in self.tracker_ids)),
                "gt_ids": self.gt_ids, "tracker_ids": self.tracker_ids, "similarity_scores": self.similarity}


def hota(sequences: Sequence[HotaSequence]) -> dict[str, float]:
    """HOTA, DetA and AssA (TrackEval's, averaged over its IoU thresholds 0.05-0.95) over scenes."""
    from trackeval.metrics import HOTA

    metric = HOTA()
    res = metric.combine_sequences({str(i): metric.eval_sequence(s.data()) for i, s in enumerate(sequences)})
    return {k.lower(): float(np.mean(res[k])) for k in ("HOTA", "DetA", "AssA")}


def have(module: str) -> bool:
    return importlib.util.find_spec(module) is not None


class _Accumulators:
    """One motmetrics accumulator per tracker over every scene, and one HOTA sequence per tracker
    and scene; ids are made numeric (motmetrics takes numbers; motpy's are uuids) and per scene."""

    def __init__(self, names: list[str]) -> None:
        import motmetrics as mm

        self.names = names
        self.accs = {name: mm.MOTAccumulator(auto_id=True) for name in names}
        self.sequences: dict[str, list[HotaSequence]] = {name: [] for name in names}
        self.numbers: dict[str, int] = {}

    def number(self, track: str) -> int:
        return self.numbers.setdefault(track, len(self.numbers))

    def new_scene(self) -> None:
        for seq in self.sequences.values():
            seq.append(HotaSequence())

    def add(self, name: str, seed: int, truth: SimTruth, ids: Sequence[Any], boxes: np.ndarray) -> None:
        gt_ids, gt_boxes = in_view(truth)
        numbered = [self.number(f"person {seed}:{i}") for i in gt_ids]  # one accumulator over scenes
        self.accs[name].update(numbered, [self.number(f"{name} {seed}:{i}") for i in ids], distances(gt_boxes, boxes))
        self.sequences[name][-1].add(numbered, gt_boxes, list(ids), boxes)


class MotpyPeer:
    """motpy's tracker on boxes, with fusewatch's birth delay."""

    def __init__(self, dt: float, min_hits: int) -> None:
        from motpy import MultiObjectTracker

        self.tracker = MultiObjectTracker(dt=dt, tracker_kwargs={"max_staleness": 12},
                                          matching_fn_kwargs={"min_iou": 0.25},
                                          active_tracks_kwargs={"min_steps_alive": min_hits, "max_staleness": 6})

    def step(self, detections: Sequence[Any]) -> tuple[list[str], np.ndarray]:
        from motpy import Detection

        self.tracker.step([Detection(box=np.array([c.box[0], c.box[1], c.box[0] + c.box[2], c.box[1] + c.box[3]]),
                                     score=c.score) for c in detections])
        tracks = self.tracker.active_tracks()
        boxes = np.array([[t.box[0], t.box[1], t.box[2] - t.box[0], t.box[3] - t.box[1]] for t in tracks],
                         float).reshape(-1, 4)
        return [t.id for t in tracks], boxes


def tracking_run(seeds: Sequence[int], seconds: float, scenario: str = "default") -> dict[str, dict[str, float]]:
    """Every seed's scene through the simulated chain and the detection step: fusewatch's people
    and the peers' tracks on the same detections, each into one accumulator per tracker (and one
    HOTA sequence per tracker and scene, when TrackEval is installed). norfair is scored when it
    is installed."""
    from service.detect.pipeline import ImagePeople
    from service.detect.worker import DetectStep
    from service.evaluate.sim_run import SimChain

    acc = _Accumulators(["fusewatch", "motpy"] + (["norfair"] if have("norfair") else []))
    for seed in progress(seeds, "scenes"):
        chain = SimChain(SimScene(seed=seed, scenario=scenario), detect={})  # type: ignore[arg-type]
        step = chain.run.step("detect")
        assert isinstance(step, DetectStep) and isinstance(step.pipeline, ImagePeople)
        finder = step.pipeline
        min_hits = finder.cfg.min_hits
        peers: dict[str, MotpyPeer | NorfairPeer] = {"motpy": MotpyPeer(1 / chain.rgb_hz, min_hits)}
        if "norfair" in acc.names:
            peers["norfair"] = NorfairPeer(min_hits)
        acc.new_scene()
        for s in chain.frames(int(seconds * chain.rgb_hz)):
            assert s.people is not None
            shown = [p for p in s.people.people if p.bbox is not None]
            acc.add("fusewatch", seed, s.truth, [p.id for p in shown],
                    np.array([p.bbox for p in shown], float).reshape(-1, 4))
            for name, peer in peers.items():
                acc.add(name, seed, s.truth, *peer.step(finder.last_detections))
    table = summarise(acc.accs)
    if have("trackeval"):
        for name in acc.names:
            table[name].update(hota(acc.sequences[name]))
    return table


class NorfairPeer:
    """norfair's tracker on boxes (as two points, its IoU distance), with fusewatch's birth delay."""

    def __init__(self, min_hits: int) -> None:
        from norfair.tracker import Tracker

        self.tracker = Tracker(distance_function="iou", distance_threshold=0.75, hit_counter_max=12,
                               initialization_delay=min_hits)

    def step(self, candidates: Sequence[Any]) -> tuple[list[int], np.ndarray]:
        from norfair.tracker import Detection

        dets = [Detection(points=np.array([[c.box[0], c.box[1]], [c.box[0] + c.box[2], c.box[1] + c.box[3]]]),
                          scores=np.array([c.score, c.score])) for c in candidates]
        tracks = [t for t in self.tracker.update(detections=dets) if t.id is not None]
        boxes = np.array([[t.estimate[0, 0], t.estimate[0, 1], t.estimate[1, 0] - t.estimate[0, 0],
                           t.estimate[1, 1] - t.estimate[0, 1]] for t in tracks], float).reshape(-1, 4)
        return [int(t.id or 0) for t in tracks], boxes
