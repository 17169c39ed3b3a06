from typing import Literal

from pydantic import Field

from service.config.base import ConfigModel

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"


class ZenohSettings(ConfigModel):
    """How processes reach each other.

    The supervisor listens on ``listen``; every child process, dashboard and tool connects there.
    A fleet adds a router's endpoint to ``connect``. Multicast scouting is off by default so that
    nothing depends on multicast working on the network.
    """

    mode: Literal["peer", "client", "router"] = Field("peer", description="zenoh session mode of the supervisor")
    listen: list[str] = Field(default_factory=lambda: [DEFAULT_ENDPOINT], description="endpoints the supervisor listens on")
    connect: list[str] = Field(default_factory=list, description="extra endpoints to connect to (a fleet router)")
    multicast_scouting: bool = Field(False, description="zenoh multicast scouting")
