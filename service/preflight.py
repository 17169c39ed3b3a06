"""The files and devices a configuration names: readable and valid, checked before anything starts
(the validators do no I/O, so a configuration can be checked on another machine)."""

from __future__ import annotations

from pathlib import Path

from service.config.models import FusewatchConfig
from service.errors import CalibrationError, ConfigError


def absent_devices(cfg: FusewatchConfig) -> list[str]:
    """Devices the enabled sensors name that are not there now (their drivers wait for them)."""
    return [line for s in cfg.sensors if s.enabled for line in s.absent()]


def check_files(cfg: FusewatchConfig) -> None:
    """Raise ConfigError with one line per file or device that is missing, unreadable or invalid."""
    from service.fusion.calibration import load_calibration

    problems = [line for s in cfg.sensors if s.enabled for line in s.problems()]
    tls = cfg.zenoh.tls
    if tls is not None:
        problems += [f"{path}: (file): no such file (zenoh.tls.{name}); `fusewatch certs` makes it"
                     for name, path in (("ca", tls.ca), ("cert", tls.cert), ("key", tls.key)) if not Path(path).is_file()]
    if cfg.workers.fusion.enabled and cfg.workers.fusion.calibration:
        try:
            load_calibration(cfg.workers.fusion.calibration)
        except CalibrationError as exc:
            problems.append(str(exc))
    terrain = cfg.workers.terrain
    for name, cam in (("color_omni", terrain.color_omni), ("thermal_omni", terrain.thermal_omni)):
        if terrain.enabled and cam is not None and cam.model:
            from service.terrain.omni import load_omni_model

            try:
                load_omni_model(cam.model)
            except CalibrationError as exc:
                problems.append(f"{exc} (workers.terrain.{name}.model)")
    model = cfg.workers.detect.model
    if cfg.workers.detect.enabled and model and not Path(model).is_file():
        problems.append(f"{model}: (model): no such file (workers.detect.model)")
    from service.placement import placement  # CPUs named that this machine does not have

    try:
        placement(cfg)
    except ConfigError as exc:
        problems += exc.problems
    if problems:
        raise ConfigError(problems)
