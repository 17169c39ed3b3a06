"""``fusewatch devices``: the USB devices, serial ports and cameras present (and with ``--i2c``
the I2C sensors that answer at their addresses), which driver takes each, and a ``[[sensors]]``
block to paste; ``--udev`` prints the udev rules for every device a driver takes
(deploy/99-fusewatch.rules is that output)."""

from __future__ import annotations

import argparse
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path

from drivers.device import DeviceFault
from drivers.i2c_bus import I2CBus, LinuxI2C, answers, close_bus
from drivers.uvc import SYS_VIDEO, capture_nodes
from service.config.kinds import drivers

SYS_USB = Path("/sys/bus/usb/devices")
BY_ID = Path("/dev/serial/by-id")
SYS_I2C = Path("/sys/class/i2c-dev")
SERIAL_LINK = "fusewatch/{kind}-$env{{ID_USB_INTERFACE_NUM}}"  # what the udev rules name a driver's port


@dataclass
class Device:
    bus: str  # usb | serial | video | i2c
    path: str  # device node, or bus-port for a USB device
    vid: int | None = None
    pid: int | None = None
    serial: str = ""
    description: str = ""
    kind: str | None = None
    fields: dict[str, str] = field(default_factory=dict)

    @property
    def ids(self) -> str:
        return f"{self.vid:04x}:{self.pid:04x}" if self.vid is not None and self.pid is not None else "-"


def _read(p: Path) -> str:
    try:
        return p.read_text().strip()
    except OSError:
        return ""


def usb_devices(root: Path = SYS_USB) -> list[Device]:
    """From sysfs: no libusb needed, and nothing is opened."""
    out = []
    for d in sorted(root.glob("*")) if root.is_dir() else []:
        vid, pid = _read(d / "idVendor"), _read(d / "idProduct")
        if vid and pid:
            out.append(Device("usb", d.name, int(vid, 16), int(pid, 16), _read(d / "serial"),
                              " ".join(x for x in (_read(d / "manufacturer"), _read(d / "product")) if x)))
    return out


def serial_ports() -> list[Device]:
    from serial.tools import list_ports

    links = {p.resolve(): p for p in BY_ID.iterdir()} if BY_ID.is_dir() else {}
    out = []
    for p in list_ports.comports():
        if p.vid is None:
            continue  # a built-in UART: no driver can tell what is on it
        path = str(links.get(Path(p.device).resolve(), p.device))
        out.append(Device("serial", path, p.vid, p.pid, p.serial_number or "", p.description or "",
                          fields={"interface": (p.location or "").rsplit(".", 1)[-1] if p.location else ""}))
    return out


def video_devices(root: Path = SYS_VIDEO) -> list[Device]:
    return [Device("video", c.node, c.vid, c.pid, c.serial, c.name) for c in capture_nodes(root)]


def i2c_devices(open_bus: Callable[[int], I2CBus] = LinuxI2C, root: Path = SYS_I2C) -> list[Device]:
    """Every address a driver names, probed on every I2C bus. Asked for (``--i2c``), not done
    by default: a read may upset a device that is not what the address usually holds."""
    addresses = {a: (k.kind, f) for k in drivers().values() for a, f in k.spec.i2c_addresses.items()}
    out = []
    for n in sorted(int(p.name[4:]) for p in root.glob("i2c-*") if p.name[4:].isdigit()) if addresses else []:
        try:
            bus = open_bus(n)
        except DeviceFault:
            continue  # no permission, or gone: `doctor` says which
        for address, (kind, fields) in sorted(addresses.items()):
            if answers(bus, address):
                out.append(Device("i2c", f"/dev/i2c-{n}", description=f"a device at 0x{address:02x}", kind=kind,
                                  fields={"bus": str(n), **fields}))
        close_bus(bus)
    return out


def identify(found: Iterable[Device]) -> list[Device]:
    """Which driver kind takes each device (None: none does)."""
    tables = {bus: {ids: (k.kind, f) for k in drivers().values() for ids, f in getattr(k.spec, f"{bus}_ids").items()}
              for bus in ("usb", "serial", "video")}
    out = []
    for d in found:
        hit = tables[d.bus].get((d.vid or 0, d.pid or 0)) if d.bus in tables else None
        if hit is not None:
            d.kind, implied = hit[0], dict(hit[1])
            d.fields = {**d.fields, **implied}
        elif d.bus == "video":
            d.kind = "camera"
        out.append(d)
    return out


def sensors_block(devices: list[Device]) -> str:
    """A [[sensors]] entry for each device a driver takes (a TI radar's two ports are one sensor)."""
    counts: dict[str, int] = {}
    lines: list[str] = []
    ti_ports = [d for d in devices if d.kind == "ti_mmwave"]
    for d in devices:
        if d.kind is None or d.fields.get("part") or (d.kind == "ti_mmwave" and d is not ti_ports[0]):
            continue
        kind = drivers()[d.kind]
        cls = kind.sensor or d.kind
        name = f"{cls}{counts.get(cls, 0)}"
        counts[cls] = counts.get(cls, 0) + 1
        lines += ["[[sensors]]", f'name = "{name}"', f'kind = "{d.kind}"']
        lines += [f'{k} = "{v}"' for k, v in d.fields.items() if k not in ("interface", "part", "bus")]
        if d.kind == "ti_mmwave":
            ports = sorted(ti_ports, key=lambda p: p.fields.get("interface", ""))
            lines += [f'cli_port = "{ports[0].path}"', f'data_port = "{ports[-1].path}"']
        elif d.bus == "serial":
            lines.append(f'port = "{d.path}"')
        elif d.bus == "i2c":
            lines.append(f"bus = {d.fields['bus']}")
        elif d.bus == "video" and not kind.spec.video_ids:
            lines.append(f'source = "{d.path}"')  # a colour camera: its node (a UVC thermal driver finds its own)
        elif d.serial and "serial" in kind.spec.model_fields:
            lines.append(f'serial = "{d.serial}"')
        if kind.spec.id_note:
            lines.append(f"# {kind.spec.id_note}")
        lines.append("")
    return "\n".join(lines)


def udev_rules() -> str:
    """Access for the service's groups (plugdev for libusb devices, dialout for ports) and stable
    port names, for exactly the devices the drivers take."""
    lines = ["# udev rules for the devices fusewatch's drivers take: `fusewatch devices --udev` writes this file.",
             "# Install to /etc/udev/rules.d/ and `sudo udevadm control --reload && sudo udevadm trigger`."]
    for k in sorted(drivers().values(), key=lambda k: k.kind):
        for (vid, pid), f in sorted(k.spec.usb_ids.items()):
            part = f" ({f['part']})" if "part" in f else ""
            lines.append(f"# {k.kind}{part}")
            lines.append(f'SUBSYSTEM=="usb", ATTRS{{idVendor}}=="{vid:04x}", ATTRS{{idProduct}}=="{pid:04x}", '
                         'MODE="0660", GROUP="plugdev"')
        for (vid, pid), _ in sorted(k.spec.video_ids.items()):
            lines.append(f"# {k.kind}: /dev/fusewatch/{k.kind}")
            lines.append(f'SUBSYSTEM=="video4linux", ATTRS{{idVendor}}=="{vid:04x}", ATTRS{{idProduct}}=="{pid:04x}", '
                         f'ATTR{{index}}=="0", SYMLINK+="fusewatch/{k.kind}", MODE="0660", GROUP="video"')
        for (vid, pid), _ in sorted(k.spec.serial_ids.items()):
            lines.append(f"# {k.kind}: /dev/{SERIAL_LINK.format(kind=k.kind).replace('$env{ID_USB_INTERFACE_NUM}', 'NN')}")
            lines.append(f'SUBSYSTEM=="tty", ATTRS{{idVendor}}=="{vid:04x}", ATTRS{{idProduct}}=="{pid:04x}", '
                         f'SYMLINK+="{SERIAL_LINK.format(kind=k.kind)}", MODE="0660", GROUP="dialout"')
    return "\n".join(lines) + "\n"


def table(devices: list[Device]) -> str:
    rows = [(d.bus, d.path, d.ids, d.kind or "-", d.description) for d in devices]
    widths = [max(len(r[i]) for r in rows + [("bus", "device", "ids", "driver", "")]) for i in range(4)]
    head = ("bus", "device", "ids", "driver", "what")
    return "\n".join("  ".join(c.ljust(w) for c, w in zip(r[:4], widths)) + "  " + r[4] for r in [head, *rows])


def cmd_devices(args: argparse.Namespace) -> int:
    if args.udev:
        print(udev_rules(), end="")
        return 0
    found = identify([*usb_devices(), *serial_ports(), *video_devices(), *(i2c_devices() if args.i2c else [])])
    print(table(found) if found else "no USB devices, serial ports or cameras found")
    block = sensors_block(found)
    print("\n# paste into the configuration:\n" + block if block else "\nno device here that a fusewatch driver takes")
    return 0


def add_command(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser("devices", help="USB devices, serial ports and cameras present, the driver for each, "
                                       "and a [[sensors]] block")
    p.add_argument("--udev", action="store_true", help="print the udev rules for every device a driver takes")
    p.add_argument("--i2c", action="store_true", help="also probe the I2C buses for the addresses the I2C drivers "
                                                      "name (a one-byte read at each: the MLX90640's 0x33)")
    p.set_defaults(func=cmd_devices)
