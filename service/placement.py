"""Which CPUs each process of ``fusewatch run`` may run on (``[supervisor] cpus``).

A neural detector takes most of a core for most of each frame; when the simulators, fusion and
the radar chain are scheduled on the same core at the same moment, inference takes half as long
again and frames queue behind it (measured on 2 cores: capture -> people p50 82 ms unpinned, 58 ms
with the detector on a core of its own). ``auto`` gives the detector the last core to itself when
it runs an ONNX model on a machine of two or more cores, and everything else the others.
"""

from __future__ import annotations

import os

from service.config import FusewatchConfig
from service.errors import ConfigError

EVERY_OTHER = "*"  # the key of [supervisor] cpus for every process not named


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
        return {name: [cpus[-1]] if name == "detect" else cpus[:-1] for name in names}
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
    simulators' process at 85 % of a core with them, 31 % without)."""
    import cv2
    from threadpoolctl import threadpool_limits

    if cpus:
        os.sched_setaffinity(0, cpus)
    cv2.setNumThreads(len(os.sched_getaffinity(0)))
    threadpool_limits(1, user_api="blas")
