"""An independent ROS 2 peer: zenoh-ros2-sdk (ROBOTIS), in a process of its own.

    python -m tests.helpers.ros_sdk_peer sub ROUTER TOPIC MSGTYPE      print each message received as a JSON line
    python -m tests.helpers.ros_sdk_peer pub-sim ROUTER NAMESPACE FUSEWATCH ROBOT
        a robot's camera and laser drivers on ROS topics: the simulated scene's colour, aligned depth
        (16UC1), CameraInfo and LaserScan under NAMESPACE, in real time; its truth on FUSEWATCH's bus

The SDK fetches message definitions with git at run time; there is no network here, so it is
given them in a directory of .msg files written from rosbags' type store.
"""

from __future__ import annotations

import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from service.ros2 import types

SEPARATOR = "=" * 80


def write_definitions(root: Path, msgtype: str) -> None:
    """``msgtype`` and every type it uses as ``<package>/msg/<Name>.msg`` under ``root``."""
    sections = types.definition(msgtype).split(SEPARATOR)
    for i, section in enumerate(sections):
        text = section.strip("\n")
        name = msgtype
        if i:
            head, _, text = text.partition("\n")
            package, message = head.removeprefix("MSG: ").split("/")
            name = f"{package}/msg/{message}"
        path = root / f"{name}.msg"
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text + "\n")


def main() -> int:
    mode, router, topic = sys.argv[1:4]
    host, port = router.split("/", 1)[1].rsplit(":", 1)
    from zenoh_ros2_sdk.message_registry import get_registry

    msgdir = Path(tempfile.mkdtemp())
    msgtype = sys.argv[4] if mode == "sub" else ""
    for t in [msgtype] if mode == "sub" else [types.IMAGE, types.CAMERA_INFO, types.SCAN]:
        write_definitions(msgdir, t)
    get_registry(str(msgdir))
    if mode == "sub":
        from zenoh_ros2_sdk import ROS2Subscriber

        def received(msg: object) -> None:
            dets = getattr(msg, "detections", [])
            print(json.dumps({"ids": [d.id for d in dets], "sec": msg.header.stamp.sec,  # type: ignore[attr-defined]
                              "nanosec": msg.header.stamp.nanosec}), flush=True)  # type: ignore[attr-defined]

        ROS2Subscriber(topic=topic, msg_type=msgtype, callback=received, node_name="sdk_listener",
                       router_ip=host, router_port=int(port))
        print("ready", flush=True)
        while True:
            time.sleep(1)
    return publish_sim(router, topic, sys.argv[4], sys.argv[5])


def publish_sim(router: str, namespace: str, fusewatch: str, robot: str) -> int:
    """The simulated RGB-D camera (10 Hz) and laser as realsense2_camera and a laser driver would
    publish them, on the scene's clock moved to now; the truth through fusewatch's own bus."""
    import zenoh
    from zenoh_ros2_sdk import ROS2Publisher

    from schemas import RGBDFrame, SimTruth
    from service.bus import Bus, zenoh_config
    from service.config import FusewatchConfig
    from service.ros2 import to_ros
    from service.runtime.graph_run import GraphRun
    from service.runtime.testnode import START_S

    host, port = router.split("/", 1)[1].rsplit(":", 1)
    ns = namespace.rstrip("/")
    topics = {"color": (f"{ns}/camera/color/image_raw", types.IMAGE), "depth": (f"{ns}/camera/depth/image_raw", types.IMAGE),
              "info": (f"{ns}/camera/color/camera_info", types.CAMERA_INFO), "scan": (f"{ns}/scan", types.SCAN)}
    pubs = {role: ROS2Publisher(topic=t, msg_type=m, node_name=f"sim_{role}", router_ip=host, router_port=int(port))
            for role, (t, m) in topics.items()}
    cfg = FusewatchConfig.model_validate({
        "sensors": [{"kind": "sim_rgbd", "name": "rgbd0", "rate_hz": 10}, {"kind": "sim_laser", "name": "laser0"}],
        "workers": {name: {"enabled": False} for name in ("fusion", "radar", "detect")}})
    run = GraphRun(cfg)
    shift = time.time_ns() - round(START_S * 1e9)  # the scene's clock, moved to now
    with zenoh.open(zenoh_config("peer", listen=["tcp/127.0.0.1:0"], connect=[fusewatch])) as session:
        truth = Bus(session, robot, "sim-ros").publisher("sim/truth", SimTruth)
        print("ready", flush=True)
        while True:
            for _key, body, stamp in run.messages(0.1):
                now = stamp + shift
                if isinstance(body, RGBDFrame):
                    pub_fields(pubs["color"], to_ros.image(body.color, "bgr8", now, "camera_color_optical_frame"))
                    if body.depth is not None:
                        pub_fields(pubs["depth"], to_ros.image(body.depth, "16UC1", now, "camera_color_optical_frame"))
                    pub_fields(pubs["info"], camera_info(body, now))
                elif isinstance(body, SimTruth):
                    truth.put(body, now)
                elif _key.startswith("raw/laser/"):
                    pub_fields(pubs["scan"], to_ros.laser_scan(body, now, "laser"))  # type: ignore[arg-type]
            time.sleep(max(0.0, (run.until_ns + shift - time.time_ns()) / 1e9))


def camera_info(f: object, stamp_ns: int) -> object:
    from service.ros2 import to_ros

    k = f.intrinsics  # type: ignore[attr-defined]
    h, w = f.color.shape[:2]  # type: ignore[attr-defined]
    cls = types.store().types[types.CAMERA_INFO]
    roi = types.store().types["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0,
                                                                  do_rectify=False)
    return cls(header=to_ros.header(stamp_ns, "camera_color_optical_frame"), height=h, width=w,
               distortion_model="plumb_bob", d=np.zeros(5), k=np.array([k.fx, 0, k.cx, 0, k.fy, k.cy, 0, 0, 1.0]),
               r=np.eye(3).reshape(-1), p=np.array([k.fx, 0, k.cx, 0, 0, k.fy, k.cy, 0, 0, 0, 1.0, 0]),
               binning_x=0, binning_y=0, roi=roi)


def pub_fields(pub: object, msg: object) -> None:
    """Publish a message built with our type store through the SDK (which builds its own)."""
    pub.publish(**{name: getattr(msg, name) for name in msg.__dataclass_fields__})  # type: ignore[attr-defined]

if __name__ == "__main__":
    raise SystemExit(main())
