"""Configuration: the default is the simulated scene; a bad file gives one clear line per problem."""

from __future__ import annotations

import subprocess
import sys

import pytest

from service.config import load_config
from service.errors import ConfigError
from tests.conftest import ROOT


def check(*files: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "service.cli", "config", "check", *files], cwd=ROOT,
                          capture_output=True, text=True, timeout=60)


def test_default_configuration_runs_the_simulated_scene() -> None:
    cfg = load_config(None)
    kinds = {s.kind for s in cfg.sensors}
    assert kinds == {"sim_rgbd", "sim_thermal", "sim_radar", "sim_laser"}  # no ToF: nothing in the default run reads it
    assert cfg.processes() == ["rgbd0", "thermal0", "radar0", "laser0", "fusion", "radar", "detect"]
    assert cfg.zenoh.listen == ["tcp/127.0.0.1:7447"] and not cfg.zenoh.multicast_scouting


def test_the_speed_filter_and_the_torso_s_flow_are_on_by_default_and_0_switches_them_off(tmp_path) -> None:
    detect = load_config(None).workers.detect
    assert (detect.speed_accel_sigma, detect.flow_sigma_px) == (6.0, 0.3)
    off = tmp_path / "off.toml"
    off.write_text("[workers.detect]\nspeed_accel_sigma = 0\nflow_sigma_px = 0\n")
    detect = load_config(off).workers.detect
    assert detect.speed_accel_sigma is None and detect.flow_sigma_px is None  # TOML has no null
    assert load_config(ROOT / "deploy" / "rigs" / "tof-radar.toml").workers.detect.flow_sigma_px is None  # measured: a trade


def test_wrong_type_unknown_key_and_missing_file_each_get_one_line(tmp_path) -> None:
    wrong = tmp_path / "wrong.toml"
    wrong.write_text('[workers.fusion]\nmax_skew_ms = "soon"\n')
    unknown = tmp_path / "unknown.toml"
    unknown.write_text('[workers.detect]\nmin_hitz = 3\n')
    missing = tmp_path / "missing.toml"
    r = check(str(wrong), str(unknown), str(missing))
    assert r.returncode == 1
    lines = r.stdout.strip().splitlines()
    assert len(lines) == 3, lines
    assert lines[0].startswith(f"{wrong}: workers.fusion.max_skew_ms:") and "'soon'" in lines[0]
    assert lines[1] == f"{unknown}: workers.detect.min_hitz: unknown key"
    assert lines[2] == f"{missing}: (file): no such file"


def test_a_good_file_checks_ok(tmp_path) -> None:
    good = tmp_path / "good.toml"
    good.write_text('robot = "r7"\n[sim]\nseed = 3\n[[sensors]]\nname = "rgbd0"\nkind = "sim_rgbd"\n'
                    '[workers.fusion]\nenabled = false\n[workers.radar]\nenabled = false\n[workers.detect]\nenabled = false\n')
    r = check(str(good))
    assert r.returncode == 0 and r.stdout.strip().splitlines() == [
        f"info: {good}: no process of the robot reads raw/rgbd/rgbd0 (sensors.rgbd0), sim/truth (sensors.rgbd0): "
        "for subscribers only", f"{good}: ok"]
    assert load_config(good).processes() == ["rgbd0"]


@pytest.mark.parametrize("toml, where", [
    ('[[sensors]]\nname = "a"\nkind = "sim_rgbd"\n[[sensors]]\nname = "a"\nkind = "sim_thermal"\n', "used twice"),
    ('[workers.fusion]\nrgbd = "nothere"\n', "workers.fusion.rgbd: reads raw/rgbd/nothere, which no enabled process publishes"),
    ('[workers.fusion]\nunified = "gray:2"\n', "weight must be 0.1 to 0.9"),
    ('[[sensors]]\nname = "x"\nkind = "lidar9000"\n', "sensors[0]"),
    ('robot = "has space"\n', "robot"),
    ('[workers.fusion]\nenabled = false\n', "workers.detect: reads fused/rgbd0, which only workers.fusion publishes"),
    ('[workers.radar]\nenabled = false\n',
     "workers.detect.radar_targets: reads radar/targets, which only workers.radar publishes, and it is disabled"),
    ('[workers.detect]\nlaser = "radar0"\n',
     "workers.detect.laser: reads raw/laser/radar0, but radar0 is a radar sensor (it publishes raw/radar/radar0)"),
    ('[workers.detect]\nspeed_accel_sigma = 0\n', "workers.detect.flow_sigma_px: flow_sigma_px needs speed_accel_sigma"),
    ('[supervisor]\nrequired = ["nobody"]\n', "supervisor.required: names ['nobody']"),
    ('[supervisor]\nprofile = "pi3"\n', "supervisor.profile: Input should be 'pi4', 'pi5' or 'jetson'"),
    ('[workers.radar.azimuth_noise]\nmin_rad = 0.2\n', "workers.radar.azimuth_noise: "),
    ('[sim\nseed = 1\n', "(syntax)"),
    ('[ros2]\ndomain_id = -1\n', "ros2.domain_id: Input should be greater than or equal to 0"),  # "ros2" is a kind too
    ('[ros2.topics.markers]\nrate_hz = 0\n', "ros2.topics.markers.rate_hz: Input should be greater than 0 (got 0)"),
])
def test_cross_field_and_syntax_problems_name_the_field(tmp_path, toml, where) -> None:
    p = tmp_path / "c.toml"
    p.write_text(toml)
    with pytest.raises(ConfigError) as exc:
        load_config(p)
    assert len(exc.value.problems) >= 1
    assert all(line.startswith(f"{p}: ") for line in exc.value.problems)
    assert where in "\n".join(exc.value.problems)


def test_a_ros_topics_table_changes_only_what_it_names() -> None:
    from service.config import FusewatchConfig

    topics = FusewatchConfig.model_validate({"ros2": {"topics": {"markers": {"rate_hz": 30}}}}).ros2.topics
    assert (topics.markers.name, topics.markers.rate_hz, topics.markers.reliability) == ("people/markers", 30, "reliable")


def test_a_profile_sets_what_the_file_leaves_unsaid_and_the_file_wins(tmp_path) -> None:
    p = tmp_path / "pi.toml"
    p.write_text('[supervisor]\nprofile = "pi4"\n')
    d = load_config(p).workers.detect
    assert (d.threads, d.max_rate_hz) == (3, 9.0)
    p.write_text('[supervisor]\nprofile = "pi4"\n[workers.detect]\nmax_rate_hz = 5\n')
    d = load_config(p).workers.detect
    assert (d.threads, d.max_rate_hz) == (3, 5.0)  # the file's own value, the profile's for the rest
    p.write_text('[supervisor]\nprofile = "jetson"\n')
    assert load_config(p).workers.detect.providers[0] == "TensorrtExecutionProvider"
    assert load_config(None).workers.detect.max_rate_hz is None  # no profile: every frame


def test_robot_override_from_the_command_line() -> None:
    assert load_config(None, {"robot": "other"}).robot == "other"
