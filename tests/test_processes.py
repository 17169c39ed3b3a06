"""How a run is laid out in processes: which share one, and which CPUs each may use; and the
simulated sensors' frames rendered ahead of their capture time."""

from __future__ import annotations

import numpy as np
import pytest

from schemas import RGBDFrame
from service import keys
from service.config import FusewatchConfig, load_config
from service.config.kinds import build_step
from service.errors import ConfigError
from service.placement import placement
from service.runtime.testnode import TestNode
from tests.helpers.steps import START_S, config, node, only

WORKERS_OFF = {name: {"enabled": False} for name in ("fusion", "radar", "detect")}


def test_the_simulated_sensors_share_one_process_and_real_drivers_keep_their_own() -> None:
    cfg = load_config(None)
    assert cfg.process_groups() == {"sim": ["rgbd0", "thermal0", "radar0", "laser0"], "fusion": ["fusion"],
                                    "radar": ["radar"], "detect": ["detect"]}
    apart = FusewatchConfig.model_validate({"sim": {"one_process": False}})
    assert list(apart.process_groups()) == apart.processes()
    # one simulated sensor keeps its name; a replay (a stand-in for a real sensor) is never grouped
    mixed = FusewatchConfig.model_validate({"workers": WORKERS_OFF, "sensors": [
        {"name": "laser0", "kind": "sim_laser"},
        {"name": "cam0", "kind": "replay", "path": "r.mcap", "sensor": "rgbd"}]})
    assert mixed.process_groups() == {"laser0": ["laser0"], "cam0": ["cam0"]}


def test_sim_is_not_a_name_a_sensor_may_take() -> None:
    with pytest.raises(ValueError, match="is used twice or is a worker's name"):
        FusewatchConfig.model_validate({"workers": WORKERS_OFF, "sensors": [{"name": "sim", "kind": "sim_laser"}]})


def test_the_frame_path_of_an_onnx_detector_keeps_a_core_and_the_rest_share_the_others() -> None:
    with_model = FusewatchConfig.model_validate({"workers": {"detect": {"detector": "onnx", "model": "m.onnx"}}})
    assert placement(with_model, cpus=[0, 1, 2, 3]) == {
        "sim": [0, 1, 2], "fusion": [0, 1, 2, 3], "radar": [0, 1, 2], "detect": [0, 1, 2, 3], "supervisor": [0, 1, 2]}
    assert placement(with_model, cpus=[0]) == {}  # one core: nothing to separate
    assert placement(load_config(None), cpus=[0, 1]) == {}  # the thermal detector: the kernel decides
    off = with_model.model_copy(update={"supervisor": with_model.supervisor.model_copy(update={"cpus": "off"})})
    assert placement(off, cpus=[0, 1]) == {}


def test_cpus_named_per_process_and_for_every_other_one() -> None:
    cfg = FusewatchConfig.model_validate({"supervisor": {"cpus": {"detect": [1], "radar": [0, 1], "*": [0]}}})
    assert placement(cfg, cpus=[0, 1]) == {"sim": [0], "fusion": [0], "radar": [0, 1], "detect": [1], "supervisor": [0]}
    with pytest.raises(ConfigError, match=r"supervisor.cpus: CPUs \[7\] are not among this machine's \[0, 1\]"):
        placement(FusewatchConfig.model_validate({"supervisor": {"cpus": {"detect": [7]}}}), cpus=[0, 1])
    with pytest.raises(ConfigError, match=r"names \['detector'\], which are not processes here"):
        placement(FusewatchConfig.model_validate({"supervisor": {"cpus": {"detector": [0]}}}), cpus=[0, 1])
    with pytest.raises(ValueError, match="cpus.detect: give one or more CPU numbers"):
        FusewatchConfig.model_validate({"supervisor": {"cpus": {"detect": []}}})


def test_a_simulated_frame_is_rendered_ahead_and_handed_over_when_due_with_its_capture_stamp() -> None:
    cfg = config()
    cam = node("rgbd0", cfg)
    key = keys.raw("rgbd", "rgbd0")
    first = only(cam.tick(), key)
    ready = cam.step._ready  # type: ignore[attr-defined]
    assert ready is not None and ready[0] == 1  # the next frame is ready before it is due
    second = only(cam.tick(), key)
    assert second.stamp_ns == ready[1][0].stamp_ns and isinstance(second.body, RGBDFrame)
    period_ns = int(1e9 / 30.0)
    for tick, e in enumerate((first, second)):
        due = int(START_S * 1e9) + tick * period_ns
        assert due - 3 * 1e6 <= e.stamp_ns <= due  # a little before it is due (the jitter), never after
    # rendered ahead or when due, a frame is the same: the scene at its capture time
    fresh = TestNode(build_step("rgbd0", cfg), name="rgbd0", now_s=START_S)  # type: ignore[arg-type]
    fresh.step.prepare = lambda tick, ctx: None  # type: ignore[method-assign]
    again = [only(fresh.tick(), key) for _ in range(2)]
    for a, b in zip((first, second), again):
        assert a.stamp_ns == b.stamp_ns
        assert np.array_equal(a.body.color, b.body.color)  # type: ignore[attr-defined]
