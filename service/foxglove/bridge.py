"""Logging fusewatch messages to Foxglove channels: live (WebSocket server) or into an MCAP file."""

from __future__ import annotations

from typing import Any

from schemas import Envelope, FusedFrame, LaserScan, Message, People, RadarTargets
from service.foxglove import convert


class FoxgloveSink:
    """One set of Foxglove channels per robot; ``log`` takes any decoded fusewatch message."""

    def __init__(self, context: Any = None) -> None:
        import foxglove.channels as fc

        self._fc, self._ctx = fc, context
        self._channels: dict[str, Any] = {}
        self._people: dict[str, People] = {}

    def _channel(self, topic: str, kind: str) -> Any:
        ch = self._channels.get(topic)
        if ch is None:
            cls = getattr(self._fc, kind)
            ch = self._channels[topic] = cls(topic, context=self._ctx) if self._ctx is not None else cls(topic)
        return ch

    def log(self, robot: str, env: Envelope[Message], log_time_ns: int | None = None) -> bool:
        body, stamp = env.body, env.header.stamp_ns
        t = log_time_ns if log_time_ns is not None else stamp
        if isinstance(body, People):
            self._people[robot] = body
            self._channel(f"/{robot}/people", "SceneUpdateChannel").log(convert.people_scene(body, stamp), log_time=t)
        elif isinstance(body, FusedFrame):
            self._channel(f"/{robot}/fused", "CompressedImageChannel").log(
                convert.fused_image(body, self._people.get(robot), stamp), log_time=t)
        elif isinstance(body, RadarTargets):
            self._channel(f"/{robot}/radar/targets", "SceneUpdateChannel").log(convert.radar_scene(body, stamp), log_time=t)
        elif isinstance(body, LaserScan):
            self._channel(f"/{robot}/laser", "LaserScanChannel").log(convert.laser(body, stamp), log_time=t)
        else:
            return False
        return True
