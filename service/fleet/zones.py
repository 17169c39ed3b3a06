"""Zones of the map: who is in each, and who entered or left since the last look."""

from __future__ import annotations

import numpy as np

from service.config.fleet import Zone


class Zones:
    def __init__(self, zones: list[Zone]) -> None:
        self.names = [z.name for z in zones]
        self._polygons = []
        if zones:
            from shapely import Polygon, prepare

            for z in zones:
                poly = Polygon(z.polygon)
                prepare(poly)  # many point tests against one polygon
                self._polygons.append(poly)
        self._inside: set[tuple[int, str]] = set()  # (person, zone) at the last look

    def inside(self, xy: np.ndarray) -> np.ndarray:
        """[people, zones] booleans: person i is in zone j (on the border counts as in)."""
        out = np.zeros((len(xy), len(self.names)), bool)
        if len(xy) and self._polygons:
            from shapely import intersects_xy

            for j, poly in enumerate(self._polygons):
                out[:, j] = intersects_xy(poly, xy[:, 0], xy[:, 1])
        return out

    def look(self, ids: list[int], xy: np.ndarray) -> tuple[dict[int, list[str]], list[tuple[int, str, str]]]:
        """Each person's zones now, and the (person, zone, 'entered' | 'left') since the last look:
        someone who is no longer there at all has left every zone they were in."""
        inside = self.inside(xy)
        now = {(pid, self.names[j]) for i, pid in enumerate(ids) for j in np.flatnonzero(inside[i])}
        events = [(p, z, "entered") for p, z in sorted(now - self._inside)]
        events += [(p, z, "left") for p, z in sorted(self._inside - now)]
        self._inside = now
        zones: dict[int, list[str]] = {}
        for p, z in sorted(now):
            zones.setdefault(p, []).append(z)
        return zones, events

    def counts(self) -> dict[str, int]:
        """People in each zone at the last look."""
        return {name: sum(1 for _, z in self._inside if z == name) for name in self.names}
