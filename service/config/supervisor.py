from typing import Literal

from pydantic import Field, model_validator

from service.config.base import ConfigModel


class SupervisorSettings(ConfigModel):
    """How ``fusewatch run`` keeps its children going.

    A child that dies is started again after a back-off that doubles from ``backoff_first_s`` to
    ``backoff_max_s``. More than ``max_restarts`` restarts within ``restart_window_s``, or a child
    that fails at start (exit code 2: a bad configuration, a missing file or device), and it is
    failed: reported in health and the journal, and when it is ``required`` the supervisor stops
    everything and exits non-zero, so that systemd's restart policy takes over. A child that exits
    0 on its own (a recording played to its end) is finished, not restarted. A child whose health
    has not been heard for ``stall_after_s`` (``start_grace_s`` after it starts) has stopped
    responding: it is killed and restarted.
    """

    backoff_first_s: float = Field(0.2, gt=0, le=60)
    backoff_max_s: float = Field(10.0, gt=0, le=600)
    max_restarts: int = Field(5, ge=0, le=1000, description="restarts allowed within restart_window_s")
    restart_window_s: float = Field(60.0, gt=0, le=86400)
    stall_after_s: float = Field(3.0, ge=1.5, le=600, description="no health for this long: killed and restarted")
    start_grace_s: float = Field(60.0, gt=0, le=600, description="how long a new child may take to report health")
    required: list[str] | None = Field(
        None, description="processes whose failure stops the supervisor (exit 1); default: every process")
    cpus: Literal["auto", "off"] | dict[str, list[int]] = Field(
        "auto", description="CPUs per process ('*': every process not named), e.g. {detect = [3], '*' = [0, 1, 2]}; "
                            "auto: with an ONNX detector, the frame path (fusion, detect) has the last core to "
                            "itself (and the others too); off: the kernel decides")

    @model_validator(mode="after")
    def _backoff(self) -> "SupervisorSettings":
        if self.backoff_max_s < self.backoff_first_s:
            raise ValueError("backoff_max_s is less than backoff_first_s")
        if isinstance(self.cpus, dict):
            for name, ids in self.cpus.items():
                if not ids or min(ids) < 0:
                    raise ValueError(f"cpus.{name}: give one or more CPU numbers (0, 1, ...)")
        return self
