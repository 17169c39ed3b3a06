"""Configuration: one TOML file validated by pydantic; the default runs the simulated scene."""

from service.config.load import load_config, problems_of, replace_sensors
from service.config.models import (
    DetectWorker,
    FusewatchConfig,
    FusionWorker,
    RadarWorker,
    SimScene,
    Workers,
    ZenohSettings,
)

__all__ = [
    "DetectWorker",
    "FusewatchConfig",
    "FusionWorker",
    "RadarWorker",
    "SimScene",
    "Workers",
    "ZenohSettings",
    "load_config",
    "problems_of",
    "replace_sensors",
]
