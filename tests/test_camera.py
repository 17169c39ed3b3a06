"""Colour cameras through the real OpenCV driver (a video file, and an HTTP MJPEG stream served by
the test), and colour-only frames (no depth) through fusion and detection."""

from __future__ import annotations

import http.server
import socketserver
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np
import pytest

from drivers.camera.driver import CameraStep, ColorCamera
from drivers.sim.frames import make_cache, rgbd_frame
from drivers.sim.render import rgb_view
from drivers.sim.scene import build_scene
from schemas import FusedFrame, People, RGBDFrame
from service import keys
from service.config import FusewatchConfig, SimScene
from service.runtime import Context, Emit
from tests.helpers.steps import START_S, node, only


def sim_images(count: int, size: tuple[int, int] = (320, 240)) -> list[np.ndarray]:
    scene = build_scene(SimScene(seed=2))
    cache = make_cache(rgb_view(), scene, True, False)
    return [cv2.resize(rgbd_frame(scene, cache, k / 10, k)[0], size, interpolation=cv2.INTER_AREA) for k in range(count)]


def psnr(a: np.ndarray, b: np.ndarray) -> float:
    return float(cv2.PSNR(a, b))


def poll(step: CameraStep, seconds: float) -> list[Emit]:
    out: list[Emit] = []
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline and not step.done:
        out += step.poll(Context(now_ns=time.time_ns()))
    return out


def test_a_video_file_plays_at_its_rate_as_colour_frames_with_no_depth(tmp_path: Path) -> None:
    images = sim_images(12)
    path = tmp_path / "walk.avi"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 10.0, (320, 240))
    for img in images:
        writer.write(img)
    writer.release()
    step = CameraStep(ColorCamera(name="cam0", source=str(path), hfov_deg=90.0))
    out = poll(step, 5.0)
    assert step.done and len(out) == 12  # every frame, then the process ends
    frames = [e.body for e in out]
    assert all(isinstance(f, RGBDFrame) and f.depth is None and f.depth_m() is None for f in frames)
    assert min(psnr(f.color, img) for f, img in zip(frames, images)) > 30  # type: ignore[attr-defined]
    gaps = np.diff([e.stamp_ns for e in out]) / 1e6
    assert 80 < np.median(gaps) < 120  # the file's 10 fps, not as fast as it decodes
    k = frames[0].intrinsics  # type: ignore[attr-defined]
    assert k.fx == pytest.approx(160 / np.tan(np.radians(45))) and k.cx == pytest.approx(159.5)
    looped = CameraStep(ColorCamera(name="cam0", source=str(path), loop=True, rate_hz=50))
    assert len(poll(looped, 1.0)) > 24 and not looped.done


class MjpegServer:
    """An IP camera: multipart/x-mixed-replace JPEGs at 20 fps, until stopped."""

    def __init__(self, images: list[np.ndarray], port: int = 0) -> None:
        self.images = images
        self.running = threading.Event()
        self.running.set()
        outer = self

        class Handler(http.server.BaseHTTPRequestHandler):
            def do_GET(self) -> None:
                self.send_response(200)
                self.send_header("Content-Type", "multipart/x-mixed-replace; boundary=frame")
                self.end_headers()
                i = 0
                while outer.running.is_set():
                    jpg = cv2.imencode(".jpg", outer.images[i % len(outer.images)], [cv2.IMWRITE_JPEG_QUALITY, 95])[1].tobytes()
                    try:
                        self.wfile.write(b"--frame\r\nContent-Type: image/jpeg\r\nContent-Length: %d\r\n\r\n" % len(jpg)
                                         + jpg + b"\r\n")
                    except OSError:
                        return
                    i += 1
                    time.sleep(0.05)

            def log_message(self, *args: object) -> None:
                pass

        socketserver.ThreadingTCPServer.allow_reuse_address = True
        self.server = socketserver.ThreadingTCPServer(("127.0.0.1", port), Handler)
        self.server.daemon_threads = True
        self.port = self.server.server_address[1]
        threading.Thread(target=self.server.serve_forever, daemon=True).start()

    def stop(self) -> None:
        self.running.clear()
        self.server.shutdown()
        self.server.server_close()


@pytest.fixture
def camera_server() -> Iterator[MjpegServer]:
    srv = MjpegServer(sim_images(6))
    yield srv
    srv.stop()


def test_an_mjpeg_ip_camera_streams_and_a_dropped_stream_is_said_and_reconnected(camera_server: MjpegServer) -> None:
    url = f"http://127.0.0.1:{camera_server.port}/video.mjpg"
    step = CameraStep(ColorCamera(name="ipcam", source=url))
    out = poll(step, 2.5)
    assert len(out) >= 20 and not step.degraded
    assert max(psnr(out[-1].body.color, img) for img in camera_server.images) > 30  # type: ignore[attr-defined]
    camera_server.stop()
    t0 = time.monotonic()
    while "camera-unplugged" not in step.degraded and time.monotonic() - t0 < 5:
        step.poll(Context(now_ns=time.time_ns()))
    assert "camera-unplugged" in step.degraded and time.monotonic() - t0 < 2.5
    back = MjpegServer(camera_server.images, camera_server.port)  # the camera comes back at its address
    try:
        assert len(poll(step, 8.0)) >= 10 and not step.degraded and int(step.info["camera_opens"]) >= 2
    finally:
        back.stop()
    step.close()


def test_colour_only_frames_are_fused_and_people_get_distance_from_the_laser() -> None:
    """No depth: fusion registers thermal at its fallback distance and sends no depth; the people
    have a temperature, and their distance from the laser, not from a fake depth image."""
    cfg = FusewatchConfig(sim=SimScene(epoch_ns=int(START_S * 1e9), seed=3))
    rgbd, thermal, laser, fusion, detect = (node(n, cfg) for n in ("rgbd0", "thermal0", "laser0", "fusion", "detect"))
    people: list[People] = []
    for k in range(40):
        t = START_S + k / 30
        for n in (rgbd, thermal, laser, fusion, detect):
            n.now_s = t
        if k % 3 == 0:
            th = only(thermal.tick(), keys.raw("thermal", "thermal0"))
            fusion.feed(th.key, th.body, th.stamp_ns)
            sc = only(laser.tick(), keys.raw("laser", "laser0"))
            detect.feed(sc.key, sc.body, sc.stamp_ns)
        frame = only(rgbd.tick(), keys.raw("rgbd", "rgbd0"))
        colour = RGBDFrame(color=frame.body.color, intrinsics=frame.body.intrinsics)  # type: ignore[attr-defined]
        (fused,) = fusion.feed(frame.key, colour, frame.stamp_ns)
        assert isinstance(fused.body, FusedFrame) and fused.body.depth_m is None and fused.body.thermal_c is not None
        out = detect.feed(fused.key, fused.body, fused.stamp_ns)
        people.append(only(out, keys.PEOPLE).body)  # type: ignore[arg-type]
    found = [p for f in people[-10:] for p in f.people]
    assert found and all(p.temperature_c is not None for p in found)
    assert sum(p.distance_m is not None for p in found) >= len(found) // 2  # from the laser points in the box
    assert fusion.health().status == "ok" and detect.health().decode_errors == {}
