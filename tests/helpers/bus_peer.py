"""A separate process on the bus for transport tests.

    python -m tests.helpers.bus_peer pub ENDPOINT ROBOT    publish every example message once a 0.2 s, forever
    python -m tests.helpers.bus_peer sub ENDPOINT ROBOT N  print each decoded message as a JSON line; after
                                                           the key 'probe/done' arrives, print the counters
"""

from __future__ import annotations

import json
import sys
import time

import zenoh

from schemas import Message
from service.bus import Bus, zenoh_config
from tests.helpers.examples import examples


def main() -> int:
    mode, endpoint, robot = sys.argv[1], sys.argv[2], sys.argv[3]
    conf = zenoh_config("peer", listen=[endpoint] if mode == "sub" else ["tcp/127.0.0.1:0"],
                        connect=[] if mode == "sub" else [endpoint])
    with zenoh.open(conf) as session:
        bus = Bus(session, robot, f"peer-{mode}")
        if mode == "pub":
            msgs = examples()
            pubs = [bus.publisher(f"probe/{m.SCHEMA.split('/')[0]}", type(m)) for m in msgs]
            while True:
                for p, m in zip(pubs, msgs):
                    p.put(m, time.time_ns())
                time.sleep(0.2)
        bus.subscribe("probe/**", None, depth=4096)
        done = bus.subscribe("done", None, depth=4)
        print("ready", flush=True)
        seen: set[str] = set()
        while True:
            for ev in bus.events(timeout=0.2):
                if ev.sub is done:
                    c = bus.counters
                    print(json.dumps({"decode_errors": dict(c.decode_errors), "received": dict(c.received),
                                      "seen": sorted(seen)}), flush=True)
                    return 0
                body: Message = ev.body
                if body.SCHEMA not in seen:
                    seen.add(body.SCHEMA)
                    print(json.dumps({"schema": body.SCHEMA, "key": ev.key}), flush=True)


if __name__ == "__main__":
    sys.exit(main())
