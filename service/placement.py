"""Which CPUs each process of ``fusewatch run`` may run on (``[supervisor] cpus``).

A neural detector takes most of the machine for most of each frame. ``auto``, when it runs an
ONNX model on two or more cores, keeps the last core for the frame path (the worker that makes
the fused frame, then the detector: one runs while the other waits for it) and lets it use the
others too (onnxruntime: one thread per CPU, not spinning), while every other process (the
sensors, the radar chain, the supervisor) runs on the others. Measured on 2 cores, capture ->
people p50 / p99 (ms): unpinned with one thread, before: 66-82 / 96-114; the detector alone on a
core of its own, one thread 37-41 / 44-51; two threads, nothing pinned 30-32 / 49-61; two threads,
the rest kept off the detector's core 31-36 / 37-47; and fusion with it (auto) 27.6-28.5 / 33-40.
"""

from __future__ import annotations

import os

from service.config import FusewatchConfig
from service.errors import ConfigError

EVERY_OTHER = "*"  # the key of [supervisor] cpus for every process not named
FRAME_PATH = ("fusion", "tof", "terrain", "detect")  # the workers a frame passes through, one after another


def available_cpus() -> list[int]:
    return sorted(os.sched_getaffinity(0))


def placement(cfg: FusewatchConfig, cpus: list[int] | None = None) -> dict[str, list[int]]:
    """CPUs of each process the supervisor starts (by ``process_groups`` name) and of the
    supervisor itself; a process not in it runs wherever the kernel puts it."""
    cpus = available_cpus() if cpus is None else cpus
    setting = cfg.supervisor.cpus
    names = [*cfg.process_groups(), "supervisor"]
    if setting == "off":
        return {}
    if setting == "auto":
        d = cfg.workers.detect
        if len(cpus) < 2 or not d.enabled or not d.model:
            return {}
        return {name: cpus if name in FRAME_PATH else cpus[:-1] for name in names}
    wrong = sorted({c for ids in setting.values() for c in ids} - set(cpus))
    if wrong:
        raise ConfigError([f"supervisor.cpus: CPUs {wrong} are not among this machine's {cpus}"])
    unknown = sorted(set(setting) - set(names) - set(cfg.processes()) - {EVERY_OTHER})
    if unknown:
        raise ConfigError([f"supervisor.cpus: names {unknown}, which are not processes here ({', '.join(names)})"])
    rest = setting.get(EVERY_OTHER)
    out = {name: setting[name] for name in names if name in setting}
    return out | ({name: rest for name in names if name not in out} if rest else {})


def pin(cpus: list[int] | None) -> None:
    """Run this process (and the threads it starts from now on) on ``cpus``, with OpenCV's
    threads one per CPU it has and one BLAS thread: each process is one loop over small arrays,
    and BLAS worker threads that spin between calls cost more than they give (measured: the
    simulators' process at 85 % of a core with them, 29 % without)."""
    import cv2
    from threadpoolctl import threadpool_limits

    if cpus:
        os.sched_setaffinity(0, cpus)
    cv2.setNumThreads(len(os.sched_getaffinity(0)))
    threadpool_limits(1, user_api="blas")
