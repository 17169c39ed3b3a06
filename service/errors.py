"""Errors fusewatch raises on purpose; each message says what was found and what to do."""

from schemas.base import FusewatchError, SchemaError


class ConfigError(FusewatchError):
    """A configuration file that cannot be used. ``problems`` holds one line per problem."""

    def __init__(self, problems: list[str]) -> None:
        super().__init__("\n".join(problems))
        self.problems = problems


class CalibrationError(FusewatchError):
    """A calibration file or procedure that cannot be used."""


class DriverError(FusewatchError):
    """A sensor driver that cannot reach or read its device."""


__all__ = ["CalibrationError", "ConfigError", "DriverError", "FusewatchError", "SchemaError"]
