"""``fusewatch doctor``: check an installation and say what is wrong and how to fix it.

Each check prints one line, ``ok``/``warn``/``FAIL``, what it looked at, and for a problem what to
do; the exit code is 1 when any check failed (warnings do not fail).
"""

from __future__ import annotations

import argparse
import os
import shutil
import socket
import sys
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

from service.arguments import add_bus_args, overrides
from service.config import FusewatchConfig
from service.errors import ConfigError

RECORDINGS_DIR = "/var/lib/fusewatch"
MIN_FREE_GB = 1.0  # an hour of people and health, or a minute of raw frames


@dataclass
class Finding:
    level: str  # ok | warn | FAIL
    what: str
    fix: str = ""

    def line(self) -> str:
        return f"{self.level:4s}  {self.what}" + (f"\n      fix: {self.fix}" if self.fix else "")


def check_configuration(args: argparse.Namespace) -> tuple[FusewatchConfig | None, list[Finding]]:
    where = args.config or "the default configuration (the simulated scene)"
    try:
        cfg = overrides(args).load()
    except ConfigError as exc:
        return None, [Finding("FAIL", line, "edit the file; `fusewatch config show` prints every field")
                      for line in exc.problems]
    out = [Finding("ok", f"configuration {where}: robot {cfg.robot!r}, processes {', '.join(cfg.processes())}")]
    return cfg, out


def check_files(cfg: FusewatchConfig) -> list[Finding]:
    from service.preflight import absent_devices
    from service.preflight import check_files as check

    absent = [Finding("warn", line, _fix_for(line)) for line in absent_devices(cfg)]
    try:
        check(cfg)
    except ConfigError as exc:
        return [Finding("FAIL", line, _fix_for(line)) for line in exc.problems] + absent
    return [Finding("ok", "files the configuration names: present and readable")] + absent


def _fix_for(problem: str) -> str:
    if "no such device" in problem:
        return "plug it in, or name the device it is (`ls /dev/serial/by-id/`); deploy/99-fusewatch.rules names them"
    if "no permission" in problem:
        return "add the service's user to the device's group: `sudo usermod -aG dialout fusewatch`"
    if "calibrat" in problem:
        return "`fusewatch calibrate thermal --recording FILE.mcap --out PATH` writes one"
    return "put the file there, or point the configuration at where it is"


def check_endpoints(cfg: FusewatchConfig, connect: list[str] | None) -> Iterator[Finding]:
    """The endpoints this robot connects to (a fleet router) must answer; its listen endpoint must
    be free, or held by a fusewatch run that answers (the service already running)."""
    for ep in connect or cfg.zenoh.connect:
        ok = _tcp_answers(ep)
        yield (Finding("ok", f"{ep} answers") if ok else
               Finding("FAIL", f"{ep} does not answer", "start the router there (`fusewatch router`), or fix the address"))
    for ep in cfg.zenoh.listen:
        if _tcp_answers(ep):
            yield Finding("warn", f"{ep} is in use: the service is running, or another program holds it",
                          "`fusewatch status` says whether it is fusewatch; else give another with --listen")
        else:
            yield Finding("ok", f"{ep} is free to listen on")


def _tcp_answers(endpoint: str, timeout_s: float = 1.0) -> bool:
    from service.bus import local_endpoint, split_endpoint

    proto, host, port = split_endpoint(local_endpoint(endpoint))
    if proto != "tcp" or not port.isdigit():
        return False
    try:
        with socket.create_connection((host.strip("[]"), int(port)), timeout=timeout_s):
            return True
    except OSError:
        return False


def check_disk(path: str) -> Finding:
    p = Path(path)
    probe = p if p.exists() else next((q for q in p.parents if q.exists()), Path("/"))
    free_gb = shutil.disk_usage(probe).free / 1e9
    if free_gb < MIN_FREE_GB:
        return Finding("FAIL", f"{path}: {free_gb:.2f} GB free for recordings", "free some space, or record elsewhere (--out)")
    if p.exists() and not os.access(p, os.W_OK):
        return Finding("warn", f"{path}: {free_gb:.1f} GB free, not writable by this user",
                       "the service writes there as its own user; run doctor as that user to check")
    return Finding("ok", f"{path}: {free_gb:.1f} GB free for recordings")


def cmd_doctor(args: argparse.Namespace) -> int:
    cfg, findings = check_configuration(args)
    if cfg is not None:
        findings += check_files(cfg)
        findings += list(check_endpoints(cfg, args.connect))
    findings.append(check_disk(args.recordings))
    for f in findings:
        print(f.line(), flush=True)
    failed = sum(f.level == "FAIL" for f in findings)
    print(f"{failed} problem(s)" if failed else "everything checked is ok", file=sys.stderr)
    return 1 if failed else 0


def add_command(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser("doctor", help="check an installation: configuration, files, devices, endpoints, disk")
    add_bus_args(p)
    p.add_argument("--recordings", default=RECORDINGS_DIR, help=f"where recordings go (default {RECORDINGS_DIR})")
    p.set_defaults(func=cmd_doctor)
