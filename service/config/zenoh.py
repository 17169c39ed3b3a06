from typing import Literal

from pydantic import Field

from service.config.base import ConfigModel

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"


class TlsSettings(ConfigModel):
    """This robot's (or viewer's) fleet certificate, from ``fusewatch certs issue NAME``: fleet
    links are then TLS with mutual authentication, and the router's access control knows it by the
    certificate's name."""

    ca: str = Field(description="the fleet CA's certificate (ca.crt)")
    cert: str = Field(description="this robot's or viewer's certificate (NAME.crt)")
    key: str = Field(description="its private key (NAME.key)")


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
    tls: TlsSettings | None = Field(None, description="fleet links over TLS (connect endpoints tls/HOST:PORT)")
    # Zenoh's default, 16 MB a process that publishes frames, was 43 MB of the default run's 337 MB
    # (each pool's pages counted once touched, in the publisher and its readers); 8 MB: 308 MB,
    # 4 MB: 294 MB, latency and CPU the same (docs/PERFORMANCE.md); off: 240 MB, but p50 17 -> 32 ms
    shm_pool_mb: float = Field(4.0, ge=0, le=1024, description="each process's shared-memory pool for large messages "
                               "(frames go to local readers without a copy through the socket); holds a 640x480 "
                               "fused frame (3.7 MB): give about twice your largest frame; 0: off")
