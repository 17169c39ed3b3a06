"""Light stand-ins for robots (``bench fleet``): each publishes what a robot publishes for the fleet
(its supervisor's liveliness token, people and obstacles at the camera's rate, health once a
second) with 0-6 people walking about its place in the map; robots 2k and 2k+1 stand side by side
and see the same people (the fleet should merge them). One session carries every robot of this
process, as one router link would. Prints, at the end, one JSON line: what it sent.

    python -m bench.fleet_standin --connect tcp/127.0.0.1:7446 --first 0 --count 25 --seconds 30
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
import zenoh

from schemas import Header, Health, Obstacle, Obstacles, People, Person, encode
from service.bus import zenoh_config


def robot_name(i: int) -> str:
    return f"r{i:03d}"


def people_of(i: int, t: float, rng: np.random.Generator) -> list[tuple[int, float, float, float, float]]:
    """(id, x, y, vx, vy) in the map: the pair's shared people, walking in circles, with this
    robot's own measurement noise."""
    pair = i // 2
    n = pair % 7  # 0-6 people
    out = []
    for k in range(n):
        phase, r = k * 2 * np.pi / max(n, 1), 1.0 + 0.4 * k
        w = 0.3  # rad/s: about 0.3-0.6 m/s
        cx, cy = 20.0 * pair, 0.0
        x, y = cx + r * np.cos(w * t + phase), cy + r * np.sin(w * t + phase)
        vx, vy = -r * w * np.sin(w * t + phase), r * w * np.cos(w * t + phase)
        nx, ny = rng.normal(0, 0.05, 2)
        out.append((k + 1, float(x + nx), float(y + ny), float(vx), float(vy)))
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser()
    p.add_argument("--connect", required=True)
    p.add_argument("--first", type=int, default=0)
    p.add_argument("--count", type=int, default=25)
    p.add_argument("--rate", type=float, default=30.0)
    p.add_argument("--seconds", type=float, default=30.0)
    p.add_argument("--flood", type=int, default=-1, help="this robot publishes at ten times the rate")
    args = p.parse_args(argv)
    robots = list(range(args.first, args.first + args.count))
    rng = np.random.default_rng(args.first)
    sent = {robot_name(i): 0 for i in robots}
    with zenoh.open(zenoh_config("client", connect=[args.connect], multicast=False)) as z:
        tokens = [z.liveliness().declare_token(f"fusewatch/{robot_name(i)}/alive/supervisor") for i in robots]
        pubs = {i: (z.declare_publisher(f"fusewatch/{robot_name(i)}/people"),
                    z.declare_publisher(f"fusewatch/{robot_name(i)}/obstacles")) for i in robots}
        health = {i: z.declare_publisher(f"fusewatch/{robot_name(i)}/health/detect") for i in robots}
        start = time.monotonic()
        tick, last_health = 0, 0.0
        while (now := time.monotonic()) - start < args.seconds:
            t = now - start
            stamp = time.time_ns()
            for i in robots:
                for _ in range(10 if i == args.flood else 1):
                    _publish(pubs[i], robot_name(i), tick, stamp, people_of(i, t, rng))
                    sent[robot_name(i)] += 1
            if now - last_health >= 1.0:
                last_health = now
                for i in robots:
                    health[i].put(encode(Health(process="detect", pid=0), Header(robot=robot_name(i), source="detect")))
            tick += 1
            time.sleep(max(0.0, start + tick / args.rate - time.monotonic()))
        for token in tokens:
            token.undeclare()
    print(json.dumps({"sent": sent, "seconds": round(time.monotonic() - start, 2)}), flush=True)
    return 0


def _publish(pubs: tuple[zenoh.Publisher, zenoh.Publisher], robot: str, seq: int, stamp: int,
             people: list[tuple[int, float, float, float, float]]) -> None:
    header = Header(robot=robot, source="detect", seq=seq, stamp_ns=stamp)
    ppl = People(people=[Person(id=k, stamp_ns=stamp, bbox=None, confidence=0.9, temperature_c=36.0) for k, *_ in people])
    obs = Obstacles(frame="map", obstacles=[Obstacle(id=k, center_m=(x, y), radius_m=0.5, velocity_mps=(vx, vy))
                                            for k, x, y, vx, vy in people])
    pubs[0].put(encode(ppl, header))
    pubs[1].put(encode(obs, header))


if __name__ == "__main__":
    raise SystemExit(main())
