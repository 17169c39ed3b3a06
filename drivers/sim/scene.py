"""People walking on paths, and the room they walk in. Base frame: x forward, y left, z up (m).

A person walks back and forth between two waypoints, pausing at each end; their state at time
``t`` is computed in closed form, so any process can ask for any instant.
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass, field

import numpy as np

from service.config.sim import SimScene

STRIDE_M = 1.4  # one full gait cycle (two steps)
ACCEL_MPS2 = 1.2  # people speed up and slow down over about a second


@dataclass(frozen=True)
class Walker:
    id: int
    start: tuple[float, float]
    end: tuple[float, float]
    speed_mps: float
    pause_s: float
    phase_s: float  # where in its cycle the walker is at t = 0
    height_m: float
    skin_c: float  # face and hands, what the thermal camera reads as the person's temperature
    shirt_bgr: tuple[int, int, int]
    pants_bgr: tuple[int, int, int]
    skin_bgr: tuple[int, int, int]
    hair_bgr: tuple[int, int, int]
    stripes: bool

    @property
    def length_m(self) -> float:
        return math.dist(self.start, self.end)



@dataclass(frozen=True)
class PersonState:
    id: int
    xy: np.ndarray  # ground position of the body's vertical axis, base frame
    velocity: np.ndarray  # ground velocity, m/s
    facing_rad: float  # direction the body faces (walking direction, or last one while paused)
    gait_rad: float  # gait phase; limbs swing with sin(gait)
    walker: Walker


@dataclass(frozen=True)
class Room:
    """Static surroundings. The back wall is at x = wall_x; a radiator and a window on it."""

    wall_x: float = 9.0
    side_y: float = 6.0
    radiator: tuple[float, float, float, float] = (-2.5, -1.2, 0.2, 0.8)  # y0, y1, z0, z1 on the back wall
    window: tuple[float, float, float, float] = (1.0, 2.8, 1.0, 2.2)
    radiator_c: float = 45.0
    window_c: float = 8.0
    glass_x: float | None = None  # a glass pane across the view at this x (scenario "glass")
    glass_y: tuple[float, float] = (-1.6, 1.6)


@dataclass(frozen=True)
class Target:
    """The calibration board: two black circles on white with a heat source at each centre."""

    distance_m: float  # along x from the rig
    center_y: float
    center_z: float
    spacing_m: float = 0.30
    radius_m: float = 0.07
    tilt_rad: float = 0.0
    bulb_c: float = 80.0


@dataclass
class Scene:
    cfg: SimScene
    walkers: list[Walker] = field(default_factory=list)
    room: Room = field(default_factory=Room)
    dark: bool = False

    @property
    def ambient_c(self) -> float:
        return self.cfg.ambient_c

    def people(self, t: float) -> list[PersonState]:
        return [walker_state(w, t) for w in self.walkers]

    def target(self, t: float) -> Target | None:
        """The target scene: the board steps through TARGET_DISTANCES, 2 s at each."""
        if self.cfg.scenario != "target":
            return None
        i = int(t // TARGET_DWELL_S) % len(TARGET_DISTANCES)
        rng = np.random.default_rng(self.cfg.seed * 1000 + int(t // TARGET_DWELL_S))
        d = TARGET_DISTANCES[i]
        return Target(distance_m=d, center_y=float(rng.uniform(-0.15, 0.15) * d),
                      center_z=1.0 + float(rng.uniform(-0.08, 0.08) * d), tilt_rad=float(rng.uniform(-0.3, 0.3)))


TARGET_DISTANCES = (0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 4.0, 5.0)
TARGET_DWELL_S = 2.0


def _leg(length: float, v: float, u: float) -> tuple[float, float]:
    """Distance and speed at time u into one leg of a trapezoidal speed profile."""
    ta = min(v / ACCEL_MPS2, length / v / 2)  # time to reach cruise (or half the leg, if short)
    vmax = ACCEL_MPS2 * ta
    da = 0.5 * ACCEL_MPS2 * ta * ta
    cruise = length - 2 * da
    tc = cruise / vmax if vmax > 0 else 0.0
    if u < ta:
        return 0.5 * ACCEL_MPS2 * u * u, ACCEL_MPS2 * u
    if u < ta + tc:
        return da + vmax * (u - ta), vmax
    w = min(u - ta - tc, ta)
    return da + cruise + vmax * w - 0.5 * ACCEL_MPS2 * w * w, vmax - ACCEL_MPS2 * w


def leg_duration(length: float, v: float) -> float:
    ta = min(v / ACCEL_MPS2, length / v / 2)
    vmax = ACCEL_MPS2 * ta
    return 2 * ta + (length - vmax * ta) / vmax if vmax > 0 else 0.0


def walker_state(w: Walker, t: float) -> PersonState:
    """Ping-pong along start -> end with a pause at each end, easing in and out of each leg."""
    a, b = np.asarray(w.start), np.asarray(w.end)
    length = w.length_m
    if w.speed_mps <= 0 or length < 1e-6:
        direction = (b - a) / max(length, 1e-6)
        return PersonState(w.id, a.copy(), np.zeros(2), math.atan2(direction[1], direction[0]), 0.0, w)
    walk = leg_duration(length, w.speed_mps)
    period = 2 * (walk + w.pause_s)
    u = (t + w.phase_s) % period
    fwd = (b - a) / length
    if u < walk:  # a -> b
        d, v = _leg(length, w.speed_mps, u)
        s, vel, facing, walked = d, fwd * v, fwd, d
    elif u < walk + w.pause_s:
        s, vel, facing, walked = length, np.zeros(2), fwd, length
    elif u < 2 * walk + w.pause_s:  # b -> a
        d, v = _leg(length, w.speed_mps, u - walk - w.pause_s)
        s, vel, facing, walked = length - d, -fwd * v, -fwd, length + d
    else:
        s, vel, facing, walked = 0.0, np.zeros(2), -fwd, 2 * length
    # Distance walked since t=0 drives the gait; paused walkers hold their pose.
    cycles = math.floor((t + w.phase_s) / period)
    gait = 2 * math.pi * (cycles * 2 * length + walked) / STRIDE_M
    return PersonState(w.id, a + fwd * s, vel, math.atan2(facing[1], facing[0]), gait, w)


SHIRTS = [(40, 40, 180), (170, 90, 30), (40, 140, 40), (30, 160, 200), (150, 60, 150), (200, 200, 200), (50, 50, 60),
          (30, 100, 220)]
PANTS = [(90, 50, 30), (40, 40, 40), (120, 110, 100), (60, 40, 30), (140, 120, 60)]
SKINS = [(140, 170, 225), (110, 145, 200), (70, 100, 150), (160, 190, 235), (90, 120, 170)]
HAIR = [(20, 20, 25), (30, 50, 80), (20, 30, 40), (120, 160, 200)]


def _paths(cfg: SimScene, rng: np.random.Generator) -> list[tuple[tuple[float, float], tuple[float, float]]]:
    """Paths inside the RGB-D field of view; the first two cross each other."""
    near, far = (0.5, 8.0) if cfg.scenario == "far" else (1.2, 6.0)
    paths: list[tuple[tuple[float, float], tuple[float, float]]] = [
        ((2.6, 1.5), (4.6, -2.4)),  # diagonal, left to right
        ((2.4, -1.4), (4.8, 2.2)),  # diagonal the other way: crosses the first every cycle
        ((5.6, 1.4), (5.6, -2.2)),  # across the view, behind the crossing
        ((1.4, 0.7), (2.3, -0.5)),  # close to the rig
        ((4.4, -2.9), (6.0, -3.4)),
    ]
    if cfg.scenario == "far":
        paths[2] = ((0.8, 0.1), (7.8, -0.2))
        paths[4] = ((7.6, 2.5), (6.6, -2.5))
    while len(paths) < cfg.people:
        x0, x1 = rng.uniform(near + 0.5, far - 0.5, 2)
        y0, y1 = (rng.uniform(-0.5, 0.5, 2) * np.array([x0, x1]))
        paths.append(((float(x0), float(y0)), (float(x1), float(y1))))
    return paths[: cfg.people]


def build_scene(cfg: SimScene) -> Scene:
    rng = np.random.default_rng(cfg.seed)
    walkers = []
    if cfg.scenario not in ("target", "empty"):
        for i, (a, b) in enumerate(_paths(cfg, rng)):
            speed = float(rng.uniform(0.8, 1.6))
            walkers.append(Walker(
                id=i + 1, start=a, end=b, speed_mps=speed,
                pause_s=float(rng.uniform(0.5, 2.0)),
                # The two crossers start nearly in step, so they pass each other (about half a
                # metre apart, one hiding the other) mid-path every cycle.
                phase_s=0.0 if i == 0 else (0.45 if i == 1 else float(rng.uniform(0, 20))),
                height_m=float(rng.uniform(1.6, 1.9)),
                skin_c=float(rng.uniform(32.0, 35.5)),
                shirt_bgr=SHIRTS[int(rng.integers(len(SHIRTS)))],
                pants_bgr=PANTS[int(rng.integers(len(PANTS)))],
                skin_bgr=SKINS[int(rng.integers(len(SKINS)))],
                hair_bgr=HAIR[int(rng.integers(len(HAIR)))],
                stripes=bool(rng.integers(2)),
            ))
        if len(walkers) >= 2:
            # Same speed for the crossers, so they reach the crossing point together.
            walkers[1] = Walker(**{**walkers[1].__dict__, "speed_mps": walkers[0].speed_mps, "pause_s": walkers[0].pause_s})
    room = Room(glass_x=1.9 if cfg.scenario == "glass" else None)
    return Scene(cfg=cfg, walkers=walkers, room=room, dark=cfg.scenario == "dark")


def scene_epoch_ns(cfg: SimScene) -> int:
    """Scene time zero: configured, else the supervisor's (env), else now (a driver run alone)."""
    if cfg.epoch_ns:
        return cfg.epoch_ns
    env = os.environ.get("FUSEWATCH_SIM_EPOCH_NS", "")
    return int(env) if env.isdigit() else time.time_ns()
