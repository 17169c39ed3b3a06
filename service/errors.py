"""Errors fusewatch raises on purpose; each message says what was found and what to do."""

from schemas.base import FusewatchError, SchemaError

# The exit code of a process that cannot start (a configuration, file, device or endpoint that
# cannot be used): starting it again will not help, so the supervisor does not.
EXIT_CANNOT_START = 2


class ConfigError(FusewatchError):
    """A configuration file that cannot be used. ``problems`` holds one line per problem."""

    def __init__(self, problems: list[str]) -> None:
        super().__init__("\n".join(problems))
        self.problems = problems


class CalibrationError(FusewatchError):
    """A calibration file or procedure that cannot be used."""


class DriverError(FusewatchError):
    """A sensor driver that cannot reach or read its device."""


__all__ = ["EXIT_CANNOT_START", "CalibrationError", "ConfigError", "DriverError", "FusewatchError", "SchemaError"]
