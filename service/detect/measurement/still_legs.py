"""Whether someone a 2D laser sees is standing: both their legs hold still from one scan to the next.

At a knee-height laser the leg a walker stands on is still too, and it often hides the other
(11-27 % of walking scans have every beam of the person still), so one still leg says nothing.
Two legs seen apart, neither of which moved, is someone standing: in the simulated scans (seed 3),
83 % of the scans of people standing say so, 13 % of people slower than 0.5 m/s, and none of
people walking faster.
"""

from __future__ import annotations

import numpy as np

from schemas.messages import LaserScan

LEG_GAP_M = 0.08  # a person's points further apart than this, or not on neighbouring beams, are two legs
STILL_LEG_M = 0.03  # a leg whose beams' ranges changed by less than this (median) held still


def both_legs_still(beams: np.ndarray, scan: LaserScan, previous: LaserScan | None) -> bool:
    """Whether the person on ``beams`` (their points' indices in ``scan``) shows two legs, and
    neither moved since ``previous`` (a scan of the same beams; False when there is none)."""
    if previous is None or beams.shape[0] < 2 or len(previous.ranges_m) != len(scan.ranges_m) \
            or previous.angle_min_rad != scan.angle_min_rad or previous.angle_increment_rad != scan.angle_increment_rad:
        return False
    b = np.sort(beams)
    r = np.asarray(scan.ranges_m, float)[b]
    angle = scan.angle_min_rad + scan.angle_increment_rad * b
    xy = np.stack([r * np.cos(angle), r * np.sin(angle)], axis=1)
    apart = (np.diff(b) > 1) | (np.hypot(*np.diff(xy, axis=0).T) > LEG_GAP_M)
    legs = np.split(np.arange(b.shape[0]), np.flatnonzero(apart) + 1)
    if len(legs) < 2:
        return False
    moved = np.abs(r - np.asarray(previous.ranges_m, float)[b])  # a leg gone from a beam: far off, or inf
    return all(float(np.median(moved[leg])) < STILL_LEG_M for leg in legs)
