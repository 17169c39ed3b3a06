"""``fusewatch status``: the latest health of every process, as a table or JSON lines."""

from __future__ import annotations

import json
import time

from schemas import Health
from schemas.codec import to_jsonable
from service import keys
from service.bus import Bus


def collect(bus: Bus, robot: str, wait_s: float) -> dict[str, Health]:
    """Listen to ``health/*`` for ``wait_s`` seconds (health comes at 1 Hz); latest per key."""
    bus.subscribe(f"fusewatch/{robot}/health/*", Health, depth=256, absolute=True)
    latest: dict[str, Health] = {}
    deadline = time.monotonic() + wait_s
    while time.monotonic() < deadline:
        for ev in bus.events(timeout=0.1):
            latest[f"{keys.robot_of(ev.key)}/{ev.body.process}"] = ev.body
    return dict(sorted(latest.items()))


def _rate(rates: dict[str, float]) -> str:
    return " ".join(f"{k.split('/')[-2] if k.count('/') >= 2 else k}:{v:.1f}" for k, v in sorted(rates.items())) or "-"


def render_table(latest: dict[str, Health]) -> str:
    rows = [("ROBOT/PROCESS", "STATUS", "PID", "UP s", "IN Hz", "OUT Hz", "DROPS", "BAD", "LATENCY p50/p99 ms",
             "DEGRADED / LAST ERROR")]
    for name, h in latest.items():
        lat = " ".join(f"{k}:{v.p50_ms:.2f}/{v.p99_ms:.2f}" for k, v in h.latency_ms.items()) or "-"
        note = ",".join(h.degraded) + ((" " + h.last_error) if h.last_error else "")
        rows.append((name, h.status if h.alive else "stopped", str(h.pid), f"{h.uptime_s:.0f}", _rate(h.rates_in_hz),
                     _rate(h.rates_out_hz), str(sum(h.drops.values())), str(sum(h.decode_errors.values())),
                     lat, note.strip() or "-"))
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    return "\n".join("  ".join(c.ljust(w) for c, w in zip(r, widths)).rstrip() for r in rows)


def render_json(latest: dict[str, Health]) -> str:
    return "\n".join(json.dumps({"process": k, "health": to_jsonable(h.model_dump())}) for k, h in latest.items())
