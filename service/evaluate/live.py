"""A rig through real processes: ``fusewatch run`` on its simulated sensors (its own process tree,
on a free loopback port), and beside it a subscriber of ``people`` that scores what it receives
against the simulator's truth of the same capture, by the scoring every rig has
(rig_run.score_frames). What the one-clock run cannot show shows here: frames the workers skip
on a busy machine, transport, each process's own clock."""

from __future__ import annotations

import os
import signal
import subprocess
import tempfile
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar

import tomli_w
import zenoh
from pydantic import BaseModel

from schemas import Message, People, SchemaError, SimTruth, decode
from service.config import FusewatchConfig, load_config
from service.errors import FusewatchError
from service.evaluate.rig_run import score_frames, truth_view
from service.evaluate.scoring import Score
from service.runtime.children import start_fusewatch

M = TypeVar("M", bound=Message)
ROOT = Path(__file__).resolve().parents[2]
START_TIMEOUT_S = 120.0  # imports, the model, the first frames, on a busy two-core machine


def _toml_ready(value: Any) -> Any:
    """A configuration as TOML can hold it: TOML has no null, so a field left None is left out,
    and one switched off where its default is on is written 0 (the configuration's "off")."""
    if isinstance(value, BaseModel):
        out = {}
        for name, info in type(value).model_fields.items():
            v = getattr(value, name)
            if v is None:
                if info.default is not None:
                    out[name] = 0
                continue
            out[name] = _toml_ready(v)
        return out
    if isinstance(value, (list, tuple)):
        return [_toml_ready(v) for v in value]
    if isinstance(value, dict):
        return {k: _toml_ready(v) for k, v in value.items() if v is not None}
    return value


def write_config(cfg: FusewatchConfig, path: Path) -> Path:
    """CFG as a TOML file `fusewatch run` reads back to the same configuration."""
    path.write_text(tomli_w.dumps(_toml_ready(cfg)))
    if load_config(path) != cfg:
        raise FusewatchError(f"{path}: the configuration does not read back the same from TOML")
    return path


class Service:
    """``fusewatch run`` on CFG in its own process group, stopped on exit (and its log kept)."""

    def __init__(self, cfg: FusewatchConfig, workdir: Path) -> None:
        from service.bus import free_endpoint

        self.endpoint = free_endpoint()
        cfg = cfg.model_copy(deep=True)
        cfg.zenoh.listen = [self.endpoint]
        self.cfg = cfg
        self.log = workdir / "run.log"
        path = write_config(cfg, workdir / "rig.toml")
        with open(self.log, "wb") as out:
            self.popen = start_fusewatch("run", "--config", str(path), stdout=out, stderr=subprocess.STDOUT)

    def session(self) -> zenoh.Session:
        from service.bus import zenoh_config

        return zenoh.open(zenoh_config("peer", listen=["tcp/127.0.0.1:0"], connect=[self.endpoint]))

    def check(self) -> None:
        """Raise if the service has ended (with the end of its log)."""
        if self.popen.poll() is not None:
            raise FusewatchError(f"fusewatch run ended (exit {self.popen.returncode}); its log ends:\n{self.log_tail()}")

    def log_tail(self, lines: int = 15) -> str:
        return "\n".join(self.log.read_text(errors="replace").splitlines()[-lines:]) if self.log.exists() else ""

    def __enter__(self) -> Service:
        return self

    def __exit__(self, *exc: object) -> None:
        if self.popen.poll() is None:
            os.killpg(self.popen.pid, signal.SIGTERM)
            try:
                self.popen.wait(20)
            except subprocess.TimeoutExpired:
                os.killpg(self.popen.pid, signal.SIGKILL)
                self.popen.wait()


class PeopleWithTruth:
    """``people`` and ``sim/truth`` of ROBOT as a subscriber receives them, paired by capture stamp."""

    def __init__(self, z: zenoh.Session, robot: str) -> None:
        self.people: dict[int, People] = {}
        self.truths: dict[int, SimTruth] = {}
        self.malformed = 0  # messages that did not decode: counted, dropped
        self.lock = threading.Lock()
        self.subs = [z.declare_subscriber(f"fusewatch/{robot}/people", self._keeper(self.people, People)),
                     z.declare_subscriber(f"fusewatch/{robot}/sim/truth", self._keeper(self.truths, SimTruth))]

    def _keeper(self, into: dict[int, M], schema: type[M]) -> Callable[[zenoh.Sample], None]:
        """A callback keeping each SCHEMA message's body INTO, by capture stamp."""
        def keep(s: zenoh.Sample) -> None:
            try:
                env = decode(s.payload.to_bytes(), schema)
            except SchemaError:
                self.malformed += 1
                return
            with self.lock:
                into[env.header.stamp_ns] = env.body
        return keep

    def span(self) -> tuple[int, int] | None:
        """The first and last capture stamp of the people received (None: none yet)."""
        with self.lock:
            return (min(self.people), max(self.people)) if self.people else None

    def frames(self) -> list[tuple[People, SimTruth]]:
        with self.lock:
            return [(self.people[k], self.truths[k]) for k in sorted(self.people) if k in self.truths]

    def stamped(self) -> list[tuple[int, People, SimTruth | None]]:
        """(capture stamp, people, that capture's truth) for every people message received."""
        with self.lock:
            return [(k, self.people[k], self.truths.get(k)) for k in sorted(self.people)]

    def truth_stamps(self) -> list[int]:
        with self.lock:
            return sorted(self.truths)


def live_config(cfg: FusewatchConfig, seed: int, robot: str, epoch_ns: int = 0,
                simulated_only: bool = True) -> FusewatchConfig:
    """The rig on scene SEED as ROBOT, on the wall clock from ``epoch_ns`` (0: the supervisor's
    start), with the truth published by the sensor it is scored on. ``simulated_only=False``
    lets a driver stand in for a simulated sensor (an emulated device showing the same scene)."""
    real = [s.name for s in cfg.sensors if s.enabled and not s.simulated]
    if real and simulated_only:
        raise FusewatchError(f"{', '.join(real)}: not a simulated sensor; a rig is scored on the simulated scene")
    truth_from, _ = truth_view(cfg)
    raw: dict[str, Any] = cfg.model_dump()
    raw["robot"] = robot
    raw["sim"].update(seed=seed, epoch_ns=epoch_ns)
    for s in raw["sensors"]:
        if s["name"] == truth_from:
            s["publish_truth"] = True
    return FusewatchConfig.model_validate(raw)


@dataclass
class LiveScore:
    """A live run's score, and how much of the scene reached the subscriber."""

    score: Score
    truth_frames: int  # captures in the scored window (each has a truth)
    people_frames: int  # of them, those a people message came for (the rest the workers skipped)
    frames: list[tuple[int, People, SimTruth | None]] = field(default_factory=list, repr=False)  # all received

    def summary(self) -> dict[str, float]:
        return {**self.score.summary(), "truth_frames": self.truth_frames, "people_frames": self.people_frames,
                "published_share": round(self.people_frames / max(self.truth_frames, 1), 4)}


class LiveRig:
    """A rig on scene SEED through real processes, with a session beside it (to which more
    subscribers may be added) taking in its people and truth."""

    def __init__(self, cfg: FusewatchConfig, seed: int, robot: str | None = None, epoch_ns: int = 0,
                 simulated_only: bool = True) -> None:
        self.robot = robot or f"eval{seed}"
        self.cfg = live_config(cfg, seed, self.robot, epoch_ns, simulated_only)
        self.truth_view = truth_view(self.cfg)[1]
        self._tmp = tempfile.TemporaryDirectory(prefix="fusewatch-live-")
        self.service = Service(self.cfg, Path(self._tmp.name))
        try:
            self.session = self.service.session()
        except Exception:
            self.service.__exit__()
            raise
        self.got = PeopleWithTruth(self.session, self.robot)

    def __enter__(self) -> LiveRig:
        return self

    def __exit__(self, *exc: object) -> None:
        self.session.close()
        self.service.__exit__()
        self._tmp.cleanup()

    def _wait(self, done: Callable[[], bool], timeout_s: float, what: str) -> None:
        deadline = time.monotonic() + timeout_s
        while not done():
            self.service.check()
            if time.monotonic() > deadline:
                raise FusewatchError(f"{what} within {timeout_s:.0f} s ({len(self.got.people)} people messages); "
                                     f"the run's log ends:\n{self.service.log_tail()}")
            time.sleep(0.1)

    def score(self, seconds: float, warmup_s: float = 1.0, min_visible: float = 0.5,
              speed_min_age_s: float = 1.0) -> LiveScore:
        """``seconds`` of people from the first people message on, scored from ``warmup_s`` after
        it (as score_rig scores from a scene's start) on every frame the subscriber received."""
        self._wait(lambda: self.got.span() is not None, START_TIMEOUT_S, "no people message")
        start = (self.got.span() or (0, 0))[0]
        end = start + int(seconds * 1e9)
        self._wait(lambda: (self.got.span() or (0, 0))[1] >= end, seconds * 3 + 30, "people stopped coming")
        time.sleep(0.5)  # the truth of the last frames
        frames = [f for f in self.got.stamped() if f[0] <= end]
        first = start + warmup_s * 1e9
        truths = [t for t in self.got.truth_stamps() if first <= t <= end]
        score = score_frames(frames, self.truth_view, start, warmup_s, min_visible, speed_min_age_s)
        return LiveScore(score, len(truths), sum(1 for f in frames if f[0] >= first and f[2] is not None), frames)


def score_live(cfg: FusewatchConfig, seed: int, seconds: float, warmup_s: float = 1.0, min_visible: float = 0.5,
               speed_min_age_s: float = 1.0) -> LiveScore:
    """The rig through real processes for ``seconds`` from its first people message, scored."""
    with LiveRig(cfg, seed) as rig:
        return rig.score(seconds, warmup_s, min_visible, speed_min_age_s)
