"""A ROS 2 graph's Zenoh side with no ROS: a router set as rmw_zenohd sets its own, and the
sessions ROS nodes open (docs/ROS2.md, "Routers and sessions").

    python -m tests.helpers.ros_graph router ENDPOINT   run the router until SIGTERM
"""

from __future__ import annotations

import json
import signal
import sys
import threading

import zenoh


def router_config(endpoint: str) -> zenoh.Config:
    """rmw_zenohd's DEFAULT_RMW_ZENOH_ROUTER_CONFIG.json5 in what matters here: a router, no
    multicast scouting, gossip (one hop) telling peers of each other, and no failover brokering:
    it does not forward data between two peers, which must connect to each other."""
    conf = zenoh.Config()
    for path, value in {
        "mode": "router",
        "listen/endpoints": [endpoint],
        "scouting/multicast/enabled": False,
        "scouting/gossip/enabled": True,
        "scouting/gossip/multihop": False,
        "scouting/gossip/autoconnect": {"router": [], "peer": ["router", "peer"]},
        "routing/router/peers_failover_brokering": False,
    }.items():
        conf.insert_json5(path, json.dumps(value))
    return conf


def ros_node_config(router: str, mode: str = "peer") -> zenoh.Config:
    """A ROS node's session (DEFAULT_RMW_ZENOH_SESSION_CONFIG.json5): a peer that connects to the
    router on its host and listens on loopback for the peers gossip tells it of; a node on
    another machine is a client of the router."""
    conf = zenoh.Config()
    settings: dict[str, object] = {
        "mode": mode,
        "connect/endpoints": [router],
        "scouting/multicast/enabled": False,
    }
    if mode == "peer":
        settings["listen/endpoints"] = ["tcp/127.0.0.1:0"]
        settings["scouting/gossip/autoconnect"] = {"router": [], "peer": ["router", "peer"]}
    for path, value in settings.items():
        conf.insert_json5(path, json.dumps(value))
    return conf


def main() -> int:
    _, what, endpoint = sys.argv
    assert what == "router"
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    with zenoh.open(router_config(endpoint)):
        print("ready", flush=True)
        stop.wait()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
