"""rosbag2 recordings: fusewatch's messages written as one (``export --ros2``, ``record --ros2``),
and a bag's topics read back as a sensor's frames (``kind = "replay"``).

A bag is written with rosbags as rosbag2 (version 9) in MCAP storage: a folder with
``metadata.yaml`` and ``<folder name>.mcap``, ros2msg schemas, cdr, each channel's type hash in
its metadata (docs/ROS2.md, "Recordings"). ``ros2 bag play``, Foxglove and mcap-ros2-support read it.
Read: MCAP or sqlite3 (.db3) bags, through rosbags' reader.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from rosbags.rosbag2 import StoragePlugin, Writer

from schemas import SchemaError, decode
from service import keys
from service.config import FusewatchConfig
from service.errors import FusewatchError
from service.ros2 import to_ros, types
from service.ros2.frames import FrameAssembler, TopicSet
from service.ros2.mounts import sensor_mounts
from service.ros2.translate import Translator

TF_STATIC = "/tf_static"


class BagWriter:
    """fusewatch messages in, a rosbag2 MCAP out; every topic the translation table gives."""

    def __init__(self, path: Path, cfg: FusewatchConfig, robot: str | None = None) -> None:
        if path.exists():
            raise FusewatchError(f"{path}: already exists (a rosbag2 is a new folder)")
        self.path, self.cfg = path, cfg
        self.translator = Translator(cfg, robot)
        self.writer = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
        self.writer.open()
        self.connections: dict[str, Any] = {}
        self.counts: Counter[str] = Counter()
        self.mounts_written = False

    def _write(self, topic: str, msgtype: str, t_ns: int, payload: bytes) -> None:
        conn = self.connections.get(topic)
        if conn is None:
            conn = self.connections[topic] = self.writer.add_connection(topic, msgtype, typestore=types.store())
        self.writer.write(conn, t_ns, payload)
        self.counts[topic] += 1

    def add(self, key: str, payload: bytes, log_time_ns: int) -> bool:
        """One recorded fusewatch message (its full key and wire bytes); False when it says
        nothing in ROS (health, truth) or does not decode."""
        try:
            env = decode(payload)
        except SchemaError:
            return False
        suffix = key.split("/", 2)[2] if key.startswith(f"{keys.ROOT}/") else key
        if not self.mounts_written:  # the mounts once, at the first message's time
            self.mounts_written = True
            mounts = sensor_mounts(self.cfg)
            if mounts:
                self._write(TF_STATIC, types.TF, log_time_ns,
                            types.cdr(to_ros.tf_static(mounts, log_time_ns, self.cfg.ros2.base_frame), types.TF))
        found = self.translator.messages(suffix, env.body, env.header.stamp_ns, env.header.frame_id)
        for t in found:
            if t.field != "image":  # the boxes drawn on the camera's picture: the raw frames are there
                self._write(self.translator.topic(t.field, t.sensor), t.msgtype, log_time_ns, t.encode())
        return bool(found)

    def close(self) -> None:
        self.writer.close()


class BagRecorder:
    """`fusewatch record --ros2`: what the recorder receives, written as a rosbag2 as it comes."""

    def __init__(self, path: Path, cfg: FusewatchConfig, robot: str | None = None) -> None:
        self.bag = BagWriter(path, cfg, robot)
        self.count = self.bytes = 0

    def add(self, key: str, schema: str, payload: bytes, log_time_ns: int, publish_time_ns: int) -> None:
        if self.bag.add(key, payload, log_time_ns):
            self.count += 1
            self.bytes += len(payload)

    def close(self) -> None:
        self.bag.close()


def export_recording(src: Path, dst: Path, cfg: FusewatchConfig) -> Counter[str]:
    """A `fusewatch record` file as a rosbag2, message by message at the recorded times."""
    from service.recording import read_recording

    robots = {keys.robot_of(r.key) for r in read_recording(src)} - {""}
    if len(robots) > 1:
        raise FusewatchError(f"{src}: holds {len(robots)} robots ({', '.join(sorted(robots))}); a bag is one robot's")
    bag = BagWriter(dst, cfg, next(iter(robots), None))
    try:
        for r in read_recording(src):
            bag.add(r.key, r.payload, r.log_time_ns)
    finally:
        bag.close()
    return bag.counts


def is_bag(path: Path) -> bool:
    """Whether PATH is a rosbag2: a folder with metadata.yaml, a .db3, or an MCAP of ROS 2 messages."""
    if path.is_dir():
        return (path / "metadata.yaml").is_file()
    if path.suffix == ".db3":
        return True
    if path.suffix == ".mcap" and path.is_file():
        from mcap.reader import make_reader

        with open(path, "rb") as f:
            header = make_reader(f).get_header()
        return bool(header.profile == "ros2")
    return False


def bag_start_ns(path: Path) -> int:
    """The time of a bag's first message (every sensor replayed from it starts there)."""
    from rosbags.highlevel import AnyReader

    try:
        with AnyReader([path], default_typestore=types.store()) as reader:
            return int(reader.start_time)
    except Exception as exc:  # rosbags' own errors for a folder or file that is not a bag
        raise FusewatchError(f"{path}: (rosbag2): cannot be read: {exc}") from None


def read_frames(path: Path, topics: TopicSet) -> Iterator[tuple[int, Any]]:
    """(log time ns, Frame) of one sensor's topics in a bag, in the bag's order."""
    from rosbags.highlevel import AnyReader

    wanted = {topic: role for role, topic, _ in topics.topics()}
    assembler = FrameAssembler(topics)
    try:
        reader = AnyReader([path], default_typestore=types.store())
        reader.open()
    except Exception as exc:  # rosbags' own errors for a folder or file that is not a bag
        raise FusewatchError(f"{path}: (rosbag2): cannot be read: {exc}") from None
    try:
        conns = [c for c in reader.connections if c.topic in wanted]
        missing = sorted(set(wanted) - {c.topic for c in conns})
        if missing:
            have = sorted({c.topic for c in reader.connections})
            raise FusewatchError(f"{path}: topic: {', '.join(missing)} not in the bag (it has {', '.join(have)})")
        for conn, t_ns, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, conn.msgtype)
            for frame in assembler.take(wanted[conn.topic], msg):
                yield t_ns, frame
    finally:
        reader.close()
