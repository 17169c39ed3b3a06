"""Radar targets in the measurement of people: beside a camera, each person's radial velocity
from the target on them; alone (the radar-only rig), each target a person candidate on the ground.

How each constant was chosen, on which seeds and against which held-out ones: docs/PERFORMANCE.md,
"The detection pipeline's constants".
"""

from __future__ import annotations

import numpy as np

from schemas import RadarTarget, RadarTargets
from service.config.workers import AzimuthNoise
from service.detect.measurement.measure import Measurement
from service.detect.measurement.radar_assoc import associate
from service.radar.frames import target_base_xyz

RADAR_SCORE_PER_CELL = 0.1
RADAR_SCORE_PER_DB = 0.02  # above RADAR_STRONG_DB: one strong reflection counts as a few points
RADAR_STRONG_DB = 20.0
# A small array's angle is coarse (a 2x2 array resolves ~30°): a radar position is known to a few
# tenths of a metre across the beam, far less well than depth's (for following people) ...
RADAR_SIGMA_M = 0.2
RADAR_SIGMA_PER_M = 0.02
# ... but a moving target's place is good to 0.06-0.09 m along the line of sight: the speed filter
# takes it so (radar-only speed RMS 0.236 -> 0.229 m/s)
RADAR_ALONG_SIGMA_M = 0.08
RADAR_ACROSS_SIGMA_M = 0.02
# across the line of sight, the range times the azimuth's noise, which the echo sets (the radar's
# noise model, RadarTarget.azimuth_sigma_rad; these defaults where a recording's targets carry none)
DEFAULT_AZIMUTH_NOISE = AzimuthNoise()
# a radar target found only in the still part of the echo says its person stands: taken as a
# velocity of zero, so sure (speed RMS 0.289 -> 0.246, held out 0.285 -> 0.230)
STILL_TARGET_SIGMA_MPS = 0.5


def attach_radar(ms: list[Measurement], radar: RadarTargets, radar_name: str) -> None:
    """Each measured person the radar sees takes the radial velocity of the target on them."""
    if not radar.targets:
        return
    txy = target_base_xyz(radar.targets)[:, :2]
    for pi, ti in associate([m.ground_xy for m in ms], txy).items():
        ms[pi].sources.append(radar_name)
        ms[pi].radar_velocity_mps = radar.targets[ti].radial_velocity_mps


def radar_measurements(targets: RadarTargets, radar_name: str, min_score: float) -> list[Measurement]:
    """Radar targets as person candidates: position on the ground (base frame), range as
    distance, radial velocity. The score is a tenth of the points (cells) a target holds, plus a
    fiftieth of its SNR above 20 dB: with the tracker's thresholds, five points (or fewer, strong
    ones) can start a person and two can keep one going; a single weak point is as likely a
    reflection as a person."""
    out = []
    for t, xyz in zip(targets.targets, target_base_xyz(targets.targets)):
        score = float(min(RADAR_SCORE_PER_CELL * t.cells + RADAR_SCORE_PER_DB * max(t.snr_db - RADAR_STRONG_DB, 0.0), 0.95))
        if score < min(min_score, 0.2):
            continue
        out.append(Measurement(box=np.zeros(4), score=score, sources=[radar_name], distance_m=float(t.range_m),
                               position_m=xyz, radar_velocity_mps=float(t.radial_velocity_mps),
                               standing_sigma_mps=STILL_TARGET_SIGMA_MPS if t.still else None,
                               position_sigma_m=RADAR_SIGMA_M + RADAR_SIGMA_PER_M * float(t.range_m),
                               radar_sigma_m=None if t.still else _radar_sigma(t)))
    return out


def _radar_sigma(t: RadarTarget) -> tuple[float, float]:
    """A moving target's place noise (m) along the line of sight and across it, as the speed
    filter takes it: across, the range times its azimuth's noise at its SNR."""
    azimuth = t.azimuth_sigma_rad
    if azimuth is None:
        azimuth = float(DEFAULT_AZIMUTH_NOISE.at(np.array([t.snr_db]))[0])
    return RADAR_ALONG_SIGMA_M, RADAR_ACROSS_SIGMA_M + azimuth * float(t.range_m)
