"""Tracking metrics: py-motmetrics on a hand-made sequence whose MOTA and IDF1 are worked out by
hand, then fusewatch's tracker beside motpy on the same detections of a simulated scene."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("motmetrics", reason="the [eval] extra (motmetrics, motpy) is not installed")

from service.evaluate.tracking import distances, summarise, tracking_run  # noqa: E402


def test_distances_are_one_minus_iou_and_nan_past_half() -> None:
    truth = np.array([[0, 0, 10, 10]], float)
    d = distances(truth, np.array([[0, 0, 10, 10], [2, 0, 10, 10], [6, 0, 10, 10]], float))
    assert d[0, 0] == pytest.approx(0.0)
    assert d[0, 1] == pytest.approx(1 - 80 / 120)  # IoU 2/3
    assert np.isnan(d[0, 2])  # IoU 0.25: cannot match


def test_mota_and_idf1_of_a_sequence_with_one_swap_match_the_hand_count() -> None:
    """Two people, four frames; the tracker swaps their ids from frame 3 and misses B in frame 4.
    GT 8, misses 1, false positives 0, switches 2: MOTA = 1 - 3/8. IDF1: the best one-to-one
    pairing (1-A, 2-B) holds for frames 1-2 only: IDTP 4, so IDF1 = 2*4 / (8 + 7)."""
    import motmetrics as mm

    a, b = [0, 0, 10, 20], [50, 0, 10, 20]
    acc = mm.MOTAccumulator(auto_id=True)
    frames = [([1, 2], [a, b]), ([1, 2], [a, b]), ([1, 2], [b, a]), ([2], [a])]
    for hyp_ids, boxes in frames:
        acc.update([101, 102], hyp_ids, distances(np.array([a, b], float), np.array(boxes, float)))
    m = summarise({"t": acc})["t"]
    assert m["num_switches"] == 2 and m["num_objects"] == 8
    assert m["mota"] == pytest.approx(1 - 3 / 8)
    assert m["idf1"] == pytest.approx(8 / 15)


def test_hota_of_a_track_that_changes_id_halfway_matches_the_hand_count() -> None:
    """One person, four frames, always found exactly (IoU 1): DetA 1 at every threshold. Their
    track is A for two frames and B for two: each match's association accuracy is
    TPA / (TPA + FNA + FPA) = 2 / (2 + 2 + 0), so AssA 0.5 and HOTA = sqrt(DetA * AssA)."""
    pytest.importorskip("trackeval", reason="TrackEval is installed by make (pip --no-deps)")
    from service.evaluate.tracking import HotaSequence, hota

    box = np.array([[0.0, 0.0, 10.0, 20.0]])
    seq = HotaSequence()
    for track in ("A", "A", "B", "B"):
        seq.add(["person"], box, [track], box)
    kept = HotaSequence()
    for _ in range(4):
        kept.add(["person"], box, ["A"], box)
    assert hota([seq]) == pytest.approx({"hota": 0.5**0.5, "deta": 1.0, "assa": 0.5})
    assert hota([kept]) == pytest.approx({"hota": 1.0, "deta": 1.0, "assa": 1.0})
    both = hota([seq, kept])  # over scenes: TrackEval's own combination
    assert 0.5**0.5 < both["hota"] < 1.0


def test_fusewatch_and_the_peers_are_scored_on_the_same_people() -> None:
    pytest.importorskip("motpy")
    table = tracking_run([1], 8.0)
    ours, peer = table["fusewatch"], table["motpy"]
    print({k: {m: round(v, 3) for m, v in t.items()} for k, t in table.items()})
    assert ours["num_objects"] == peer["num_objects"] > 500 and ours["num_frames"] == 240
    assert ours["mota"] >= 0.7 and ours["idf1"] >= 0.8
    if "norfair" in table:  # installed by make
        assert table["norfair"]["num_objects"] == ours["num_objects"]
    if "hota" in ours:
        assert ours["hota"] >= 0.6 and all("hota" in t for t in table.values())


def test_people_less_than_half_visible_are_counted_apart_and_young_tracks_scored_when_asked() -> None:
    from schemas import People, Person, SimTruth, TruthPerson
    from service.evaluate.scoring import Score, score_frame

    def truth_person(i: int, x: float, visible: float) -> TruthPerson:
        return TruthPerson(id=i, distance_m=3.0, position_m=(3.0, x, 0.9), temperature_c=34.0, velocity_mps=(1.0, 0.0),
                           visible=True, visible_fraction=visible, boxes={"rgbd": (100.0 * i, 100.0, 50.0, 120.0)})

    truth = SimTruth(people=[truth_person(1, 0.0, 1.0), truth_person(2, 1.0, 0.3), truth_person(3, 2.0, 0.4)])
    seen = [Person(id=10 + i, stamp_ns=0, bbox=(100.0 * i, 100.0, 50.0, 120.0), confidence=0.9, distance_m=3.0,
                   position_m=(3.0, float(i - 1), 0.9), speed_mps=1.5, age_s=0.2) for i in (1, 2)]
    s = Score()
    score_frame(s, People(people=seen), truth, 1 / 30)
    assert (s.tp, s.fp, s.fn) == (1, 0, 0)  # the two hidden ones are neither required nor wrong
    assert (s.partial, s.partial_found) == (2, 1) and s.summary()["recall_less_than_half_visible"] == 0.5
    assert s.speed_err == []  # a track younger than a second: not scored by default ...
    young = Score()
    score_frame(young, People(people=seen), truth, 1 / 30, speed_min_age_s=0.0)
    assert young.speed_err == [pytest.approx(0.5)]  # ... and scored when asked
    total = Score()
    for scene in (s, young):  # the "all" row of eval --sim: every count and error of every scene
        total.add(scene)
    assert (total.tp, total.partial, total.partial_found, total.speed_err) == (2, 4, 2, [pytest.approx(0.5)])
    assert total.track_seconds == pytest.approx(2 / 30) and total.last_id == {}
