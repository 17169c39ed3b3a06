"""The dashboard's graph view: the robot's processes and the keys between them, from the
configuration it serves on ``q/config`` (service/graph.py), with each edge's live rate and drops
as the reading process's health reports them."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from pydantic import ValidationError

from schemas import Health
from service.config import FusewatchConfig
from service.graph import Graph, build_graph


def graph_of(config_doc: Mapping[str, Any]) -> Graph | None:
    """The graph of a robot's running configuration (None when it does not validate here: a
    robot on another version, say)."""
    try:
        return build_graph(FusewatchConfig.model_validate(dict(config_doc)))
    except (ValidationError, ValueError):
        return None


def live_graph(g: Graph, health: Mapping[str, Health], ages_s: Mapping[str, float]) -> dict[str, Any]:
    """Nodes (with whether each process is heard from) and edges (with the reader's input rate,
    drops and bad messages on the key) as the page draws them."""
    def heard(name: str) -> bool:
        h = health.get(name)
        return h is not None and h.alive and ages_s.get(name, 1e9) < 3.0

    def reading(reader: str, key: str) -> dict[str, float | int | None]:
        h = health.get(reader)
        if h is None:
            return {"rate_hz": None, "drops": None, "bad": None}
        return {"rate_hz": round(h.rates_in_hz.get(key, 0.0), 1), "drops": h.drops.get(key, 0),
                "bad": h.decode_errors.get(key, 0)}

    return {
        "nodes": [{"name": n.name, "kind": n.kind, "group": n.group, "heard": heard(n.name)} for n in g.nodes],
        "edges": [{"producer": e.producer, "reader": e.reader, "key": e.key, **reading(e.reader, e.key)}
                  for e in g.edges],
        "outputs": [{"producer": n.name, "key": k,
                     "rate_hz": round(health[n.name].rates_out_hz.get(k, 0.0), 1) if n.name in health else None}
                    for n, k in g.unread()],
    }
