"""A recording in place of a sensor: ``kind = "replay"`` publishes what a recorded sensor sent, as
the sensor it names, on that sensor's key.

The source is an MCAP recording (``fusewatch record``), a rosbag2 recording (MCAP or sqlite3:
the sensor's ``topic``, read as a ``ros2`` sensor reads it live), or a dataset folder in the
formats under ../shared/data (paired visible/infrared images, Infineon radar cubes, TI point clouds). Messages
go out at the recorded timing (scaled by ``speed``), or as fast as the step runs (``fast``), and
again from the start when ``loop`` is set; at the end without it the process ends.

Several replays keep their recorded timing between them: each places the recording's start at
the run's time zero (the supervisor's, shared by every process it starts) and moves every
capture stamp by the same amount, so the fusion worker pairs the frames as it did live. A
replay restarted mid-run picks up where the timeline is (what it missed is counted as ``behind``).
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Literal

from pydantic import Field

from drivers.ros2.spec import RosTopicFields
from schemas import MESSAGES, Message, SchemaError, decode
from service.config.kinds import SENSOR_CLASSES, SENSOR_MESSAGES, SensorSpec, driver, missing_file
from service.errors import DriverError
from service.runtime import Context, Emit, Output, Step

if TYPE_CHECKING:
    from service.config.models import FusewatchConfig

LONGEST_NAP_S = 0.1


@driver(sensor=None)
class Replay(SensorSpec, RosTopicFields):
    """A recording of a sensor, published as that sensor (from a rosbag2: its ``topic`` and, for
    RGB-D, ``depth_topic`` and ``camera_info``)."""

    kind: Literal["replay"] = "replay"
    sensor: Literal["thermal", "rgbd", "tof", "radar", "laser"] = Field(description="what it publishes as: raw/<sensor>/<name>")
    path: str = Field(description="an MCAP recording, or a dataset folder (paired images, radar cubes)")
    source: str | None = Field(None, description="the recorded sensor's name (default: this sensor's name, else the "
                                                 "only one of its class in the recording)")
    speed: float = Field(1.0, gt=0, le=100, description="playback speed factor")
    fast: bool = Field(False, description="as fast as the step runs, not at the recorded timing")
    loop: bool = False
    start_after_s: float = Field(3.0, ge=0, le=60, description="the recording starts this long after the run does "
                                                               "(time for every process to come up)")
    sim_rig: bool = Field(False, description="a recording of the simulator: its true calibration applies")

    @property
    def sensor_class(self) -> str:
        return self.sensor

    @property
    def shows_sim_rig(self) -> bool:
        return self.sim_rig

    def outputs(self) -> tuple[Output, ...]:
        """Any message its sensor class carries: which one, the recording says (the step reads it)."""
        return tuple(Output(self.key, m) for m in SENSOR_MESSAGES[self.sensor])

    def make_step(self, cfg: FusewatchConfig) -> Step:
        return ReplayStep(self, cfg)

    def problems(self) -> list[str]:
        from service.ros2.bag import is_bag

        p = Path(self.path)
        if p.exists() and is_bag(p):
            problem = self.topic_problem(self.sensor)
            return [f"{self.path}: {problem} (sensor {self.name}: a rosbag2 is read by topic)"] if problem else []
        if p.is_dir():
            return []
        found = missing_file(self.path, "path", self.name)
        return [found] if found else []


@dataclass
class Item:
    offset_ns: int  # since the recording's start
    body: Message
    stamp_ns: int  # as recorded (capture time)
    frame_id: str


class McapSource:
    """One recorded key of an MCAP file, as Items; the start is the file's first message (any key)."""

    def __init__(self, path: Path, sensor: str, name: str, wanted: str | None) -> None:
        from service.recording import read_recording

        self.path, self.read = path, read_recording
        first = next(iter(read_recording(path)), None)
        if first is None:
            raise DriverError(f"{path}: (recording): no messages")
        self.start_ns = first.log_time_ns
        marker = f"/raw/{sensor}/"
        names = sorted({key.rsplit("/", 1)[1] for key in self._scan_keys() if marker in key})
        if wanted is not None:
            if wanted not in names:
                raise DriverError(f"{path}: source: no raw/{sensor}/{wanted} in the recording (it has {names or 'none'})")
            self.name = wanted
        elif name in names:
            self.name = name
        elif len(names) == 1:
            self.name = names[0]
        else:
            raise DriverError(f"{path}: source: {len(names)} {sensor} sensors recorded ({names or 'none'}); "
                              "name one with `source = ...`")
        self.suffix = f"{marker}{self.name}"
        self.decode_errors = 0

    def _scan_keys(self) -> Iterator[str]:
        seen: set[str] = set()
        for r in self.read(self.path):
            if r.key not in seen:
                seen.add(r.key)
                yield r.key

    def items(self) -> Iterator[Item]:
        for r in self.read(self.path):
            if not r.key.endswith(self.suffix):
                continue
            try:
                env = decode(r.payload, MESSAGES.get(r.schema))
            except SchemaError:
                self.decode_errors += 1  # a damaged message: skipped, counted
                continue
            yield Item(r.log_time_ns - self.start_ns, env.body, env.header.stamp_ns, env.header.frame_id)


class DatasetSource:
    """A dataset folder's messages of one sensor class, at the dataset's rate."""

    def __init__(self, root: Path, sensor: str) -> None:
        from service.datasets import dataset_source

        self.root, self.sensor, self.dataset_source = root, sensor, dataset_source
        _, self.hz = dataset_source(root)
        self.start_ns = 0
        self.decode_errors = 0
        if not any(cls == sensor for cls, _, _ in self._all()):
            raise DriverError(f"{root}: path: holds no {sensor} data")

    def _all(self) -> Iterator[tuple[str, Message, str]]:
        gen, _ = self.dataset_source(self.root)
        return gen

    def items(self) -> Iterator[Item]:
        period = int(1e9 / self.hz)
        for i, (cls, body, frame_id) in enumerate(self._all()):
            if cls == self.sensor:
                yield Item(i * period, body, i * period, frame_id)


class RosbagSource:
    """One sensor's topics of a rosbag2, as Items; the start is the bag's first message (any topic)."""

    def __init__(self, path: Path, spec: Replay) -> None:
        from service.ros2.bag import bag_start_ns

        problem = spec.topic_problem(spec.sensor)
        if problem:
            raise DriverError(f"{path}: {problem} (sensor {spec.name}: a rosbag2 is read by topic)")
        self.path, self.topics = path, spec.topic_set(spec.sensor)
        self.name = spec.topic or ""
        self.start_ns = bag_start_ns(path)
        self.decode_errors = 0

    def items(self) -> Iterator[Item]:
        from service.ros2.bag import read_frames

        for t_ns, frame in read_frames(self.path, self.topics):
            yield Item(t_ns - self.start_ns, frame.body, frame.stamp_ns, frame.frame_id)


class ReplayStep(Step):
    polls = True

    def __init__(self, spec: Replay, cfg: FusewatchConfig) -> None:
        from drivers.sim.scene import scene_epoch_ns

        super().__init__()
        self.spec = spec
        if spec.sensor not in SENSOR_CLASSES:
            raise DriverError(f"sensors.{spec.name}: sensor: {spec.sensor!r} is not one of {SENSOR_CLASSES}")
        self.key = spec.key
        from service.ros2.bag import is_bag

        path = Path(spec.path)
        self.source: McapSource | DatasetSource | RosbagSource
        if is_bag(path):
            self.source = RosbagSource(path, spec)
        elif path.is_dir():
            self.source = DatasetSource(path, spec.sensor)
        else:
            self.source = McapSource(path, spec.sensor, spec.name, spec.source)
        self.items = self.source.items()
        self.pending: Item | None = next(self.items, None)
        if self.pending is None:
            raise DriverError(f"{path}: path: no {spec.sensor} message that can be read")
        self.outputs = (Output(self.key, type(self.pending.body)),)
        # the run's time zero (every replay of the run shares it), and time for the run to come up
        self.anchor_ns = scene_epoch_ns(cfg.sim) + int(spec.start_after_s * 1e9)
        self.info.update(replayed=0, loops=0, behind=0, source=getattr(self.source, "name", str(path)))
        self.loop_start_ns = self.anchor_ns
        self.last_offset = 0

    def _stamp(self, offset_ns: int) -> int:
        return self.loop_start_ns + int(offset_ns / self.spec.speed)

    def poll(self, ctx: Context) -> list[Emit]:
        if self.pending is None:
            self.pending = next(self.items, None)
            if self.pending is None:
                if not self.spec.loop:
                    self.done = True
                    return []
                self.info["loops"] = int(self.info["loops"]) + 1
                period = int(self.last_offset / self.spec.speed) + int(1e9 / 30)  # the next pass right after
                self.loop_start_ns += period
                behind = time.time_ns() - self.loop_start_ns
                if period > 0 and behind > period:  # far behind (restarted late): whole passes skipped, in step
                    self.loop_start_ns += (behind // period) * period  # with every other replay of the run
                self.items = self.source.items()
                return []
        item = self.pending
        due = self._stamp(item.offset_ns)
        now = time.time_ns()
        if not self.spec.fast and due > now:
            time.sleep(min(LONGEST_NAP_S, (due - now) / 1e9))
            return []
        self.pending = None
        self.last_offset = item.offset_ns
        if not self.spec.fast and now - due > 1e9:  # far behind the timeline (a restart mid-run): skip to now
            self.info["behind"] = int(self.info["behind"]) + 1
            return []
        self.info["replayed"] = int(self.info["replayed"]) + 1
        self.decode_errors["recording"] = self.source.decode_errors
        # every capture stamp moves by the same amount: the recorded skews between sensors stay
        stamp = self._stamp(item.stamp_ns - self.source.start_ns) if not self.spec.fast else now
        return [Emit(self.key, item.body, min(stamp, now), frame_id=item.frame_id or self.spec.name)]
