"""Sensor frames of the simulated scene at time t: plain functions, no Zenoh.

Each returns what a real sensor would deliver, with that sensor's noise; ``truth`` gives the
ground truth of the same instant.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from drivers.sim import rig
from drivers.sim.body import TORSO_RADIUS, leg_points, torso_center
from drivers.sim.render import Background, Layers, View, background, draw_people
from drivers.sim.scene import PersonState, Scene
from schemas import SimTruth, ThermalFrame, TruthPerson
from schemas.messages import ZERO_CELSIUS_K, KinectDepthModel, vec3

NOISE_BANK = 6
KINECT = KinectDepthModel()  # the simulated Kinect's depth model, published with its frames


@dataclass
class ViewCache:
    """What does not change between frames of one view: the room, and banks of noise."""

    view: View
    bg: Background
    color_noise: list[np.ndarray]
    depth_noise: list[np.ndarray]
    ray_scale: np.ndarray | None = None  # |ray| per pixel for a unit optical depth (ToF range)


def make_cache(view: View, scene: Scene, color: bool, temp: bool) -> ViewCache:
    rng = np.random.default_rng(scene.cfg.seed + 17)
    w, h = view.size
    sigma = 7.0 if scene.dark else 2.0
    cn = [rng.normal(0, sigma, (h, w, 3)).astype(np.int16) for _ in range(NOISE_BANK)] if color else []
    dn = [rng.normal(0, 1, (h, w)).astype(np.float32) for _ in range(NOISE_BANK)]
    return ViewCache(view, background(view, scene, color, temp), cn, dn)


def depth_sigma_m(z: np.ndarray) -> np.ndarray:
    """Structured-light depth noise, growing with the square of range (Kinect-like)."""
    return 0.0012 + 0.0019 * (z - 0.4) ** 2


def _layers(cache: ViewCache, color: bool, depth: bool, temp: bool) -> Layers:
    bg = cache.bg
    h, w = cache.view.size[1], cache.view.size[0]
    return Layers(
        color=bg.color.copy() if color and bg.color is not None else None,
        depth=bg.depth.copy() if depth else None,
        temp=bg.temp.copy() if temp and bg.temp is not None else None,
        ids=np.zeros((h, w), np.uint8),
    )


def draw_scene(scene: Scene, view: View, layers: Layers, states: list[PersonState], t: float) -> None:
    """People, and the glass pane or target board of the scenario, as ``view``'s sensor sees them."""
    room = scene.room
    draw_people(view, layers, states, scene.ambient_c, room.glass_x, room.glass_y, scene.ambient_c + 0.5, scene.target(t))


def person_ids(scene: Scene, view: View, states: list[PersonState], t: float) -> np.ndarray:
    """Which person each pixel of ``view`` sees (0: nobody); glass hides people from a thermal view."""
    ids = np.zeros((view.size[1], view.size[0]), np.uint8)
    draw_scene(scene, view, Layers(ids=ids), states, t)
    return ids


def rgbd_frame(scene: Scene, cache: ViewCache, t: float, k: int,
               encoding: str = "mm") -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Colour BGR8, depth uint16 (mm or Kinect raw), person ids of the RGB-D camera at time t."""
    states = scene.people(t)
    layers = _layers(cache, True, True, False)
    draw_scene(scene, cache.view, layers, states, t)
    assert layers.color is not None and layers.depth is not None and layers.ids is not None
    color = layers.color
    if scene.dark:
        color = (color.astype(np.int16) * 0.12).astype(np.int16)
    color = np.clip(color.astype(np.int16) + cache.color_noise[k % NOISE_BANK], 0, 255).astype(np.uint8)
    z = layers.depth
    z = z + depth_sigma_m(z) * cache.depth_noise[k % NOISE_BANK]
    valid = (z > 0.4) & (z < 8.0)
    if encoding == "mm":
        depth = np.where(valid, np.round(z * 1000.0), 0).astype(np.uint16)
    else:
        m = KINECT
        raw = m.from_m(np.clip(z, 0.4, 8.0))
        depth = np.where(valid, np.clip(np.round(raw), 0, 2046), m.invalid_raw).astype(np.uint16)
    return color, depth, layers.ids


CENTIKELVIN = 0.01  # the simulated camera's radiometric model: °C = counts * 0.01 - 273.15
KELVIN_OFFSET_C = -ZERO_CELSIUS_K


def thermal_message(counts: np.ndarray) -> ThermalFrame:
    """Raw counts as the ThermalFrame the simulated camera publishes (its model: centikelvin)."""
    return ThermalFrame.kelvin(counts, CENTIKELVIN)


def thermal_frame(scene: Scene, cache: ViewCache, t: float, k: int) -> tuple[np.ndarray, np.ndarray]:
    """Raw counts (centikelvin, as a radiometric Lepton reports) and person ids at time t."""
    states = scene.people(t)
    layers = _layers(cache, False, False, True)
    draw_scene(scene, cache.view, layers, states, t)
    assert layers.temp is not None and layers.ids is not None
    temp = layers.temp + 0.04 * cache.depth_noise[k % NOISE_BANK]  # NETD about 40 mK
    counts = np.clip(np.round((temp - KELVIN_OFFSET_C) / CENTIKELVIN), 0, 65535).astype(np.uint16)
    return counts, layers.ids


def tof_frame(scene: Scene, cache: ViewCache, t: float, k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Range along each ray (m, NaN = none), amplitude, and person ids at time t."""
    states = scene.people(t)
    layers = _layers(cache, False, True, False)
    draw_scene(scene, cache.view, layers, states, t)
    assert layers.depth is not None and layers.ids is not None
    z = layers.depth
    # ToF cameras report range along the ray; noise grows roughly linearly with range.
    if cache.ray_scale is None:
        w, h = cache.view.size
        u, v = np.meshgrid(np.arange(w, dtype=np.float32), np.arange(h, dtype=np.float32))
        kk = cache.view.k
        cache.ray_scale = np.sqrt(1 + ((u - kk.cx) / kk.fx) ** 2 + ((v - kk.cy) / kk.fy) ** 2)
    rng_m = z * cache.ray_scale + (0.004 + 0.003 * z) * cache.depth_noise[k % NOISE_BANK]
    reflect = np.where(layers.ids > 0, 0.6, 0.4).astype(np.float32)
    amp = (reflect * 2000.0 / np.maximum(rng_m, 0.1) ** 2).astype(np.float32)
    depth = np.where((rng_m > 0.1) & (rng_m < 6.0), rng_m, np.nan).astype(np.float32)
    return depth, amp, layers.ids


# --- laser ----------------------------------------------------------------------------------

LEG_RADIUS_M = 0.06
LASER_ANGLES = np.deg2rad(np.arange(-90.0, 90.0 + 1e-9, 0.5))


def laser_scan(scene: Scene, t: float, rng: np.random.Generator, max_range: float = 10.0,
               angles: np.ndarray = LASER_ANGLES) -> np.ndarray:
    """A scan at ANGLES (rad, counter-clockwise from forward; default 180° in 0.5° steps): the
    room's walls, and each person's two legs as small circles; inf where nothing is in range."""
    ang = angles
    d = np.stack([np.cos(ang), np.sin(ang)], axis=1)
    room = scene.room
    with np.errstate(divide="ignore"):
        t_wall = np.where(d[:, 0] > 1e-9, room.wall_x / d[:, 0], np.inf)
        t_side = np.where(np.abs(d[:, 1]) > 1e-9, room.side_y / np.abs(d[:, 1]), np.inf)
    r = np.minimum(t_wall, t_side)
    centres = [c for s in scene.people(t) for c in leg_points(s, rig.LASER_HEIGHT_M)]
    if centres:
        c = np.asarray(centres)  # [L, 2]
        b = d @ c.T  # [A, L] projection of each centre on each ray
        disc = b**2 - (np.sum(c**2, axis=1)[None, :] - LEG_RADIUS_M**2)
        hit = np.where((disc >= 0) & (b > 0), b - np.sqrt(np.maximum(disc, 0)), np.inf)
        r = np.minimum(r, hit.min(axis=1))
    r = r + rng.normal(0, 0.01, r.shape)
    return np.where(r < max_range, r, np.inf).astype(np.float32)


# --- truth ----------------------------------------------------------------------------------


def _box(ids: np.ndarray, pid: int, count: int) -> tuple[float, float, float, float] | None:
    if count < 30:
        return None
    x, y, w, h = cv2.boundingRect((ids == pid).view(np.uint8))
    return (float(x), float(y), float(w), float(h))


def surface_point(s: PersonState) -> np.ndarray:
    """Where the ray from the RGB-D camera through the torso centre meets the body surface."""
    centre = rig.base_to_optical(torso_center(s))
    ray = centre / np.linalg.norm(centre)
    z_surface = centre[2] - TORSO_RADIUS * s.walker.height_m / 1.75
    return rig.optical_to_base(ray * (z_surface / ray[2]))


def unoccluded_pixels(scene: Scene, cache: ViewCache, t: float) -> dict[int, int]:
    """Pixels each person would cover in the view if nobody stood in front of them."""
    out = {}
    ids = np.zeros((cache.view.size[1], cache.view.size[0]), np.uint8)
    for s in scene.people(t):
        ids[:] = 0
        draw_people(cache.view, Layers(ids=ids), [s], scene.ambient_c)
        out[s.id] = int(np.count_nonzero(ids))
    return out


def truth(scene: Scene, t: float, rgb_ids: np.ndarray, thermal_ids: np.ndarray | None = None,
          tof_ids: np.ndarray | None = None, alone_px: dict[int, int] | None = None) -> SimTruth:
    people = []
    k = rig.RGB_INTRINSICS
    cam = np.array([0.0, 0.0, rig.CAMERA_HEIGHT_M])
    counts = {name: np.bincount(ids.ravel(), minlength=256) for name, ids in
              (("rgbd", rgb_ids), ("thermal", thermal_ids), ("tof", tof_ids)) if ids is not None}
    for s in scene.people(t):
        p = surface_point(s)
        boxes = {}
        for name, ids in (("rgbd", rgb_ids), ("thermal", thermal_ids), ("tof", tof_ids)):
            if ids is not None and (b := _box(ids, s.id, int(counts[name][s.id]))) is not None:
                boxes[name] = b
        opt = rig.base_to_optical(torso_center(s))
        u = k.fx * opt[0] / opt[2] + k.cx
        in_fov = opt[2] > 0.3 and 0 <= u < rig.RGB_SIZE[0]
        visible_px = int(counts["rgbd"][s.id])
        people.append(TruthPerson(
            id=s.id, distance_m=float(np.linalg.norm(p - cam)), position_m=vec3(p),
            temperature_c=s.walker.skin_c, velocity_mps=(float(s.velocity[0]), float(s.velocity[1])),
            visible=bool(in_fov and visible_px >= 150), boxes=boxes,
            visible_fraction=min(1.0, visible_px / alone_px[s.id]) if alone_px and alone_px.get(s.id) else 0.0,
        ))
    return SimTruth(scenario=scene.cfg.scenario, people=people, calibrations=rig.calibrations())
