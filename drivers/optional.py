"""Drivers whose library is an optional extra or a system package: say in one line what to install."""

from __future__ import annotations

import importlib
import importlib.util
from types import ModuleType

from service.errors import DriverError


def missing(module: str, sensor: str, kind: str, install: str) -> list[str]:
    """The problem line when MODULE cannot be imported (for ``problems()``: config check and run)."""
    if importlib.util.find_spec(module) is not None:
        return []
    return [f"sensors.{sensor}: kind {kind!r} needs the Python module {module!r}: {install}"]


def load(module: str, kind: str, install: str) -> ModuleType:
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        raise DriverError(f"kind {kind!r} needs the Python module {module!r} ({exc}): {install}") from None
