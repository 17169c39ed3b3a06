from typing import Literal

from pydantic import Field, model_validator

from service.config.base import ConfigModel


class SupervisorSettings(ConfigModel):
    """How ``fusewatch run`` keeps its children going.

    A child that dies is started again after a back-off that doubles from ``backoff_first_s`` to
    ``backoff_max_s``. After ``max_restarts`` restarts within ``restart_window_s`` it is in a crash
    loop (as Kubernetes' CrashLoopBackOff): still restarted, the back-off doubling on from
    ``backoff_max_s`` to ``crashloop_max_s``, said in health (``<name>-crashloop``), the rest running;
    once it has run 30 s it is out of the loop and back to the first back-off. Only a ``required``
    process (none by default) is failed instead, and the supervisor then stops everything and exits
    1 so that systemd starts the whole service afresh. A child that fails at start (exit code 2: a
    bad configuration, a missing file or device) is failed, not restarted (and, when required,
    stops the service the same way). A child that exits
    0 on its own (a recording played to its end) is finished, not restarted. A child whose health
    has not been heard for ``stall_after_s`` (``start_grace_s`` after it starts) has stopped
    responding, as has one the kernel says is stopped by a signal for ``stopped_after_s``: it is
    killed and restarted.
    """

    backoff_first_s: float = Field(0.2, gt=0, le=60)
    backoff_max_s: float = Field(10.0, gt=0, le=600)
    max_restarts: int = Field(5, ge=0, le=1000, description="restarts allowed within restart_window_s")
    restart_window_s: float = Field(60.0, gt=0, le=86400)
    crashloop_max_s: float = Field(300.0, gt=0, le=86400, description="the crash loop's back-off cap")
    stall_after_s: float = Field(3.0, ge=1.5, le=600, description="no health for this long: killed and restarted")
    stopped_after_s: float = Field(1.0, ge=0.5, le=600, description="stopped by a signal (SIGSTOP: state T in /proc) "
                                                                   "this long: killed and restarted")
    start_grace_s: float = Field(60.0, gt=0, le=600, description="how long a new child may take to report health")
    required: list[str] = Field(
        default_factory=list, description="processes whose crash loop or failure at start stops the supervisor "
                                          "(exit 1, for systemd to restart everything); default none")
    profile: Literal["pi4", "pi5", "jetson"] | None = Field(
        None, description="settings for the computer it runs on (service/config/profiles.py), under the file's own")
    cpus: Literal["auto", "off"] | dict[str, list[int]] = Field(
        "auto", description="CPUs per process ('*': every process not named), e.g. {detect = [3], '*' = [0, 1, 2]}; "
                            "auto: with an ONNX detector, the frame path (fusion, detect) has the last core to "
                            "itself (and the others too); off: the kernel decides")

    @model_validator(mode="after")
    def _backoff(self) -> "SupervisorSettings":
        if self.backoff_max_s < self.backoff_first_s:
            raise ValueError("backoff_max_s is less than backoff_first_s")
        if self.crashloop_max_s < self.backoff_max_s:
            raise ValueError("crashloop_max_s is less than backoff_max_s")
        if isinstance(self.cpus, dict):
            for name, ids in self.cpus.items():
                if not ids or min(ids) < 0:
                    raise ValueError(f"cpus.{name}: give one or more CPU numbers (0, 1, ...)")
        return self
