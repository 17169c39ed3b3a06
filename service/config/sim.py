from typing import Literal

from pydantic import Field

from service.config.base import ConfigModel


class SimScene(ConfigModel):
    """The simulated scene every sim driver renders; deterministic for a seed."""

    seed: int = Field(7, ge=0)
    scenario: Literal["default", "dark", "glass", "far", "target", "empty"] = "default"
    people: int = Field(4, ge=0, le=20)
    ambient_c: float = Field(22.0, ge=-30, le=50)
    epoch_ns: int = Field(0, ge=0, description="scene time zero; 0 = set by the supervisor at start")
    one_process: bool = Field(
        True, description="run the simulated sensors together as one process, 'sim' (each in its own thread, "
                          "health and liveliness as its own): a process costs about 20 MB. false: one process "
                          "each, as real drivers always are")
