"""Radar worker: RadarCube (or a sensor's RadarPoints) -> RadarTargets on radar/targets.

The chain is built once per cube shape and parameters, so another radar with other chirps
(a TI cube of 3 TX x 4 RX, more chirps) works without configuration.
"""

from __future__ import annotations

import math
import time

import numpy as np

from schemas import RadarCube, RadarPoints, RadarTarget, RadarTargets, RangeDopplerMap
from service import keys
from service.config.workers import RadarMount, RadarWorker
from service.node import Node
from service.radar.chain import ChainConfig, CubeParams, RadarChain, Targets
from service.radar.cluster import dbscan


def chain_config(rc: RadarWorker) -> ChainConfig:
    return ChainConfig(cfar=rc.cfar, guard=rc.guard_cells, train=rc.training_cells, threshold_db=rc.threshold_db,
                       angle_method=rc.angle_method, max_range_m=rc.max_range_m, eps_m=rc.eps_m,
                       min_samples=rc.min_samples, clutter=rc.clutter)


def cube_params(msg: RadarCube) -> CubeParams:
    rx, chirps, samples = msg.adc.shape
    return CubeParams(carrier_hz=msg.carrier_hz, bandwidth_hz=msg.bandwidth_hz, sample_rate_hz=msg.sample_rate_hz,
                      chirp_duration_s=msg.chirp_duration_s, chirp_period_s=msg.chirp_period_s, rx=rx,
                      chirps=chirps, samples=samples, real=msg.adc.dtype == np.float32, num_tx=msg.num_tx,
                      positions_lambda=tuple(tuple(p) for p in msg.rx_positions_lambda))


def radar_to_base(xyz: np.ndarray, mount: RadarMount) -> np.ndarray:
    """Radar frame (x right, y forward, z up) to base frame (x forward, y left, z up)."""
    fwd, left, up = xyz[:, 1], -xyz[:, 0], xyz[:, 2]
    c, s = math.cos(mount.yaw_rad), math.sin(mount.yaw_rad)
    return np.stack([mount.x_m + c * fwd - s * left, mount.y_m + s * fwd + c * left, mount.z_m + up], axis=1)


def to_message(t: Targets, mount: RadarMount) -> RadarTargets:
    base = radar_to_base(t.xyz_m, mount) if len(t) else np.zeros((0, 3))
    return RadarTargets(targets=[
        RadarTarget(range_m=float(t.range_m[i]), radial_velocity_mps=float(t.radial_velocity_mps[i]),
                    azimuth_rad=float(t.azimuth_rad[i]), elevation_rad=float(t.elevation_rad[i]),
                    xyz_m=tuple(float(v) for v in t.xyz_m[i]), base_xyz_m=tuple(float(v) for v in base[i]),
                    snr_db=float(t.snr_db[i]), cells=int(t.cells[i]))
        for i in range(len(t))
    ])


def points_to_targets(msg: RadarPoints, eps_m: float) -> Targets:
    """Group an on-chip point cloud into targets (DBSCAN on x, y)."""
    xyz = np.asarray(msg.xyz_m, float).reshape(-1, 3)
    if xyz.shape[0] == 0:
        z = np.zeros(0)
        return Targets(z, z, z, z, np.zeros((0, 3)), z, np.zeros(0, np.int64))
    labels = dbscan(xyz[:, :2], eps_m, 1)
    n = int(labels.max()) + 1
    snr = np.asarray(msg.snr_db, float)
    w = np.maximum(10 ** (snr / 10), 1e-6)
    c = np.stack([np.bincount(labels, w * xyz[:, k], n) for k in range(3)], axis=1) / np.bincount(labels, w, n)[:, None]
    v = np.bincount(labels, w * np.asarray(msg.radial_velocity_mps, float), n) / np.bincount(labels, w, n)
    r = np.linalg.norm(c, axis=1)
    return Targets(range_m=r, radial_velocity_mps=v, azimuth_rad=np.arctan2(c[:, 0], c[:, 1]),
                   elevation_rad=np.arcsin(np.clip(c[:, 2] / np.maximum(r, 1e-9), -1, 1)), xyz_m=c,
                   snr_db=np.array([snr[labels == k].max() for k in range(n)]), cells=np.bincount(labels, minlength=n))


def run(node: Node) -> None:
    rc = node.cfg.workers.radar
    node.bus.subscribe(keys.raw("radar", rc.radar), None, depth=2)  # cubes or on-chip points
    pub = node.bus.publisher(keys.RADAR_TARGETS, RadarTargets)
    rd_pub = node.bus.publisher(keys.RADAR_RDMAP, RangeDopplerMap)
    chains: dict[CubeParams, RadarChain] = {}
    cfg = chain_config(rc)
    frames = 0
    last = time.monotonic()
    while not node.stop.is_set():
        for ev in node.bus.events(timeout=0.5):
            last = time.monotonic()
            t0 = time.perf_counter()
            if isinstance(ev.body, RadarCube):
                params = cube_params(ev.body)
                chain = chains.get(params)
                if chain is None:
                    chain = chains[params] = RadarChain(params, cfg)
                out = chain.process(ev.body.adc)
                targets = out.targets
                frames += 1
                if rc.rdmap_every and frames % rc.rdmap_every == 0:
                    db = 10 * np.log10(np.fft.fftshift(out.power, axes=0) / out.noise)
                    rd_pub.put(RangeDopplerMap(power_db=db.astype(np.float32),
                                               range_resolution_m=params.range_resolution_m,
                                               velocity_resolution_mps=params.velocity_resolution_mps),
                               ev.header.stamp_ns, frame_id=ev.header.frame_id)
            elif isinstance(ev.body, RadarPoints):
                targets = points_to_targets(ev.body, rc.eps_m)
            else:
                node.bus.counters.bad(str(ev.sub.name), f"unexpected {type(ev.body).__name__}")
                continue
            node.observe("chain", time.perf_counter() - t0)
            pub.put(to_message(targets, rc.mount), ev.header.stamp_ns, frame_id=ev.header.frame_id,
                    stages=ev.header.stages)
        if time.monotonic() - last > node.cfg.workers.detect.stale_after_s:
            node.degraded.add("radar-stale")
        else:
            node.degraded.discard("radar-stale")
