"""fusewatch messages -> Foxglove schemas (plain functions; foxglove-sdk is an optional extra)."""

from __future__ import annotations

import math
from typing import Any

from schemas import FusedFrame, LaserScan, People, RadarTargets


def _fx() -> Any:
    try:
        import foxglove.messages as fm
    except ImportError:  # pragma: no cover - the extra is installed with the tests
        from service.errors import FusewatchError

        raise FusewatchError("Foxglove support needs foxglove-sdk: pip install 'fusewatch[foxglove]'") from None
    return fm


def timestamp(stamp_ns: int) -> Any:
    fm = _fx()
    return fm.Timestamp(sec=stamp_ns // 1_000_000_000, nsec=stamp_ns % 1_000_000_000)


def fused_image(f: FusedFrame, people: People | None, stamp_ns: int) -> Any:
    from service.dash.state import render_fused

    return _fx().CompressedImage(timestamp=timestamp(stamp_ns), frame_id="camera", data=render_fused(f, people) or b"",
                                 format="jpeg")


def people_scene(p: People, stamp_ns: int) -> Any:
    """Each person a sphere at their position, an arrow along their velocity, and a label."""
    fm = _fx()
    entities = []
    for person in p.people:
        if person.position_m is None:
            continue
        x, y, z = person.position_m
        pos = fm.Vector3(x=x, y=y, z=z)
        spheres = [fm.SpherePrimitive(pose=fm.Pose(position=pos, orientation=fm.Quaternion(w=1.0)),
                                      size=fm.Vector3(x=0.4, y=0.4, z=0.4), color=fm.Color(r=0.3, g=0.9, b=0.3, a=0.8))]
        arrows = []
        if person.velocity_mps and person.speed_mps and person.speed_mps > 0.05:
            yaw = math.atan2(person.velocity_mps[1], person.velocity_mps[0])
            q = fm.Quaternion(z=math.sin(yaw / 2), w=math.cos(yaw / 2))
            arrows.append(fm.ArrowPrimitive(pose=fm.Pose(position=pos, orientation=q), shaft_length=person.speed_mps,
                                            shaft_diameter=0.05, head_length=0.15, head_diameter=0.12,
                                            color=fm.Color(r=1.0, g=0.85, b=0.3, a=1.0)))
        label = f"#{person.id}"
        if person.temperature_c is not None:
            label += f" {person.temperature_c:.1f}°C"
        pose = fm.Pose(position=fm.Vector3(x=x, y=y, z=z + 0.5), orientation=fm.Quaternion(w=1.0))
        texts = [fm.TextPrimitive(pose=pose, billboard=True, font_size=14, scale_invariant=True,
                                  color=fm.Color(r=1, g=1, b=1, a=1), text=label)]
        entities.append(fm.SceneEntity(timestamp=timestamp(stamp_ns), frame_id="base", id=f"person-{person.id}",
                                       lifetime=fm.Duration(sec=0, nsec=500_000_000), spheres=spheres, arrows=arrows,
                                       texts=texts))
    return fm.SceneUpdate(entities=entities)


def radar_scene(r: RadarTargets, stamp_ns: int) -> Any:
    fm = _fx()
    spheres = [fm.SpherePrimitive(pose=fm.Pose(position=fm.Vector3(x=t.base_xyz_m[0], y=t.base_xyz_m[1], z=t.base_xyz_m[2]),
                                               orientation=fm.Quaternion(w=1.0)),
                                  size=fm.Vector3(x=0.15, y=0.15, z=0.15), color=fm.Color(r=0.8, g=0.4, b=1.0, a=0.9))
               for t in r.targets if t.base_xyz_m is not None]
    return fm.SceneUpdate(entities=[fm.SceneEntity(timestamp=timestamp(stamp_ns), frame_id="base", id="radar",
                                                   lifetime=fm.Duration(sec=0, nsec=200_000_000), spheres=spheres)])


def laser(s: LaserScan, stamp_ns: int) -> Any:
    fm = _fx()
    n = s.ranges_m.shape[0]
    ranges = [float(v) if math.isfinite(v) else 0.0 for v in s.ranges_m.tolist()]
    return fm.LaserScan(timestamp=timestamp(stamp_ns), frame_id="laser",
                        pose=fm.Pose(position=fm.Vector3(x=0, y=0, z=0.3), orientation=fm.Quaternion(w=1.0)),
                        start_angle=s.angle_min_rad, end_angle=s.angle_min_rad + s.angle_increment_rad * (n - 1), ranges=ranges)
