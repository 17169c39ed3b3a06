"""``fusewatch devices``: what is plugged in, which driver takes it, a [[sensors]] block that is a
valid configuration; and the udev rules, which are the drivers' own device list."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import tomllib

from service.config import FusewatchConfig
from service.tools.devices import Device, identify, sensors_block, udev_rules, usb_devices
from tests.conftest import ROOT


def test_the_udev_rules_in_deploy_are_exactly_the_devices_the_drivers_take() -> None:
    assert (ROOT / "deploy" / "99-fusewatch.rules").read_text() == udev_rules()
    rules = udev_rules()
    assert 'ATTRS{idVendor}=="289d", ATTRS{idProduct}=="0011"' in rules  # the Seek Compact Pro
    assert 'ATTRS{idVendor}=="289d", MODE' not in rules  # not every device of the vendor
    assert 'SYMLINK+="fusewatch/rplidar-$env{ID_USB_INTERFACE_NUM}"' in rules
    # a UVC thermal camera is read through its video node: the video group, and a stable name
    assert 'SUBSYSTEM=="video4linux", ATTRS{idVendor}=="1e4e", ATTRS{idProduct}=="0100", ATTR{index}=="0", ' \
           'SYMLINK+="fusewatch/lepton", MODE="0660", GROUP="video"' in rules


def test_devices_found_get_their_driver_and_a_block_that_is_a_valid_configuration(tmp_path: Path) -> None:
    sys_usb = tmp_path / "usb"
    for name, vid, pid, serial in (("1-1", "289d", "0011", "SK123"), ("1-2", "045e", "02ae", ""), ("1-3", "045e", "02b0", ""),
                                   ("1-4", "046d", "c52b", "")):
        d = sys_usb / name
        d.mkdir(parents=True)
        (d / "idVendor").write_text(vid + "\n")
        (d / "idProduct").write_text(pid + "\n")
        (d / "serial").write_text(serial)
    found = usb_devices(sys_usb) + [
        Device("serial", "/dev/serial/by-id/usb-Silicon_Labs_CP2102-if00-port0", 0x10C4, 0xEA60, fields={"interface": "0"}),
        Device("serial", "/dev/ttyACM1", 0x0451, 0xBEF3, fields={"interface": "3"}),
        Device("serial", "/dev/ttyACM0", 0x0451, 0xBEF3, fields={"interface": "0"}),
        Device("video", "/dev/video0", description="UVC Camera"),
        Device("video", "/dev/video2", 0x1E4E, 0x0100, "PT2-1", "PureThermal (fw:v1.3.0)"),
        Device("video", "/dev/video4", 0x0BDA, 0x5830, "", "USB Camera"),
    ]
    devices = identify(found)
    assert [d.kind for d in devices] == ["seek", "kinect", "kinect", None, "rplidar", "ti_mmwave", "ti_mmwave", "camera",
                                           "lepton", "infiray"]
    block = sensors_block(devices)
    doc = tomllib.loads(block)
    sensors = {s["name"]: s for s in doc["sensors"]}
    assert sensors["thermal0"] == {"name": "thermal0", "kind": "seek", "model": "compact_pro", "serial": "SK123"}
    assert sensors["rgbd0"]["kind"] == "kinect"
    assert sensors["rgbd1"] == {"name": "rgbd1", "kind": "camera", "source": "/dev/video0"}
    assert sensors["laser0"]["port"].endswith("CP2102-if00-port0")
    assert sensors["radar0"]["cli_port"] == "/dev/ttyACM0" and sensors["radar0"]["data_port"] == "/dev/ttyACM1"
    assert sensors["thermal1"] == {"name": "thermal1", "kind": "lepton", "serial": "PT2-1"}  # found by its ids, not its node
    assert sensors["thermal2"]["kind"] == "infiray" and "# 0bda:5830 is the id of a Realtek UVC bridge" in block
    assert len(doc["sensors"]) == 7  # the Kinect's motor is part of the Kinect
    cfg = FusewatchConfig.model_validate({"sensors": doc["sensors"], "workers": {"fusion": {"enabled": False},
                                                                                  "radar": {"enabled": False},
                                                                                  "detect": {"enabled": False}}})
    assert [s.kind for s in cfg.sensors] == ["seek", "kinect", "rplidar", "ti_mmwave", "camera", "lepton", "infiray"]


def test_fusewatch_devices_runs_on_this_machine() -> None:
    r = subprocess.run([sys.executable, "-m", "service.cli", "devices"], cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and r.stdout.strip()


def test_an_i2c_sensor_is_found_at_its_address_when_asked_and_gets_its_block(tmp_path: Path) -> None:
    """``--i2c`` probes each bus for the addresses the I2C drivers name: here bus 1 holds an
    (emulated) MLX90640 at 0x33, bus 3 nothing that answers."""
    from drivers.mlx90640.emulator import Mlx90640Emulator, uniform_scene
    from service.tools.devices import i2c_devices

    for n in (1, 3):
        (tmp_path / f"i2c-{n}").mkdir()
    sensor = Mlx90640Emulator(uniform_scene(25.0))
    nothing = Mlx90640Emulator(uniform_scene(25.0))
    nothing.unplug()
    found = identify(i2c_devices(lambda n: sensor if n == 1 else nothing, root=tmp_path))
    assert [(d.path, d.kind) for d in found] == [("/dev/i2c-1", "mlx90640")]
    doc = tomllib.loads(sensors_block(found))
    assert doc["sensors"] == [{"name": "thermal0", "kind": "mlx90640", "bus": 1}]
    FusewatchConfig.model_validate({"sensors": doc["sensors"], "workers": {"fusion": {"enabled": False},
                                                                           "radar": {"enabled": False},
                                                                           "detect": {"enabled": False}}})
