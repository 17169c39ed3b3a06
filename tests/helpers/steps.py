"""Steps the live processes would run, on test nodes whose clock starts with the simulated scene."""

from __future__ import annotations

import time

from service.config import FusewatchConfig, SimScene
from service.config.kinds import build_step
from service.runtime import Context, Emit, Step
from service.runtime.testnode import START_S, TestNode


def config(**sim: object) -> FusewatchConfig:
    return FusewatchConfig(sim=SimScene(epoch_ns=int(START_S * 1e9), **sim))


def node(name: str, cfg: FusewatchConfig) -> TestNode:
    """The step the live process NAME would run, found through the registry."""
    step = build_step(name, cfg)
    assert step is not None, name
    return TestNode(step, name=name, now_s=START_S)


def only(emits: list[Emit], key: str) -> Emit:
    (e,) = [e for e in emits if e.key == key]
    return e


def polls_for(step: Step, seconds: float) -> list[Emit]:
    """What a polling step (a driver) publishes in SECONDS of polls on the wall clock."""
    out: list[Emit] = []
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        out += step.poll(Context(now_ns=time.time_ns()))
    return out


def until_flag(step: Step, flag: str, within_s: float = 2.0) -> float:
    """Seconds of polls until the step says FLAG in health (WITHIN_S at most)."""
    t0 = time.monotonic()
    while flag not in step.degraded and time.monotonic() - t0 < within_s:
        step.poll(Context(now_ns=time.time_ns()))
    return time.monotonic() - t0
