"""The dataflow graph: built from the steps' own declarations, checked, drawn, and the README's copy
of it kept in step with the code."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from schemas import RadarCube, RadarPoints
from service.config import load_config
from service.config.kinds import build_step
from service.errors import ConfigError
from service.graph import README_BEGIN, README_END, build_graph, readme_configs, readme_graphs, with_graphs
from tests.conftest import MODEL, ROOT

RIGS = ROOT / "deploy" / "rigs"

# (producer, reader, key) of every edge, as a user would draw each configuration by hand
EXPECTED_EDGES = {
    None: {("rgbd0", "fusion", "raw/rgbd/rgbd0"), ("thermal0", "fusion", "raw/thermal/thermal0"),
           ("radar0", "radar", "raw/radar/radar0"), ("laser0", "detect", "raw/laser/laser0"),
           ("fusion", "detect", "fused/rgbd0"), ("radar", "detect", "radar/targets")},
    "thermal-rgbd": {("rgbd0", "fusion", "raw/rgbd/rgbd0"), ("thermal0", "fusion", "raw/thermal/thermal0"),
                     ("fusion", "detect", "fused/rgbd0")},
    "tof-radar": {("tof0", "tof", "raw/tof/tof0"), ("radar0", "radar", "raw/radar/radar0"),
                  ("radar", "tof", "radar/targets"), ("radar", "detect", "radar/targets"),
                  ("tof", "detect", "fused/tof0")},
    "camera-laser": {("rgbd0", "fusion", "raw/rgbd/rgbd0"), ("laser0", "detect", "raw/laser/laser0"),
                     ("fusion", "detect", "fused/rgbd0")},
    "radar-only": {("radar0", "radar", "raw/radar/radar0"), ("radar", "detect", "radar/targets")},
    "omni-terrain": {("omni_rgb", "terrain", "raw/rgbd/omni_rgb"), ("omni_ir", "terrain", "raw/thermal/omni_ir"),
                     ("terrain", "detect", "fused/omni_rgb")},
}
# keys no process of the robot reads: what subscribers get
EXPECTED_UNREAD = {
    None: {"sim/truth", "radar/range_doppler", "people", "obstacles"},
    "thermal-rgbd": {"sim/truth", "people", "obstacles"},
    "tof-radar": {"sim/truth", "radar/range_doppler", "people", "obstacles"},
    "camera-laser": {"sim/truth", "people", "obstacles"},
    "radar-only": {"sim/truth", "radar/range_doppler", "people", "obstacles"},
    "omni-terrain": {"sim/truth", "terrain", "people", "obstacles"},
}


def config_of(name: str | None):  # type: ignore[no-untyped-def]
    return load_config(None if name is None else RIGS / f"{name}.toml")


@pytest.mark.parametrize("name", list(EXPECTED_EDGES))
def test_each_configurations_graph_has_the_nodes_and_edges_a_user_would_draw(name: str | None) -> None:
    cfg = config_of(name)
    g = build_graph(cfg)
    assert [n.name for n in g.nodes] == cfg.processes()
    assert {(e.producer, e.reader, e.key) for e in g.edges} == EXPECTED_EDGES[name]
    assert {key for _, key in g.unread()} == EXPECTED_UNREAD[name]
    assert g.problems() == []
    radar = [e for e in g.edges if e.key == "raw/radar/radar0"]
    assert all(e.schemas == (RadarCube,) for e in radar)  # the simulated radar sends cubes, the radar worker takes both


@pytest.mark.parametrize("name", list(EXPECTED_EDGES))
def test_the_graph_is_what_the_built_steps_read_and_write(name: str | None) -> None:
    """The graph is made from the declarations the steps are built from: every process's step,
    built as the supervisor builds it, reads and writes exactly its node's keys and types."""
    cfg = config_of(name)
    if cfg.workers.detect.detector == "onnx":
        cfg = cfg.model_copy(update={"workers": cfg.workers.model_copy(update={
            "detect": cfg.workers.detect.model_copy(update={"model": str(MODEL)})})})
    g = build_graph(cfg)
    for node in g.nodes:
        step = build_step(node.name, cfg)
        assert step is not None
        assert tuple(step.inputs) == node.inputs, node.name
        assert tuple(step.outputs) == node.outputs, node.name
        step.close()


def test_a_ti_radar_feeds_the_radar_worker_points_and_a_replay_either() -> None:
    cfg = load_config(ROOT / "deploy" / "fusewatch.toml")
    assert [e.schemas for e in build_graph(cfg).edges if e.key == "raw/radar/radar0"] == [(RadarPoints,)]


def check(path: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "service.cli", "config", "check", str(path)], cwd=ROOT,
                          capture_output=True, text=True, timeout=60)


SENSORS = "".join(f'[[sensors]]\nname = "{n}"\nkind = "{k}"\n' for n, k in (
    ("rgbd0", "sim_rgbd"), ("thermal0", "sim_thermal"), ("radar0", "sim_radar"), ("laser0", "sim_laser")))


@pytest.mark.parametrize("toml, line", [
    # an input nobody produces: the laser named is not configured
    ('[workers.detect]\nlaser = "laser9"\n',
     "workers.detect.laser: reads raw/laser/laser9, which no enabled process publishes"),
    # two producers of one key: two simulated sensors both publishing the scene's truth
    (SENSORS + '[[sensors]]\nname = "tof0"\nkind = "sim_tof"\npublish_truth = true\n',
     "sensors.tof0: publishes sim/truth, which sensors.rgbd0 publishes too (a key has one producer)"),
    # a sensor of another class named: the ToF worker on the laser's name
    (SENSORS + '[workers.tof]\nenabled = true\ntof = "laser0"\nradar_targets = false\n',
     "workers.tof.tof: reads raw/tof/laser0, but laser0 is a laser sensor (it publishes raw/laser/laser0)"),
    # and on the RGB-D camera's: its fused/rgbd0 would be the fusion worker's key too
    (SENSORS + '[workers.tof]\nenabled = true\ntof = "rgbd0"\nradar_targets = false\n',
     "workers.tof: publishes fused/rgbd0, which workers.fusion publishes too (a key has one producer)"),
])
def test_a_graph_that_cannot_run_fails_config_check_and_run_with_one_line(tmp_path: Path, toml: str, line: str) -> None:
    cfg = tmp_path / "c.toml"
    cfg.write_text(toml)
    r = check(cfg)
    assert r.returncode == 1 and r.stdout.strip().splitlines() == [f"{cfg}: {line}"], r.stdout + r.stderr
    with pytest.raises(ConfigError) as exc:
        load_config(cfg)
    assert exc.value.problems == [f"{cfg}: {line}"]
    run = subprocess.run([sys.executable, "-m", "service.cli", "run", "--config", str(cfg)], cwd=ROOT,
                         capture_output=True, text=True, timeout=60)
    assert run.returncode == 2 and run.stderr.strip().splitlines() == [f"{cfg}: {line}"]


def test_config_check_lists_the_outputs_only_subscribers_read(tmp_path: Path) -> None:
    r = check(RIGS / "radar-only.toml")
    assert r.returncode == 0
    info = [line for line in r.stdout.splitlines() if line.startswith("info: ")]
    assert info == [f"info: {RIGS / 'radar-only.toml'}: no process of the robot reads sim/truth (sensors.radar0), "
                    "radar/range_doppler (workers.radar), people (workers.detect), obstacles (workers.detect): "
                    "for subscribers only"]


def graph_cli(*args: str) -> str:
    r = subprocess.run([sys.executable, "-m", "service.cli", "graph", *args], cwd=ROOT, capture_output=True,
                       text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    return r.stdout


def test_fusewatch_graph_draws_the_running_system_in_every_format() -> None:
    rig = str(RIGS / "tof-radar.toml")
    data = json.loads(graph_cli("--config", rig, "--format", "json"))
    assert [n["name"] for n in data["nodes"]] == ["tof0", "radar0", "tof", "radar", "detect"]
    assert {(e["producer"], e["reader"], e["key"]) for e in data["edges"]} == EXPECTED_EDGES["tof-radar"]
    assert next(n for n in data["nodes"] if n["name"] == "tof0")["group"] == "sim"
    text = graph_cli("--config", rig)
    assert "  -> radar/targets (RadarTargets) to tof, detect" in text.splitlines()
    mermaid = graph_cli("--config", rig, "--format", "mermaid")
    assert mermaid.startswith("flowchart LR") and 'n_radar -->|"radar/targets"| n_tof' in mermaid
    dot = graph_cli("--config", rig, "--format", "dot")
    assert dot.startswith("digraph fusewatch {") and 'n_tof -> n_detect [label="fused/tof0"];' in dot


def test_the_fleets_graph_is_what_its_server_reads_of_every_robot_and_publishes(tmp_path: Path) -> None:
    from service.config import FusewatchConfig
    from service.fleet.history import History
    from service.fleet.step import FleetStep

    cfg_file = tmp_path / "fleet.toml"
    cfg_file.write_text('[fleet]\nname = "site3"\nrobots = "amr*"\n')
    data = json.loads(graph_cli("--config", str(cfg_file), "--fleet", "--format", "json"))
    assert [n["name"] for n in data["nodes"]] == ["robots", "site3"]
    reads = {"fusewatch/amr*/people", "fusewatch/amr*/obstacles", "fusewatch/amr*/pose", "fusewatch/amr*/health/*"}
    assert {(e["producer"], e["reader"], e["key"]) for e in data["edges"]} == {("robots", "site3", k) for k in reads}
    assert {u["key"] for u in data["unread"]} == {"fusewatch/site3/people", "fusewatch/site3/events"}
    # the server's own inputs and outputs are the ones drawn
    fs = FusewatchConfig.model_validate({"fleet": {"name": "site3", "robots": "amr*"}}).fleet
    step = FleetStep(fs, History(tmp_path / "fleet.db"))
    try:
        assert {(i.key, i.robots) for i in step.inputs} == {(k.split("/", 2)[2], "amr*") for k in reads}
        assert [o.key for o in step.outputs] == ["people", "events"]
    finally:
        step.close()


def test_the_readmes_graphs_are_the_codes(tmp_path: Path) -> None:
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    configs = readme_configs()
    assert set(configs) == {"default (`fusewatch run`)"} | {f"`{p.stem}`" for p in RIGS.glob("*.toml")}
    assert README_BEGIN in readme and README_END in readme
    assert with_graphs(readme, readme_graphs(configs)) == readme, "run `fusewatch graph --readme README.md`"
    # and the command writes exactly that
    copy = tmp_path / "README.md"
    copy.write_text(readme.replace("flowchart LR", "flowchart TD"), encoding="utf-8")
    graph_cli("--readme", str(copy))
    assert copy.read_text(encoding="utf-8") == readme
