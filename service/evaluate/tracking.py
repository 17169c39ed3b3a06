"""Tracking scored with py-motmetrics (MOTA, IDF1, identity switches) on the simulated scene: for
fusewatch's tracker, and for a peer from PyPI (motpy) fed the very detections fusewatch's tracker
got, frame by frame. Ground truth is every person in the RGB-D view with a box."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from schemas import People, SimTruth
from service.config import SimScene
from service.detect.boxes import iou_matrix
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


def tracking_run(seeds: Sequence[int], seconds: float, scenario: str = "default") -> dict[str, dict[str, float]]:
    """Every seed's scene through the simulated chain and the detection step: fusewatch's people
    and motpy's tracks on the same detections, each into one accumulator per tracker."""
    import motmetrics as mm
    from motpy import Detection, MultiObjectTracker

    from service import keys
    from service.evaluate.sim_run import SimChain, deliver, detect_step

    accs = {"fusewatch": mm.MOTAccumulator(auto_id=True), "motpy": mm.MOTAccumulator(auto_id=True)}
    numbers: dict[str, int] = {}

    def number(track: str) -> int:  # motmetrics takes numeric ids; motpy's are uuids
        return numbers.setdefault(track, len(numbers))

    for seed in progress(seeds, "scenes"):
        chain = SimChain(SimScene(seed=seed, scenario=scenario))  # type: ignore[arg-type]
        step = detect_step()
        peer = MultiObjectTracker(dt=1 / chain.rgb_hz, tracker_kwargs={"max_staleness": 12},
                                  matching_fn_kwargs={"min_iou": 0.25},
                                  active_tracks_kwargs={"min_steps_alive": step.pipeline.cfg.min_hits, "max_staleness": 6})
        for k in range(int(seconds * chain.rgb_hz)):
            s = chain.frame(k)
            gt_ids, gt_boxes = in_view(s.truth)
            gt_ids = [number(f"person {seed}:{i}") for i in gt_ids]  # one accumulator over scenes: ids per scene
            out = deliver(step, keys.fused("rgbd0"), s.fused, s.stamp_ns)
            people = next(e.body for e in out if e.key == keys.PEOPLE)
            assert isinstance(people, People)
            shown = [p for p in people.people if p.bbox is not None]
            ours = np.array([p.bbox for p in shown], float).reshape(-1, 4)
            accs["fusewatch"].update(gt_ids, [number(f"{seed}:{p.id}") for p in shown], distances(gt_boxes, ours))
            dets = [Detection(box=np.array([c.box[0], c.box[1], c.box[0] + c.box[2], c.box[1] + c.box[3]]), score=c.score)
                    for c in step.pipeline.last_detections]
            peer.step(dets)
            tracks = peer.active_tracks()
            boxes = np.array([[t.box[0], t.box[1], t.box[2] - t.box[0], t.box[3] - t.box[1]] for t in tracks],
                             float).reshape(-1, 4)
            accs["motpy"].update(gt_ids, [number(f"motpy {seed}:{t.id}") for t in tracks], distances(gt_boxes, boxes))
    return summarise(accs)
