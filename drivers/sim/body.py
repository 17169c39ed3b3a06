"""Articulated people as capsules: head, torso, swinging arms and legs (base frame, metres)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from drivers.sim.scene import PersonState, Walker


@dataclass(frozen=True)
class Capsule:
    p0: np.ndarray  # base frame
    p1: np.ndarray
    radius_m: float
    part: str  # skin | face | hair | shirt | pants | shoe
    person: int  # walker id (0 = not a person)


TORSO_RADIUS = 0.17


def torso_center(p: PersonState) -> np.ndarray:
    k = p.walker.height_m / 1.75
    return np.array([p.xy[0], p.xy[1], 1.17 * k])


def body_capsules(p: PersonState) -> list[Capsule]:
    """The person's capsules at this instant (cached: every view of a frame asks for the same)."""
    return list(_capsules(p.walker, float(p.xy[0]), float(p.xy[1]), p.facing_rad, p.gait_rad,
                          float(np.hypot(*p.velocity)) > 0.05))


@lru_cache(maxsize=64)
def _capsules(w: Walker, px: float, py: float, facing_rad: float, gait_rad: float, moving: bool) -> tuple[Capsule, ...]:
    p = PersonState(w.id, np.array([px, py]), np.array([1.0 if moving else 0.0, 0.0]), facing_rad, gait_rad, w)
    return tuple(_build(p))


def _build(p: PersonState) -> list[Capsule]:
    w = p.walker
    k = w.height_m / 1.75
    f = np.array([math.cos(p.facing_rad), math.sin(p.facing_rad), 0.0])
    lat = np.array([-f[1], f[0], 0.0])
    up = np.array([0.0, 0.0, 1.0])
    base = np.array([p.xy[0], p.xy[1], 0.0])
    moving = float(np.hypot(*p.velocity)) > 0.05
    swing = math.sin(p.gait_rad) if moving else 0.0
    lift = abs(math.cos(p.gait_rad)) if moving else 0.0
    caps: list[Capsule] = []

    def add(a: np.ndarray, b: np.ndarray, r: float, part: str) -> None:
        caps.append(Capsule(a, b, r * k, part, w.id))

    hip_z, shoulder_z = 0.92 * k, 1.42 * k
    for side, sgn in ((1.0, 1.0), (-1.0, -1.0)):
        # Legs swing opposite each other, the knee bends as the leg passes under the body.
        a = 0.42 * swing * sgn
        hip = base + up * hip_z + lat * 0.095 * k * side
        knee = hip + (math.sin(a) * f - math.cos(a) * up) * 0.45 * k
        b = a - 0.35 * lift * (1 if sgn * swing < 0 else 0.3)
        ankle = knee + (math.sin(b) * f - math.cos(b) * up) * 0.44 * k
        add(hip, knee, 0.075, "pants")
        add(knee, ankle, 0.06, "pants")
        add(ankle, ankle + f * 0.2 * k, 0.045, "shoe")
        # Arms swing against the leg on the same side.
        c = -0.35 * swing * sgn
        shoulder = base + up * shoulder_z + lat * 0.2 * k * side
        elbow = shoulder + (math.sin(c) * f - math.cos(c) * up) * 0.29 * k + lat * 0.03 * k * side
        e = c + 0.25
        wrist = elbow + (math.sin(e) * f - math.cos(e) * up) * 0.26 * k
        add(shoulder, elbow, 0.05, "shirt")
        add(elbow, wrist, 0.04, "skin")
        add(wrist, wrist - up * 0.07 * k, 0.045, "skin")
    add(base + up * 0.98 * k, base + up * 1.36 * k, TORSO_RADIUS, "shirt")
    add(base + up * 0.9 * k - lat * 0.09 * k, base + up * 0.9 * k + lat * 0.09 * k, 0.1, "pants")
    add(base + up * 1.45 * k, base + up * 1.54 * k, 0.055, "skin")
    head = base + up * 1.64 * k
    add(head + up * 0.03 * k - f * 0.02 * k, head + up * 0.03 * k - f * 0.02 * k, 0.105, "hair")
    add(head + f * 0.01 * k, head - up * 0.02 * k + f * 0.01 * k, 0.095, "face")
    return caps


def leg_points(p: PersonState, height_m: float) -> list[np.ndarray]:
    """Where each leg crosses the plane z = height_m (the laser's plane), ground xy."""
    out = []
    for c in body_capsules(p):
        if c.part != "pants" or abs(c.p0[2] - c.p1[2]) < 1e-6:
            continue
        lo, hi = sorted((c.p0[2], c.p1[2]))
        if lo <= height_m <= hi:
            s = (height_m - c.p0[2]) / (c.p1[2] - c.p0[2])
            out.append((c.p0 + s * (c.p1 - c.p0))[:2])
    return out
