"""FMCW ADC cubes of the simulated scene: a 60 GHz radar with 1 GHz sweep and a 2x2 receive array.

Like the Infineon BGT60TR13C of tof-radar-early-fusion-human-tracking.txt, the IF signal is
sampled real-valued, so 64 samples give 32 range bins of 15 cm: 4.8 m. Each person is a few
point scatterers (torso, head, legs, arms) moving with the body and the swing of the limbs.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from drivers.sim import rig
from drivers.sim.body import body_capsules
from drivers.sim.scene import Scene

C = 299_792_458.0


@dataclass(frozen=True)
class ChirpParams:
    carrier_hz: float = 59.5e9
    bandwidth_hz: float = 1.0e9
    sample_rate_hz: float = 2.0e6
    samples: int = 64
    chirps: int = 24
    chirp_period_s: float = 400e-6
    rx_positions_lambda: tuple[tuple[float, float], ...] = ((0.0, 0.0), (0.5, 0.0), (0.0, 0.5), (0.5, 0.5))

    @property
    def chirp_duration_s(self) -> float:
        return self.samples / self.sample_rate_hz

    @property
    def slope_hz_per_s(self) -> float:
        return self.bandwidth_hz / self.chirp_duration_s

    @property
    def wavelength_m(self) -> float:
        return C / (self.carrier_hz + self.bandwidth_hz / 2)

    @property
    def max_range_m(self) -> float:
        return self.sample_rate_hz / 2 * C / (2 * self.slope_hz_per_s)


# Radar cross-sections (m²): the torso dominates a walker's return; limbs add micro-Doppler.
PART_RCS = {"shirt": 1.0, "pants": 0.06, "face": 0.08, "hair": 0.0, "skin": 0.02, "shoe": 0.03}
# Furniture and walls: strong but still, removed by static clutter removal.
CLUTTER_BASE = ((3.9, -1.6, 0.5, 3.0), (4.4, 1.2, 1.0, 4.0), (2.2, -2.6, 0.8, 1.5))
# Breathing: the chest wall moves a few millimetres at 12-20 breaths a minute. Within one frame
# (10 ms) that is still, so a chirp-mean clutter filter removes a standing person; against a
# background averaged over frames it stays, as it does in the real BGT60 breathing recording.
BREATH_AMPLITUDE_M = 0.003
BREATH_HZ = (0.2, 0.33)


def breathing_m(person_id: int, t: float) -> float:
    """How far a person's chest is out of its rest position at time t (each person their own rate)."""
    golden = (person_id * 0.618034) % 1.0
    hz = BREATH_HZ[0] + (BREATH_HZ[1] - BREATH_HZ[0]) * golden
    return BREATH_AMPLITUDE_M * float(np.sin(2 * np.pi * (hz * t + (person_id * 0.414214) % 1.0)))


def base_to_radar(p: np.ndarray) -> np.ndarray:
    """Base frame (x fwd, y left, z up) to the radar frame (x right, y forward, z up, TI style)."""
    p = np.asarray(p, float)
    return np.stack([-p[..., 1], p[..., 0], p[..., 2] - rig.RADAR_HEIGHT_M], axis=-1)


def scatterers(scene: Scene, t: float, dt: float = 0.01) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Radar-frame positions [K, 3], radial velocities [K] and amplitudes [K] at time t."""
    mid0, mid1, amp = [], [], []
    radar = np.array([0.0, 0.0, rig.RADAR_HEIGHT_M])
    for s0, s1 in zip(scene.people(t), scene.people(t + dt)):
        for c0, c1 in zip(body_capsules(s0), body_capsules(s1)):
            # the torso is the one thick "shirt" capsule; the upper arms are thin ones
            torso = c0.part == "shirt" and c0.radius_m > 0.1
            rcs = PART_RCS[c0.part] if (c0.part != "shirt" or torso) else PART_RCS["skin"]
            if rcs <= 0:
                continue
            m0, m1 = (c0.p0 + c0.p1) / 2, (c1.p0 + c1.p1) / 2
            if torso:  # the ribcage swells on every side, so towards the radar too
                out = (m0 - radar) / max(float(np.linalg.norm(m0 - radar)), 1e-6)
                m0 = m0 - out * breathing_m(s0.id, t)
                m1 = m1 - out * breathing_m(s1.id, t + dt)
            mid0.append(m0)
            mid1.append(m1)
            amp.append(np.sqrt(rcs))
    clutter = np.array([c[:3] for c in CLUTTER_BASE], float)
    p0 = base_to_radar(np.concatenate([np.asarray(mid0).reshape(-1, 3), clutter]))
    p1 = base_to_radar(np.concatenate([np.asarray(mid1).reshape(-1, 3), clutter]))
    vel = (np.linalg.norm(p1, axis=1) - np.linalg.norm(p0, axis=1)) / dt
    amp_all = np.concatenate([np.asarray(amp), np.sqrt([c[3] for c in CLUTTER_BASE])])
    return p0, vel, amp_all


def synthesize(pos: np.ndarray, vel: np.ndarray, amp: np.ndarray, p: ChirpParams, rng: np.random.Generator,
               noise: float = 0.02) -> np.ndarray:
    """Real IF samples float32 [rx, chirp, sample] for point scatterers (radar frame)."""
    r = np.linalg.norm(pos, axis=1)
    keep = (r > 0.2) & (r < p.max_range_m * 0.98) & (pos[:, 1] > 0)
    pos, vel, amp, r = pos[keep], vel[keep], amp[keep], r[keep]
    lam = p.wavelength_m
    az = np.arctan2(pos[:, 0], pos[:, 1])
    el = np.arcsin(np.clip(pos[:, 2] / np.maximum(r, 1e-6), -1, 1))
    # The IF chain's low-pass rolls off towards the Nyquist range.
    a = amp / np.maximum(r, 0.3) ** 2 * np.clip((p.max_range_m - r) / 0.4, 0, 1)
    n = np.arange(p.samples) / p.sample_rate_hz
    m = np.arange(p.chirps) * p.chirp_period_s
    rx = np.asarray(p.rx_positions_lambda)
    fb = 2 * p.slope_hz_per_s * r / C
    ph_fast = 2 * np.pi * fb[:, None] * n[None, :]  # [K, S]
    ph_slow = 4 * np.pi * (r[:, None] + vel[:, None] * m[None, :]) / lam  # [K, M]
    ph_rx = 2 * np.pi * (rx[None, :, 0] * (np.sin(az) * np.cos(el))[:, None] + rx[None, :, 1] * np.sin(el)[:, None])  # [K, R]
    # cos(sum of phases) = Re(product of phasors): separable, so one einsum instead of K x R x M x S cosines.
    slow = (a[:, None, None] * np.exp(1j * ph_rx)[:, :, None]) * np.exp(1j * ph_slow)[:, None, :]  # [K, R, M]
    sig = np.tensordot(slow, np.exp(1j * ph_fast), axes=([0], [0])).real  # [R, M, S]
    sig += rng.normal(0.0, noise, sig.shape)
    return sig.astype(np.float32)


NOISE_AMPLITUDE = 0.02  # the default noise floor, in ADC units


def radar_cube(scene: Scene, t: float, p: ChirpParams, rng: np.random.Generator,
               noise: float = NOISE_AMPLITUDE) -> np.ndarray:
    pos, vel, amp = scatterers(scene, t)
    return synthesize(pos, vel, amp, p, rng, noise)
