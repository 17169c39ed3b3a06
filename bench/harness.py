"""The bench registry and timer. Stages live in bench/stages_*.py and register themselves."""

from __future__ import annotations

import importlib
import os
import pkgutil
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

# A stage factory builds its inputs once and returns the one-item step to time, plus extras
# (figures measured beside it, e.g. a peer library's time) to report in the same JSON line.
StageFactory = Callable[[], tuple[Callable[[], Any], dict[str, Any]]]


@dataclass
class Stage:
    name: str
    factory: StageFactory
    iterations: int
    warmup: int
    description: str


def cpu_s(pid: int) -> float:
    """User + system CPU seconds process ``pid`` has used (/proc/<pid>/stat)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def memory_mb(pids: list[int], field: str, *more: str) -> float:
    """Sum of /proc/<pid>/smaps_rollup fields (``field`` and any ``more``, from one reading): Rss
    counts shared libraries once per process, Pss shares them out, so the Pss total is what the
    processes use together."""
    total = 0
    wanted = tuple(f + ":" for f in (field, *more))
    for pid in pids:
        try:
            for line in Path(f"/proc/{pid}/smaps_rollup").read_text().splitlines():
                if line.startswith(wanted):
                    total += int(line.split()[1])
        except (FileNotFoundError, PermissionError):
            pass
    return round(total / 1024, 1)


REGISTRY: dict[str, Stage] = {}
# Stages that measure something other than a function call (a live pipeline's latency): they
# return their result line themselves.
MEASURED: dict[str, Callable[[], dict[str, Any]]] = {}


def register_measured(name: str) -> Callable[[Callable[[], dict[str, Any]]], Callable[[], dict[str, Any]]]:
    def deco(fn: Callable[[], dict[str, Any]]) -> Callable[[], dict[str, Any]]:
        MEASURED[name] = fn
        return fn

    return deco


def register(name: str, iterations: int = 300, warmup: int = 20, description: str = "") -> Callable[[StageFactory], StageFactory]:
    def deco(fn: StageFactory) -> StageFactory:
        REGISTRY[name] = Stage(name, fn, iterations, warmup, description or (fn.__doc__ or "").strip().split("\n")[0])
        return fn

    return deco


def discover() -> dict[str, Stage]:
    import bench

    for mod in pkgutil.iter_modules(bench.__path__):
        if mod.name.startswith("stages_"):
            importlib.import_module(f"bench.{mod.name}")
    return REGISTRY


def one_core() -> None:
    """Pin to one core, one thread: the targets are per core."""
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, "1")
    try:
        import cv2

        cv2.setNumThreads(1)
    except ImportError:
        pass
    if hasattr(os, "sched_setaffinity"):
        try:
            os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
        except OSError:
            pass


def time_step(step: Callable[[], Any], iterations: int, warmup: int) -> dict[str, float]:
    for _ in range(warmup):
        step()
    times = np.empty(iterations)
    t_all = time.perf_counter()
    for i in range(iterations):
        t0 = time.perf_counter_ns()
        step()
        times[i] = (time.perf_counter_ns() - t0) / 1e6
    total = time.perf_counter() - t_all
    return {
        "p50_ms": round(float(np.percentile(times, 50)), 4),
        "p99_ms": round(float(np.percentile(times, 99)), 4),
        "mean_ms": round(float(times.mean()), 4),
        "per_s": round(iterations / total, 1),
        "iterations": iterations,
    }


def run_stage(stage: Stage, iterations: int | None = None) -> dict[str, Any]:
    step, extras = stage.factory()
    result: dict[str, Any] = {"stage": stage.name}
    result.update(time_step(step, iterations or stage.iterations, stage.warmup))
    for k, v in extras.items():
        result[k] = v() if callable(v) else v
    return result
