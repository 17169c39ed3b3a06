"""Steps the live processes would run, on test nodes whose clock starts with the simulated scene."""

from __future__ import annotations

from service.config import FusewatchConfig, SimScene
from service.config.kinds import build_step
from service.runtime import Emit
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
