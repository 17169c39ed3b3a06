"""Radar worker: RadarCube (or a sensor's RadarPoints) -> RadarTargets on radar/targets.

The chain is built once per cube shape and parameters, so another radar with other chirps
(a TI cube of 3 TX x 4 RX, more chirps) works without configuration.
"""

from __future__ import annotations

import time

import numpy as np

from schemas import Header, Message, RadarCube, RadarPoints, RadarTarget, RadarTargets, RangeDopplerMap
from schemas.messages import vec3
from service import keys
from service.config import FusewatchConfig
from service.config.kinds import worker
from service.config.workers import AzimuthNoise, LevelMount, RadarWorker
from service.radar.chain import ChainConfig, CubeParams, RadarChain, Targets, no_targets
from service.radar.cluster import dbscan
from service.radar.frames import radar_to_base
from service.runtime import Context, Emit, Step


def chain_config(rc: RadarWorker) -> ChainConfig:
    return ChainConfig(cfar=rc.cfar, guard=rc.guard_cells, train=rc.training_cells, threshold_db=rc.threshold_db,
                       angle_method=rc.angle_method, max_range_m=rc.max_range_m, eps_m=rc.eps_m,
                       min_samples=rc.min_samples, clutter=rc.clutter)


def cube_params(msg: RadarCube) -> CubeParams:
    rx, chirps, samples = msg.adc.shape
    return CubeParams(carrier_hz=msg.carrier_hz, bandwidth_hz=msg.bandwidth_hz, sample_rate_hz=msg.sample_rate_hz,
                      chirp_duration_s=msg.chirp_duration_s, chirp_period_s=msg.chirp_period_s, rx=rx,
                      chirps=chirps, samples=samples, real=msg.adc.dtype == np.float32, num_tx=msg.num_tx,
                      positions_lambda=tuple((float(p[0]), float(p[1])) for p in msg.rx_positions_lambda))


def to_message(t: Targets, mount: LevelMount, noise: AzimuthNoise) -> RadarTargets:
    """Targets in the radar frame and the base frame, each with its azimuth's noise: by how far its
    echo is from one plane wave where the array can tell, else at its SNR."""
    base = radar_to_base(t.xyz_m, mount) if len(t) else np.zeros((0, 3))
    sigma = noise.from_residual(t.wave_residual) if t.wave_residual is not None else noise.at(t.snr_db)
    return RadarTargets(targets=[
        RadarTarget(range_m=float(t.range_m[i]), radial_velocity_mps=float(t.radial_velocity_mps[i]),
                    azimuth_rad=float(t.azimuth_rad[i]), elevation_rad=float(t.elevation_rad[i]),
                    xyz_m=vec3(t.xyz_m[i]), base_xyz_m=vec3(base[i]),
                    snr_db=float(t.snr_db[i]), cells=int(t.cells[i]), still=bool(t.still[i]),
                    azimuth_sigma_rad=float(sigma[i]))
        for i in range(len(t))
    ])


def points_to_targets(msg: RadarPoints, eps_m: float) -> Targets:
    """Group an on-chip point cloud into targets (DBSCAN on x, y)."""
    xyz = np.asarray(msg.xyz_m, float).reshape(-1, 3)
    if xyz.shape[0] == 0:
        return no_targets()
    labels = dbscan(xyz[:, :2], eps_m, 1)
    n = int(labels.max()) + 1
    snr = np.asarray(msg.snr_db, float)
    w = np.maximum(10 ** (snr / 10), 1e-6)
    c = np.stack([np.bincount(labels, w * xyz[:, k], n) for k in range(3)], axis=1) / np.bincount(labels, w, n)[:, None]
    v = np.bincount(labels, w * np.asarray(msg.radial_velocity_mps, float), n) / np.bincount(labels, w, n)
    r = np.linalg.norm(c, axis=1)
    return Targets(range_m=r, radial_velocity_mps=v, azimuth_rad=np.arctan2(c[:, 0], c[:, 1]),
                   elevation_rad=np.arcsin(np.clip(c[:, 2] / np.maximum(r, 1e-9), -1, 1)), xyz_m=c,
                   snr_db=np.array([snr[labels == k].max() for k in range(n)]), cells=np.bincount(labels, minlength=n),
                   still=np.zeros(n, bool))  # an on-chip point cloud does not say


class RadarStep(Step):
    """Cubes through the chain (one per cube shape and parameters), or an on-chip point cloud
    grouped; both published as RadarTargets, and every ``rdmap_every``-th map for display."""

    def __init__(self, rc: RadarWorker) -> None:
        super().__init__()
        self.rc = rc
        self.chain_cfg = chain_config(rc)
        self.chains: dict[CubeParams, RadarChain] = {}
        self.frames = 0
        ports = rc.wiring()
        self.inputs, self.outputs = ports.inputs, ports.outputs

    def on_message(self, key: str, header: Header, body: Message, ctx: Context) -> list[Emit]:
        t0 = time.perf_counter()
        out = []
        if isinstance(body, RadarCube):
            params = cube_params(body)
            chain = self.chains.get(params)
            if chain is None:
                chain = self.chains[params] = RadarChain(params, self.chain_cfg)
            result = chain.process(body.adc)
            targets = result.targets
            self.frames += 1
            if self.rc.rdmap_every and self.frames % self.rc.rdmap_every == 0:
                # floored 30 dB under the noise: a still bin just reset to its background holds nothing
                db = 10 * np.log10(np.maximum(np.fft.fftshift(result.power, axes=0) / result.noise, 1e-3))
                rd = RangeDopplerMap(power_db=db.astype(np.float32), range_resolution_m=params.range_resolution_m,
                                     velocity_resolution_mps=params.velocity_resolution_mps)
                out.append(Emit(keys.RADAR_RDMAP, rd, header.stamp_ns, header.frame_id))
        else:
            assert isinstance(body, RadarPoints)
            targets = points_to_targets(body, self.rc.eps_m)
        ctx.observe("chain", time.perf_counter() - t0)
        message = to_message(targets, self.rc.mount, self.rc.azimuth_noise)
        out.insert(0, Emit(keys.RADAR_TARGETS, message, header.stamp_ns, header.frame_id, header.stages))
        return out


@worker("radar")
def build(cfg: FusewatchConfig) -> Step:
    return RadarStep(cfg.workers.radar)
