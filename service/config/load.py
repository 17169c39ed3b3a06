"""Reading a TOML file into a FusewatchConfig, with one line per problem."""

from __future__ import annotations

import re
import sys
from pathlib import Path
from typing import Any

from pydantic import ValidationError

from service.config.kinds import drivers
from service.config.models import FusewatchConfig
from service.config.profiles import with_profile
from service.errors import ConfigError

CROSS_FIELD = re.compile(r"^([A-Za-z_][\w.\[\]]*): (.*)$", re.S)

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Jetson images still ship 3.10
    import tomli as tomllib


def _loc(loc: tuple[Any, ...]) -> str:
    out, after_index = "", False
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        elif after_index and part in drivers():
            pass  # the discriminator tag pydantic adds after a sensor's index; the index says which
        else:
            out += ("." if out else "") + str(part)
        after_index = isinstance(part, int)
    return out or "(top level)"


def problems_of(path: str | Path, exc: ValidationError) -> list[str]:
    lines = []
    for err in exc.errors():
        msg = err["msg"].removeprefix("Value error, ")
        where = _loc(tuple(err["loc"]))
        if not err["loc"] and (m := CROSS_FIELD.match(msg)):  # a check across fields names its field first
            where, msg = m.group(1), m.group(2)
        if err["type"] == "extra_forbidden":
            msg = "unknown key"
        elif "input" in err and err["type"] not in ("missing",) and not isinstance(err["input"], (dict, list)):
            msg = f"{msg} (got {err['input']!r})"
        lines.append(f"{path}: {where}: {msg}")
    return lines


def load_config(path: str | Path | None, overrides: dict[str, Any] | None = None) -> FusewatchConfig:
    """Load and validate a config file (None = the default, simulated scene).

    ``overrides`` are top-level keys set after reading (``robot`` from ``--robot``, say).

    Raises
    ------
    ConfigError
        with one ``FILE: field: problem`` line per problem.
    """
    data: dict[str, Any] = {}
    where = str(path) if path else "(defaults)"
    if path is not None:
        p = Path(path)
        try:
            data = tomllib.loads(p.read_text(encoding="utf-8"))
        except FileNotFoundError:
            raise ConfigError([f"{p}: (file): no such file"]) from None
        except (OSError, UnicodeDecodeError) as exc:
            raise ConfigError([f"{p}: (file): cannot read: {exc}"]) from None
        except tomllib.TOMLDecodeError as exc:
            raise ConfigError([f"{p}: (syntax): {exc}"]) from None
    for key, value in (overrides or {}).items():
        if value is not None:
            data[key] = value
    try:
        return FusewatchConfig.model_validate(with_profile(data))
    except ValidationError as exc:
        raise ConfigError(problems_of(where, exc)) from None


def replace_sensors(cfg: FusewatchConfig, specs: dict[str, dict[str, Any]]) -> FusewatchConfig:
    """CFG with each sensor named in SPECS replaced by that spec (a driver in place of a simulated
    sensor, a replay in place of a driver), validated as a file's would be."""
    raw: dict[str, Any] = cfg.model_dump()
    missing = set(specs) - {s["name"] for s in raw["sensors"]}
    if missing:
        raise ConfigError([f"(sensors): no sensor {name!r} to replace" for name in sorted(missing)])
    raw["sensors"] = [{"name": s["name"], **specs[s["name"]]} if s["name"] in specs else s for s in raw["sensors"]]
    return FusewatchConfig.model_validate(raw)
