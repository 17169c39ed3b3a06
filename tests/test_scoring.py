"""The scoring every rig is measured by: what counts as found, and what counts as an identity switch."""

from __future__ import annotations

import numpy as np


def _truth(people: list[tuple[int, float, float]]) -> object:
    from schemas import SimTruth, TruthPerson

    return SimTruth(scenario="t", people=[TruthPerson(
        id=i, distance_m=float(np.hypot(x, y)), position_m=(x, y, 1.0), temperature_c=34.0, velocity_mps=(0.0, 0.0),
        visible=True, visible_fraction=1.0, boxes={"rgbd": (100.0 * i, 100.0, 50.0, 150.0)}) for i, x, y in people])


def _people(people: list[tuple[int, int, float | None, float]]) -> object:
    from schemas import People, Person

    return People(people=[Person(id=tid, stamp_ns=1, bbox=(100.0 * box, 100.0, 50.0, 150.0), confidence=0.9,
                                 position_m=(x, y, 1.0) if x is not None else None) for tid, box, x, y in people])


def test_a_person_found_without_a_place_counts_as_missed() -> None:
    from service.evaluate.scoring import Score, score_frame

    s = Score()
    score_frame(s, _people([(7, 1, None, 0.0), (8, 2, 3.0, 1.0)]), _truth([(1, 3.0, 0.0), (2, 3.0, 1.0)]), 0.1)
    assert (s.tp, s.fn, s.fp, s.unplaced) == (1, 1, 0, 1)


def test_two_people_side_by_side_whose_places_jitter_keep_their_tracks_as_clear_mot_counts() -> None:
    """Two people 0.4 m apart, tracks placed 0.15 m off them, once toward the other one: each is
    still within the gate of the track they had, so no switch; a track that takes someone's
    place for good (the other gone) is one."""
    from service.evaluate.scoring import Score, score_frame

    s = Score()
    truth = _truth([(1, 3.0, 0.0), (2, 3.0, 0.4)])
    score_frame(s, _people([(10, 1, 3.0, 0.0), (20, 2, 3.0, 0.4)]), truth, 0.1)
    score_frame(s, _people([(10, 1, 3.0, 0.25), (20, 2, 3.0, 0.15)]), truth, 0.1)  # nearer the other's
    assert s.id_switches == 0
    score_frame(s, _people([(20, 1, 3.0, 0.0)]), _truth([(1, 3.0, 0.0)]), 0.1)
    assert s.id_switches == 1
