"""Rasterising the scene for one sensor view: colour, depth, temperature and person ids.

People are capsules drawn far to near (painter's order) with OpenCV's drawing calls, which keeps
a frame to a few hundred vectorised calls. The thermal view draws the same capsules through the
rig's true thermal model (:mod:`service.fusion.thermal_model`), so registration has an exact answer.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from drivers.sim import rig
from drivers.sim.body import Capsule, body_capsules
from drivers.sim.scene import PersonState, Room, Scene, Target
from schemas.messages import Intrinsics
from service.fusion.thermal_model import ThermalModel

SHIFT = 4  # sub-pixel bits for OpenCV drawing
ONE = 1 << SHIFT

FLOOR, WALL, SIDE, CEILING, RADIATOR, WINDOW = 1, 2, 3, 4, 5, 6


@dataclass(frozen=True)
class View:
    """A camera: its pinhole intrinsics, image size, and for the thermal view the rig model."""

    name: str
    size: tuple[int, int]  # width, height
    k: Intrinsics
    thermal: ThermalModel | None = None  # when set, pixels are thermal pixels of this model

    def project(self, p_opt: np.ndarray) -> np.ndarray:
        """[N, 3] optical-frame points (RGB camera) to [N, 2] pixels of this view."""
        z = np.maximum(p_opt[:, 2], 1e-3)
        uv = np.stack([self.k.fx * p_opt[:, 0] / z + self.k.cx, self.k.fy * p_opt[:, 1] / z + self.k.cy], axis=1)
        if self.thermal is not None:
            uv = self.thermal.rgb_to_thermal(uv, z)
        return uv

    @property
    def px_per_m_at_1m(self) -> float:
        f = self.k.fx
        return f / self.thermal.magnification if self.thermal is not None else f


def rgb_view() -> View:
    return View("rgbd", rig.RGB_SIZE, rig.RGB_INTRINSICS)


def thermal_view() -> View:
    return View("thermal", rig.THERMAL_SIZE, rig.RGB_INTRINSICS, rig.THERMAL_MODEL)


def tof_view() -> View:
    return View("tof", rig.TOF_SIZE, rig.TOF_INTRINSICS)


# --- the room -------------------------------------------------------------------------------


def _rays(u: np.ndarray, v: np.ndarray, k: Intrinsics) -> tuple[np.ndarray, np.ndarray]:
    """Base-frame ray direction components (dy, dz) per pixel, for dx = 1 (dx is optical z)."""
    return -(u - k.cx) / k.fx, -(v - k.cy) / k.fy


def room_hits(u: np.ndarray, v: np.ndarray, k: Intrinsics, room: Room) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Optical depth, hit y, hit z and surface label of each pixel's ray (RGB-camera pixels)."""
    dy, dz = _rays(u, v, k)
    h = rig.CAMERA_HEIGHT_M
    big = np.float64(1e9)
    with np.errstate(divide="ignore", invalid="ignore"):
        t_floor = np.where(dz < -1e-9, h / -dz, big)
        t_ceil = np.where(dz > 1e-9, (2.8 - h) / dz, big)
        t_side = np.where(np.abs(dy) > 1e-9, room.side_y / np.abs(dy), big)
    t_wall = np.full_like(dy, room.wall_x)
    stack = np.stack([t_floor, t_wall, t_side, t_ceil])
    label = np.argmin(stack, axis=0) + 1
    t = np.min(stack, axis=0)
    y, z = t * dy, h + t * dz
    on_wall = label == WALL
    for lab, (y0, y1, z0, z1) in ((RADIATOR, room.radiator), (WINDOW, room.window)):
        label = np.where(on_wall & (y >= y0) & (y <= y1) & (z >= z0) & (z <= z1), lab, label)
    return t, y, z, label


def room_color(t: np.ndarray, y: np.ndarray, z: np.ndarray, label: np.ndarray, seed: int) -> np.ndarray:
    x = t  # optical depth equals the base-frame x of the hit (dx = 1)
    out = np.zeros(label.shape + (3,), np.float32)
    checker = ((np.floor(x / 0.6) + np.floor(y / 0.6)) % 2)[..., None]
    out = np.where((label == FLOOR)[..., None], np.array([60, 95, 130]) + checker * np.array([25, 30, 30]), out)
    shade = np.clip(0.75 + 0.12 * z, 0.7, 1.05)[..., None]
    out = np.where((label == WALL)[..., None], np.array([185, 205, 215]) * shade, out)
    out = np.where((label == SIDE)[..., None], np.array([170, 190, 175]) * shade, out)
    out = np.where((label == CEILING)[..., None], np.array([225, 225, 225]), out)
    fins = ((np.floor(y / 0.06) % 2) * 40)[..., None]
    out = np.where((label == RADIATOR)[..., None], np.array([235, 235, 235]) - fins, out)
    out = np.where((label == WINDOW)[..., None], np.array([245, 215, 170]), out)
    rng = np.random.default_rng(seed)
    tex = cv2.GaussianBlur(rng.normal(0, 1, label.shape).astype(np.float32), (0, 0), 1.5)
    out = out * (1 + 0.08 * tex[..., None])
    return np.clip(out, 0, 255).astype(np.uint8)


def room_temperature(label: np.ndarray, z: np.ndarray, scene: Scene) -> np.ndarray:
    amb = scene.ambient_c
    temp = np.full(label.shape, amb, np.float32)
    temp[label == FLOOR] = amb - 1.0
    temp[label == CEILING] = amb + 1.0
    temp[label == RADIATOR] = scene.room.radiator_c
    temp[label == WINDOW] = scene.room.window_c
    return temp


@dataclass
class Background:
    color: np.ndarray | None
    depth: np.ndarray  # optical depth, m (float32)
    temp: np.ndarray | None


def background(view: View, scene: Scene, with_color: bool, with_temp: bool) -> Background:
    w, h = view.size
    u, v = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
    if view.thermal is not None:
        # Thermal pixel -> RGB pixel depends on the depth seen there: iterate to a fixed point.
        th = np.stack([u.ravel(), v.ravel()], axis=1)
        d = np.full(th.shape[0], 3.0)
        for _ in range(6):
            p = view.thermal.thermal_to_rgb(th, d)
            d, _, _, _ = room_hits(p[:, 0], p[:, 1], view.k, scene.room)
        ru, rv = p[:, 0].reshape(h, w), p[:, 1].reshape(h, w)
    else:
        ru, rv = u, v
    t, y, z, label = room_hits(ru, rv, view.k, scene.room)
    color = room_color(t, y, z, label, scene.cfg.seed) if with_color else None
    temp = room_temperature(label, z, scene) if with_temp else None
    return Background(color, t.astype(np.float32), temp)


# --- people ---------------------------------------------------------------------------------

# Share of (skin - ambient) each part shows. All exposed skin reads the person's skin temperature,
# so "the warmest exposed skin" is well defined from any side (the face, or the neck and hands).
PART_TEMP = {"face": 1.0, "skin": 1.0, "hair": 0.5, "shirt": 0.42, "pants": 0.33, "shoe": 0.15}


def part_temperature(c: Capsule, people: dict[int, PersonState], ambient: float) -> float:
    skin = people[c.person].walker.skin_c
    return ambient + PART_TEMP[c.part] * (skin - ambient)


def part_color(c: Capsule, people: dict[int, PersonState]) -> tuple[int, int, int]:
    w = people[c.person].walker
    return {"face": w.skin_bgr, "skin": w.skin_bgr, "hair": w.hair_bgr, "shirt": w.shirt_bgr,
            "pants": w.pants_bgr, "shoe": (35, 35, 40)}[c.part]


@dataclass
class Layers:
    color: np.ndarray | None = None
    depth: np.ndarray | None = None  # optical depth, float32 m
    temp: np.ndarray | None = None  # °C, float32
    ids: np.ndarray | None = None  # walker id per pixel, uint8 (0 = no person)


def _pt(p: np.ndarray) -> tuple[int, int]:
    return int(round(p[0] * ONE)), int(round(p[1] * ONE))


def draw_people(view: View, layers: Layers, states: list[PersonState], ambient: float,
                glass_x: float | None = None, glass_y: tuple[float, float] = (0, 0), glass_c: float = 0.0,
                target: Target | None = None) -> None:
    """Draw everyone far to near; a glass pane or the target board, when present, in depth order.

    All capsule end points are projected in one vectorised call; the loop only issues draw calls.
    """
    people = {s.id: s for s in states}
    caps = [c for s in states for c in body_capsules(s)]
    items: list[tuple[float, int]] = []  # (sort depth, capsule index or -1 glass / -2 target)
    if caps:
        ends = rig.base_to_optical(np.array([[c.p0, c.p1] for c in caps]))  # [N, 2, 3]
        radius = np.array([c.radius_m for c in caps])
        z = np.maximum(ends[:, :, 2].mean(axis=1), 0.15)
        uv = view.project(ends.reshape(-1, 3)).reshape(-1, 2, 2)
        rpx = radius * view.px_per_m_at_1m / z
        fixed = np.round(uv * ONE).astype(np.int64)
        depth = z - radius
        keep = ends[:, :, 2].max(axis=1) >= 0.15
        items = [(float(depth[i]), int(i)) for i in np.flatnonzero(keep)]
    if glass_x is not None:
        items.append((glass_x, -1))
    if target is not None:
        items.append((target.distance_m, -2))
    items.sort(key=lambda it: -it[0])
    for d, i in items:
        if i == -1:
            _draw_glass(view, layers, glass_x, glass_y, glass_c)  # type: ignore[arg-type]
        elif i == -2:
            draw_target(view, layers, target)  # type: ignore[arg-type]
        else:
            c = caps[i]
            w = people[c.person].walker
            a = (int(fixed[i, 0, 0]), int(fixed[i, 0, 1]))
            b = (int(fixed[i, 1, 0]), int(fixed[i, 1, 1]))
            _draw_capsule(layers, c, a, b, uv[i], float(rpx[i]), d, part_color(c, people),
                          part_temperature(c, people, ambient), w.stripes)


def _draw_capsule(layers: Layers, c: Capsule, a: tuple[int, int], b: tuple[int, int], uv: np.ndarray, r: float,
                  depth: float, color: tuple[int, int, int], temp: float, striped: bool) -> None:
    thick = max(1, int(round(2 * r)))
    if layers.color is not None:
        # Three concentric strokes shade the limb like a lit cylinder.
        for scale, frac in ((0.55, 1.0), (0.8, 0.72), (1.0, 0.42)):
            col = (int(color[0] * scale), int(color[1] * scale), int(color[2] * scale))
            cv2.line(layers.color, a, b, col, max(1, int(round(thick * frac))), cv2.LINE_AA, SHIFT)
        if striped and c.part == "shirt" and c.radius_m > 0.1:
            axis = uv[1] - uv[0]
            n = np.array([-axis[1], axis[0]]) / max(float(np.hypot(*axis)), 1e-6)
            dark = (int(color[0] * 0.45), int(color[1] * 0.45), int(color[2] * 0.45))
            for s in (0.15, 0.38, 0.62, 0.85):
                m = uv[0] + axis * s
                cv2.line(layers.color, _pt(m - n * r * 0.9), _pt(m + n * r * 0.9), dark, max(1, int(r * 0.25)),
                         cv2.LINE_AA, SHIFT)
    if layers.depth is not None:
        cv2.line(layers.depth, a, b, depth, thick, cv2.LINE_8, SHIFT)
    if layers.temp is not None:
        cv2.line(layers.temp, a, b, temp, thick, cv2.LINE_8, SHIFT)
    if layers.ids is not None:
        cv2.line(layers.ids, a, b, int(c.person), thick, cv2.LINE_8, SHIFT)


def _poly(view: View, corners_base: np.ndarray) -> np.ndarray:
    uv = view.project(rig.base_to_optical(corners_base))
    return np.round(uv * ONE).astype(np.int32)


def _draw_glass(view: View, layers: Layers, x: float, ys: tuple[float, float], temp: float) -> None:
    """Glass: clear to light (a faint tint), opaque to far infrared (reads its own temperature)."""
    corners = np.array([[x, ys[0], 0.0], [x, ys[1], 0.0], [x, ys[1], 2.3], [x, ys[0], 2.3]])
    poly = _poly(view, corners)
    if layers.color is not None:
        mask = np.zeros(layers.color.shape[:2], np.uint8)
        cv2.fillConvexPoly(mask, poly, 255, cv2.LINE_8, SHIFT)
        tinted = cv2.addWeighted(layers.color, 0.88, np.full_like(layers.color, (210, 200, 190)), 0.12, 0)
        np.copyto(layers.color, tinted, where=mask[..., None] > 0)
    if layers.temp is not None:
        cv2.fillConvexPoly(layers.temp, poly, float(temp), cv2.LINE_8, SHIFT)
    if layers.ids is not None and view.thermal is not None:
        cv2.fillConvexPoly(layers.ids, poly, 0, cv2.LINE_8, SHIFT)  # hidden from the thermal camera only


def draw_target(view: View, layers: Layers, tg: Target) -> None:
    """The calibration board: white, two black circles, a hot bulb at each centre."""
    x = tg.distance_m
    half_w, half_h = 0.32, 0.22
    ct, st = np.cos(tg.tilt_rad), np.sin(tg.tilt_rad)

    def board(dy: float, dz: float) -> np.ndarray:
        # tilt rotates the board in its own plane (about the x axis)
        return np.array([x, tg.center_y + ct * dy - st * dz, tg.center_z + st * dy + ct * dz])

    corners = np.array([board(-half_w, -half_h), board(half_w, -half_h), board(half_w, half_h), board(-half_w, half_h)])
    poly = _poly(view, corners)
    ambient_board = None
    if layers.color is not None:
        cv2.fillConvexPoly(layers.color, poly, (235, 235, 235), cv2.LINE_AA, SHIFT)
    if layers.depth is not None:
        cv2.fillConvexPoly(layers.depth, poly, float(x), cv2.LINE_8, SHIFT)
    if layers.temp is not None:
        ambient_board = float(np.median(layers.temp))
        cv2.fillConvexPoly(layers.temp, poly, ambient_board, cv2.LINE_8, SHIFT)
    for side in (-1.0, 1.0):
        centre = board(side * tg.spacing_m / 2, 0.0)
        uv = view.project(rig.base_to_optical(centre[None]))[0]
        r = tg.radius_m * view.px_per_m_at_1m / x
        if layers.color is not None:
            cv2.circle(layers.color, _pt(uv), int(round(r * ONE)), (20, 20, 20), -1, cv2.LINE_AA, SHIFT)
        if layers.temp is not None:
            # the bulb heats a small disc, hottest at its centre
            cv2.circle(layers.temp, _pt(uv), int(round(max(r * 0.35, 1.5) * ONE)), tg.bulb_c, -1, cv2.LINE_8, SHIFT)
            cv2.circle(layers.temp, _pt(uv), int(round(max(r * 0.2, 1.0) * ONE)), tg.bulb_c + 10, -1, cv2.LINE_8, SHIFT)
