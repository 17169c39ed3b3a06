"""A simulated outdoor scene for the terrain rig, with labels: sky, vegetation (green and dry),
pavement, asphalt, walls, a red-absorbing painted object (it fools MNDVI), and people walking
around the robot.

The world is drawn once as a panorama about the robot (bearing x elevation); an ordinary camera
sees a window of it, an omnidirectional camera sees it through its mirror (the parabolic model of
service/terrain/omni.py, inverted). By day vegetation is cooler than pavement and the sky is
coldest (the paper's Fig. 7); the scene's ambient temperature and layout vary with the seed.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from drivers.sim.render import Layers, View, draw_people
from drivers.sim.scene import HAIR, PANTS, SHIRTS, SKINS, STRIDE_M, PersonState, Walker
from schemas.messages import Intrinsics
from service.terrain.omni import ParabolicMirror

# labels, one place
SKY, VEGETATION, DRY_VEGETATION, PAVEMENT, ASPHALT, WALL, PAINT, PERSON = range(8)
LABEL_NAMES = ("sky", "vegetation", "dry_vegetation", "pavement", "asphalt", "wall", "paint", "person")
VEGETATION_LABELS = (VEGETATION, DRY_VEGETATION)
# what each material looks like: BGR and its temperature above ambient by day (sky: absolute)
LOOKS = {
    SKY: ((235, 205, 160), None),
    VEGETATION: ((45, 125, 50), 1.0),
    DRY_VEGETATION: ((55, 135, 80), 2.0),
    PAVEMENT: ((150, 150, 155), 13.0),
    ASPHALT: ((55, 55, 60), 19.0),
    WALL: ((70, 85, 150), 8.0),
    PAINT: ((160, 150, 35), 16.0),
    PERSON: ((90, 80, 140), 11.0),  # a placeholder for the tables: people are drawn by the body renderer
}
SKY_C = -25.0
TOP_DEG, BOTTOM_DEG = 40.0, -70.0  # the world panorama's elevation span
CAMERA_HEIGHT_M = 1.0


@dataclass(frozen=True)
class TerrainPerson:
    id: int
    bearing0_rad: float
    omega_radps: float  # walks around the robot at this angular rate
    distance_m: float
    walker: Walker  # their looks (the indoor scene's people, drawn by the same renderer)


@dataclass
class TerrainWorld:
    labels: np.ndarray  # uint8 [rows, cols], people not drawn
    bgr: np.ndarray  # uint8 [rows, cols, 3]
    celsius: np.ndarray  # float32 [rows, cols]
    people: list[TerrainPerson]
    ambient_c: float

    @property
    def shape(self) -> tuple[int, int]:
        return int(self.labels.shape[0]), int(self.labels.shape[1])

    def elevation_of_row(self, row: np.ndarray) -> np.ndarray:
        return np.asarray(np.deg2rad(TOP_DEG + (BOTTOM_DEG - TOP_DEG) * np.asarray(row, float) / (self.shape[0] - 1)))

    def row_of_elevation(self, el: np.ndarray) -> np.ndarray:
        return np.asarray((np.rad2deg(el) - TOP_DEG) / (BOTTOM_DEG - TOP_DEG) * (self.shape[0] - 1))


def _blobs(rng: np.random.Generator, shape: tuple[int, int], scale: int, share: float) -> np.ndarray:
    """Smooth random regions covering about ``share`` of the image (wrapping in bearing)."""
    h, w = max(shape[0] // scale, 2), max(shape[1] // scale, 2)
    small = rng.random((h, w)).astype(np.float32)
    padded = np.concatenate([small[:, -2:], small, small[:, :2]], axis=1)  # periodic in bearing
    big = cv2.resize(padded, (shape[1] * (w + 4) // w, shape[0]), interpolation=cv2.INTER_CUBIC)
    x0 = shape[1] * 2 // w
    field = cv2.GaussianBlur(big, (0, 0), scale / 2)[:, x0:x0 + shape[1]]
    return np.asarray(field > np.quantile(field, 1 - share))


def build_world(seed: int, rows: int = 440, cols: int = 1440, people: int = 3) -> TerrainWorld:
    rng = np.random.default_rng(seed)
    labels = np.full((rows, cols), SKY, np.uint8)
    el = np.deg2rad(np.linspace(TOP_DEG, BOTTOM_DEG, rows))
    horizon = int(np.argmin(np.abs(el)))
    ground = np.zeros((rows, cols), bool)
    ground[horizon:] = True
    labels[ground] = PAVEMENT
    g = (rows - horizon, cols)
    grass = _blobs(rng, g, 40, rng.uniform(0.3, 0.45))
    dry = _blobs(rng, g, 30, 0.25) & grass
    asphalt = _blobs(rng, g, 50, 0.12) & ~grass
    sub = labels[horizon:]
    sub[grass] = VEGETATION
    sub[dry] = DRY_VEGETATION
    sub[asphalt] = ASPHALT
    # above the horizon: bushes and trees, walls, and one painted object standing on the ground
    deg = cols / 360.0
    for _ in range(rng.integers(3, 6)):  # bushes / trees
        c, w, h = rng.uniform(0, 360), rng.uniform(10, 35), rng.uniform(4, 22)
        cv2.ellipse(labels, (int(c * deg), horizon), (int(w * deg / 2), int(h * rows / (TOP_DEG - BOTTOM_DEG))), 0, 180, 360,
                    VEGETATION, -1)
    for _ in range(rng.integers(1, 3)):  # walls
        c, w, h = rng.uniform(0, 360), rng.uniform(20, 45), rng.uniform(8, 20)
        x0 = int((c - w / 2) * deg)
        cv2.rectangle(labels, (x0, horizon - int(h * rows / (TOP_DEG - BOTTOM_DEG))), (int(x0 + w * deg), horizon + 2), WALL,
                      -1)
    c, w = rng.uniform(0, 360), rng.uniform(12, 20)
    x0 = int((c - w / 2) * deg)
    cv2.rectangle(labels, (x0, horizon - int(6 * rows / (TOP_DEG - BOTTOM_DEG))), (int(x0 + w * deg), horizon + int(
        9 * rows / (TOP_DEG - BOTTOM_DEG))), PAINT, -1)
    labels = np.asarray(np.roll(labels, int(rng.integers(0, cols)), axis=1))  # the layout's edge at a random bearing
    ambient = float(rng.uniform(14.0, 28.0))
    bgr, celsius = appearance(labels, ambient, rng)
    walkers = []
    for i in range(people):  # spread around the robot, each walking round it
        looks = Walker(id=i + 1, start=(0.0, 0.0), end=(1.0, 0.0), speed_mps=1.0, pause_s=0.0, phase_s=0.0,
                       height_m=float(rng.uniform(1.6, 1.9)), skin_c=float(rng.uniform(32.0, 35.5)),
                       shirt_bgr=SHIRTS[int(rng.integers(len(SHIRTS)))], pants_bgr=PANTS[int(rng.integers(len(PANTS)))],
                       skin_bgr=SKINS[int(rng.integers(len(SKINS)))], hair_bgr=HAIR[int(rng.integers(len(HAIR)))],
                       stripes=bool(rng.integers(2)))
        bearing0 = 2 * np.pi * (i + rng.uniform(0.1, 0.9)) / max(people, 1)
        walkers.append(TerrainPerson(i + 1, float(bearing0), float(rng.choice([-1, 1]) * rng.uniform(0.05, 0.12)),
                                     float(rng.uniform(3.0, 6.0)), looks))
    return TerrainWorld(labels, bgr, celsius, walkers, ambient)


def appearance(labels: np.ndarray, ambient_c: float, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Colour and temperature per label, with texture (per-pixel noise and slow shading)."""
    lut_bgr = np.array([LOOKS[i][0] for i in range(len(LOOKS))], np.float32)
    lut_c = np.array([SKY_C if LOOKS[i][1] is None else ambient_c + float(LOOKS[i][1] or 0.0) for i in range(len(LOOKS))],
                     np.float32)
    shade = cv2.GaussianBlur(rng.normal(0, 1, labels.shape).astype(np.float32), (0, 0), 12) * 6
    bgr = lut_bgr[labels] + rng.normal(0, 10, labels.shape + (3,)).astype(np.float32) + shade[..., None] * 3
    celsius = lut_c[labels] + rng.normal(0, 0.8, labels.shape).astype(np.float32) + shade * 0.8
    return np.clip(bgr, 0, 255).astype(np.uint8), celsius.astype(np.float32)


def person_boxes(world: TerrainWorld, t: float) -> list[tuple[int, float, tuple[float, float, float, float]]]:
    """(id, bearing, box [x, y, w, h] in world-panorama pixels) of each person at time t."""
    rows, cols = world.shape
    out = []
    for p in world.people:
        b = float(np.mod(p.bearing0_rad + p.omega_radps * t, 2 * np.pi))
        top = world.row_of_elevation(np.arctan2(1.75 - CAMERA_HEIGHT_M, p.distance_m))
        bottom = world.row_of_elevation(np.arctan2(-CAMERA_HEIGHT_M, p.distance_m))
        half = np.rad2deg(np.arctan2(0.28, p.distance_m)) * cols / 360.0
        cx = b / (2 * np.pi) * cols
        out.append((p.id, b, (cx - half, float(top), 2 * half, float(bottom - top))))
    return out


SPRITE_COLS = 96  # a person is drawn on a strip this wide, then pasted at their bearing


def frame(world: TerrainWorld, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The world panorama at time t with its people drawn in: (bgr, celsius, labels).

    Each person is drawn by the indoor scene's body renderer through a pinhole strip with the
    panorama's own angular resolution, looking along their bearing (a narrow strip: pinhole and
    cylinder agree), then pasted in, wrapping across 0/360."""
    bgr, celsius, labels = world.bgr.copy(), world.celsius.copy(), world.labels.copy()
    rows, cols = world.shape
    k = Intrinsics(fx=cols / (2 * np.pi), fy=(rows - 1) / np.deg2rad(TOP_DEG - BOTTOM_DEG), cx=SPRITE_COLS / 2,
                   cy=float(world.row_of_elevation(np.array(0.0))))
    view = View("terrain", (SPRITE_COLS, rows), k)
    for p in sorted(world.people, key=lambda q: -q.distance_m):  # far to near
        b = float(np.mod(p.bearing0_rad + p.omega_radps * t, 2 * np.pi))
        walked = abs(p.omega_radps) * p.distance_m * t
        state = PersonState(p.id, np.array([p.distance_m, 0.0]), np.array([0.0, np.sign(p.omega_radps) * 1.0]),
                            float(np.sign(p.omega_radps) * np.pi / 2), float(2 * np.pi * walked / STRIDE_M), p.walker)
        layers = Layers(color=np.zeros((rows, SPRITE_COLS, 3), np.uint8), temp=np.zeros((rows, SPRITE_COLS), np.float32),
                        ids=np.zeros((rows, SPRITE_COLS), np.uint8))
        draw_people(view, layers, [state], world.ambient_c)
        assert layers.ids is not None and layers.color is not None and layers.temp is not None
        on = layers.ids > 0
        ys, xs = np.nonzero(on)
        # bearing grows with the column; the strip's left is the person's left (+y), at a lower bearing
        dst = np.mod(np.round(b / (2 * np.pi) * cols).astype(int) - SPRITE_COLS // 2 + (SPRITE_COLS - 1 - xs), cols)
        bgr[ys, dst] = layers.color[ys, xs]
        celsius[ys, dst] = layers.temp[ys, xs]
        labels[ys, dst] = PERSON
    return bgr, celsius, labels


def window(image: np.ndarray, centre_deg: float, fov_deg: float, size: tuple[int, int], world_rows: int,
           interpolation: int = cv2.INTER_LINEAR) -> np.ndarray:
    """An ordinary camera's view: ``fov_deg`` of bearing about ``centre_deg``, from 10 deg above the
    horizon down, resized to ``size`` (w, h) (a cylindrical view: close to a pinhole for a
    narrow field)."""
    cols = image.shape[1]
    w_px = int(fov_deg / 360 * cols)
    x0 = int((centre_deg - fov_deg / 2) / 360 * cols)
    idx = np.mod(np.arange(x0, x0 + w_px), cols)
    el_per_row = (TOP_DEG - BOTTOM_DEG) / (world_rows - 1)
    top = int((TOP_DEG - 10) / el_per_row)
    rows_px = int(w_px * size[1] / size[0])
    crop = image[top:top + rows_px][:, idx]
    return np.asarray(cv2.resize(crop, size, interpolation=interpolation))


def mirror_maps(world_shape: tuple[int, int], mirror: ParabolicMirror, size: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """cv2.remap maps that render the world panorama as the mirror image of ``size`` (w, h): each
    image pixel's radius gives its elevation (eqs. 3-4), its angle its bearing (eq. 2)."""
    rows, cols = world_shape
    xs, ys = np.meshgrid(np.arange(size[0], dtype=np.float64), np.arange(size[1], dtype=np.float64))
    dx, dy = xs - mirror.centre[0], ys - mirror.centre[1]
    r = np.hypot(dx, dy)
    el = mirror.pitch(r) - np.pi / 2
    bearing = np.mod(np.arctan2(dx, dy), 2 * np.pi)
    mx = bearing / (2 * np.pi) * cols
    my = (np.rad2deg(el) - TOP_DEG) / (BOTTOM_DEG - TOP_DEG) * (rows - 1)
    outside = (r < mirror.inner_px) | (r > mirror.outer_px)
    mx[outside], my[outside] = -1, -1
    return mx.astype(np.float32), my.astype(np.float32)


def through_mirror(image: np.ndarray, maps: tuple[np.ndarray, np.ndarray], interpolation: int = cv2.INTER_LINEAR) -> np.ndarray:
    """The world panorama seen in the mirror (black outside the ring); wraps across 0/360."""
    wrapped = np.concatenate([image, image[:, :2]], axis=1)  # so bilinear reads across the seam
    return np.asarray(cv2.remap(wrapped, maps[0], maps[1], interpolation, borderMode=cv2.BORDER_CONSTANT))
