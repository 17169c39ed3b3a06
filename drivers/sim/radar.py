"""Simulated 60 GHz FMCW radar (20 Hz): ADC cubes [4 rx, 24 chirps, 64 samples] with parameters."""

from __future__ import annotations

import numpy as np

from drivers.sim.clock import ticks
from drivers.sim.radar_cube import ChirpParams, radar_cube
from drivers.sim.scene import build_scene, scene_epoch_ns
from schemas import RadarCube
from service import keys
from service.config.sensors import SimRadar
from service.node import Node


def cube_message(adc: np.ndarray, p: ChirpParams) -> RadarCube:
    return RadarCube(adc=adc, carrier_hz=p.carrier_hz, bandwidth_hz=p.bandwidth_hz, sample_rate_hz=p.sample_rate_hz,
                     chirp_duration_s=p.chirp_duration_s, chirp_period_s=p.chirp_period_s, num_tx=1,
                     rx_positions_lambda=list(p.rx_positions_lambda))


def run(node: Node, spec: SimRadar) -> None:
    scene = build_scene(node.cfg.sim)
    params = ChirpParams()
    rng = np.random.default_rng(node.cfg.sim.seed + 6)
    noise = 0.02 * 10 ** (spec.noise_db / 20)
    pub = node.bus.publisher(keys.raw("radar", spec.name), RadarCube)
    for _, stamp, t in ticks(node, spec.rate_hz, spec.jitter_ms, scene_epoch_ns(node.cfg.sim), node.cfg.sim.seed + 7):
        pub.put(cube_message(radar_cube(scene, t, params, rng, noise), params), stamp, frame_id=spec.name)
