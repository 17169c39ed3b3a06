"""``make soak`` (``python -m bench.soak [--minutes 60] [--sample-s 60] [--model M.onnx]``): the
default rig with YOLOX-Nano for an hour beside a recorder rotating its files every minute.
Sampled from outside each minute, per process (by its name, so a restarted one is followed on):
PSS (the kernel's count), open file descriptors, threads and sockets (a Zenoh session's links are
sockets). At the end: each process's PSS slope by a least-squares fit after the first fifth
(start-up: caches filling) in MB per hour, the other counts first against last, people rate and
latency p99 as a subscriber sees them in the first and the last sixth, and every rotated file
opened in mcap's seeking reader. One JSON line (docs/REPORT.md); the tests run a short version."""

from __future__ import annotations

import argparse
import json
import signal
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import zenoh
from mcap.reader import make_reader

from bench.harness import memory_mb
from schemas import People, decode
from service import keys
from service.bus import free_endpoint, zenoh_config
from service.runtime.children import descendants, start_fusewatch
from service.shared_files import REFERENCE_MODEL

ROBOT = "soak"
SLOPE_LIMIT_MB_H = 2.0
RECORDED = ("people", "obstacles", "radar/targets", "health/*")


def census(pids: list[int], roles: dict[int, str]) -> dict[str, dict[str, float]]:
    """Each process by name (``roles``' for the ones started, its comm for the rest: fw-<process>
    for the service's children): PSS in MB, open file descriptors, threads, sockets."""
    out: dict[str, dict[str, float]] = {}
    for pid in pids:
        proc = Path(f"/proc/{pid}")
        try:
            name = roles.get(pid) or (proc / "comm").read_text().strip()
            fds = list((proc / "fd").iterdir())
            sockets = sum(1 for fd in fds if _is_socket(fd))
            threads = int(next(ln.split()[1] for ln in (proc / "status").read_text().splitlines()
                               if ln.startswith("Threads:")))
        except (OSError, StopIteration):
            continue  # gone between the listing and the look
        if name in out:
            name = f"{name}-{pid}"
        # private: the pages no other process maps. They grow by what this process allocates or
        # copies; its PSS grows also when processes it shares pages with exit or unshare them
        private = memory_mb([pid], "Private_Clean", "Private_Dirty")
        out[name] = {"pss_mb": memory_mb([pid], "Pss"), "private_mb": private, "fds": len(fds),
                     "threads": threads, "sockets": sockets}
    return out


def _is_socket(fd: Path) -> bool:
    try:
        return str(fd.readlink()).startswith("socket:")
    except OSError:
        return False


def slope_mb_per_h(times_s: list[float], pss: list[float]) -> float | None:
    """Least-squares slope of PSS over time after the first fifth of the run, in MB per hour."""
    skip = len(times_s) // 5
    t, y = np.array(times_s[skip:]), np.array(pss[skip:])
    if len(t) < 3 or np.ptp(t) <= 0:
        return None
    return float(np.polyfit(t / 3600.0, y, 1)[0])


class Latencies:
    """Latencies of people messages as a subscriber receives them (wall clock against the stamp)."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.seen: list[tuple[float, float]] = []  # (monotonic arrival, latency ms)

    def on_sample(self, sample: Any) -> None:
        env = decode(sample.payload.to_bytes(), People)
        latency = (time.time_ns() - env.header.stamp_ns) / 1e6
        with self.lock:
            self.seen.append((time.monotonic(), latency))

    def rate_hz(self, start: float, end: float) -> float:
        with self.lock:
            return round(sum(1 for t, _ in self.seen if start <= t < end) / max(end - start, 1e-9), 2)

    def p99(self, start: float, end: float) -> float | None:
        with self.lock:
            window = [ms for t, ms in self.seen if start <= t < end]
        return round(float(np.percentile(window, 99)), 1) if window else None


def every_file_opens(folder: Path) -> tuple[int, list[str]]:
    """(how many rotated files, the ones mcap's seeking reader cannot open)."""
    files = sorted(folder.glob("*.mcap"))
    bad = []
    for f in files:
        try:
            with open(f, "rb") as fh:
                if make_reader(fh).get_summary() is None:
                    bad.append(f.name)
        except Exception:  # noqa: BLE001 - whatever the reader raises, the file does not open
            bad.append(f.name)
    return len(files), bad


def _start(ep: str, model: str | None, folder: Path, rotate_s: float) -> tuple[Any, Any]:
    args = ["run", "--robot", ROBOT, "--listen", ep] + (["--model", model] if model else [])
    service = start_fusewatch(*args, stdout=sys.stderr, stderr=sys.stderr)
    recorder = start_fusewatch("record", "--connect", ep, "--robot", ROBOT, "--out", str(folder / "soak.mcap"),
                               "--rotate-s", str(rotate_s), "--quiet", *RECORDED, stdout=sys.stderr, stderr=sys.stderr)
    return service, recorder


def _sample(service: Any, recorder: Any, start: float, samples: list[dict[str, Any]]) -> None:
    pids = [p for root in (service.pid, recorder.pid) for p in descendants(root)]
    roles = {service.pid: "supervisor", recorder.pid: "recorder"}
    samples.append({"t": time.monotonic() - start, "processes": census(pids, roles)})


def _measure(minutes: float, sample_s: float, model: str | None, folder: Path) -> dict[str, Any]:
    ep = free_endpoint()
    service, recorder = _start(ep, model, folder, rotate_s=min(60.0, max(sample_s, 5.0)))
    people = Latencies()
    samples: list[dict[str, Any]] = []
    with zenoh.open(zenoh_config("peer", listen=["tcp/127.0.0.1:0"], connect=[ep])) as z:
        z.declare_subscriber(keys.key(ROBOT, keys.PEOPLE), people.on_sample)
        deadline = time.monotonic() + 120
        while not people.seen and time.monotonic() < deadline:
            time.sleep(0.2)
        start = time.monotonic()
        end = start + minutes * 60
        while time.monotonic() < end:
            _sample(service, recorder, start, samples)
            time.sleep(max(0.0, min(sample_s, end - time.monotonic())))
        _sample(service, recorder, start, samples)
        sixth = (end - start) / 6
        p99 = (people.p99(start, start + sixth), people.p99(end - sixth, end))
        rates = (people.rate_hz(start, start + sixth), people.rate_hz(end - sixth, end))
    recorder.send_signal(signal.SIGINT)  # the recorder closes its last file on SIGINT or SIGTERM
    service.send_signal(signal.SIGTERM)
    recorder.wait(30)
    service.wait(30)
    return _summary(minutes, samples, p99, rates, every_file_opens(folder), service.returncode)


def _summary(minutes: float, samples: list[dict[str, Any]], p99: tuple[float | None, float | None],
             rates: tuple[float, float], files: tuple[int, list[str]], code: int | None) -> dict[str, Any]:
    names = sorted(set.intersection(*(set(s["processes"]) for s in samples))) if samples else []
    per: dict[str, Any] = {}
    for name in names:
        series = [s["processes"][name] for s in samples]
        times = [s["t"] for s in samples]
        slope = slope_mb_per_h(times, [x["pss_mb"] for x in series])
        private = slope_mb_per_h(times, [x["private_mb"] for x in series])
        per[name] = {"pss_first_mb": series[0]["pss_mb"], "pss_last_mb": series[-1]["pss_mb"],
                     "pss_slope_mb_per_h": None if slope is None else round(slope, 2),
                     "private_slope_mb_per_h": None if private is None else round(private, 2),
                     **{f"{k}_first_last": [series[0][k], series[-1][k]] for k in ("fds", "threads", "sockets")}}
    growing = [n for n, p in per.items() if (p["pss_slope_mb_per_h"] or 0.0) > SLOPE_LIMIT_MB_H]
    first, last = p99
    return {"bench": "soak", "minutes": minutes, "samples": len(samples), "processes": per,
            "pss_growing": growing, "people_p99_ms_first_last": [first, last],
            "p99_within_10pc": None if first is None or last is None else last <= first * 1.10,
            "people_rate_hz_first_last": list(rates), "rate_kept": rates[1] >= 0.9 * rates[0],
            "files": files[0], "files_not_opening": files[1], "exit": code}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m bench.soak", description=__doc__.split("\n\n")[0])
    p.add_argument("--minutes", type=float, default=60.0)
    p.add_argument("--sample-s", type=float, default=60.0)
    p.add_argument("--model", default=str(REFERENCE_MODEL) if REFERENCE_MODEL.is_file() else None)
    p.add_argument("--no-model", dest="model", action="store_const", const=None, help="the thermal detector")
    p.add_argument("--out", help="also write the JSON line here (make soak: docs/report/soak.json)")
    args = p.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="fusewatch-soak-") as tmp:
        out = _measure(args.minutes, args.sample_s, args.model, Path(tmp))
    print(json.dumps(out))
    if args.out:
        Path(args.out).write_text(json.dumps(out) + "\n")
    ok = not out["pss_growing"] and not out["files_not_opening"] and out["p99_within_10pc"] and out["rate_kept"]
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
