"""``python -m tests.helpers.people_rate ENDPOINT ROBOT``: prints, once a second, how many people
messages of ROBOT arrived at a peer on ENDPOINT in that second (for a test to read a robot's own
rate from inside its network namespace)."""

from __future__ import annotations

import sys
import threading
import time

import zenoh

from service.bus import zenoh_config


def main() -> None:
    endpoint, robot = sys.argv[1], sys.argv[2]
    count, lock = [0], threading.Lock()

    def on_people(_sample: object) -> None:
        with lock:
            count[0] += 1

    with zenoh.open(zenoh_config("peer", listen=["tcp/127.0.0.1:0"], connect=[endpoint])) as z:
        z.declare_subscriber(f"fusewatch/{robot}/people", on_people)
        while True:
            time.sleep(1.0)
            with lock:
                n, count[0] = count[0], 0
            print(n, flush=True)


if __name__ == "__main__":
    main()
