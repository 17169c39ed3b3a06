"""Radar: the chain on simulated cubes, real recordings, and the TI driver through real pseudo-terminals."""

from __future__ import annotations

import math
import os
import threading
import time
import tty

import numpy as np
import pytest

from drivers.radar.ti_protocol import FrameParser, build_frame
from drivers.sim.body import torso_center
from drivers.sim.radar import cube_message
from drivers.sim.radar_cube import ChirpParams, base_to_radar, radar_cube, synthesize
from drivers.sim.scene import Scene, Walker, build_scene, walker_state
from schemas import RadarPoints, decode
from service.config import SimScene
from service.radar.chain import RANGE_SIDELOBE_DB, ChainConfig, RadarChain, chebyshev_window
from service.radar.cluster import dbscan
from service.radar.worker import cube_params
from tests.conftest import ROOT, wait_for

P = ChirpParams()


def chain(**kw) -> RadarChain:
    msg = cube_message(np.zeros((4, 24, 64), np.float32), P)
    return RadarChain(cube_params(msg), ChainConfig(**kw))


def walker(i: int, start, end, speed: float, phase: float = 0.0) -> Walker:
    return Walker(id=i, start=start, end=end, speed_mps=speed, pause_s=1.0, phase_s=phase, height_m=1.75, skin_c=34,
                  shirt_bgr=(1, 1, 1), pants_bgr=(1, 1, 1), skin_bgr=(1, 1, 1), hair_bgr=(1, 1, 1), stripes=False)


def truth_of(s, t):
    c = base_to_radar(torso_center(s))
    r = float(np.linalg.norm(c))
    s2 = walker_state(s.walker, t + 0.01)
    v = (float(np.linalg.norm(base_to_radar(torso_center(s2)))) - r) / 0.01
    return r, v, math.atan2(c[0], c[1])


def test_every_moving_person_within_range_is_found_with_range_velocity_and_azimuth() -> None:
    scene = build_scene(SimScene(people=5))
    ch, rng = chain(), np.random.default_rng(1)
    res_r, res_v = 0.15, ch.params.velocity_resolution_mps
    found = total = 0
    for f in range(200):
        t = f * 0.37
        out = ch.process(radar_cube(scene, t, P, rng))
        tg = out.targets
        for s in scene.people(t):
            r, v, az = truth_of(s, t)
            if r > 4.5 or abs(v) < 0.4:  # clutter removal takes what does not move towards or away
                continue
            total += 1
            if not len(tg):
                continue
            i = int(np.argmin(np.abs(tg.range_m - r) + np.abs(tg.azimuth_rad - az) * r))
            ok = abs(tg.range_m[i] - r) <= res_r and abs(tg.radial_velocity_mps[i] - v) <= res_v \
                and abs(tg.azimuth_rad[i] - az) <= math.radians(5) and tg.snr_db[i] >= 10
            found += ok
    assert total > 100
    assert found / total >= 0.85


def test_two_people_one_metre_apart_at_the_same_range_are_two_targets() -> None:
    # both at 3 m, 1 m apart across the view, one walking in and one walking out
    a = walker(1, (3.0, 0.5), (1.0, 0.5), 1.0)
    b = walker(2, (2.0, -0.5), (4.0, -0.5), 1.0)
    scene = Scene(cfg=SimScene(scenario="empty"), walkers=[a, b])
    ch, rng = chain(), np.random.default_rng(2)
    resolved = frames = 0
    for t in np.arange(0.0, 4.0, 0.01):
        sa, sb = scene.people(t)
        ra, rb = truth_of(sa, t)[0], truth_of(sb, t)[0]
        if abs(ra - rb) > 0.1:  # only the moments when they are at the same range
            continue
        assert abs(sa.xy[1] - sb.xy[1]) == pytest.approx(1.0)
        frames += 1
        tg = ch.process(radar_cube(scene, t, P, rng)).targets
        near = [i for i in range(len(tg)) if abs(tg.range_m[i] - ra) < 0.3]
        sides = {int(np.sign(tg.xyz_m[i, 0])) for i in near}
        resolved += sides == {-1, 1}
    assert frames >= 5
    assert resolved >= 0.9 * frames


@pytest.mark.parametrize("n", [2, 7, 24, 64, 128])
def test_the_range_window_is_scipys_dolph_chebyshev(n) -> None:
    from scipy.signal.windows import chebwin

    assert np.allclose(chebyshev_window(n, RANGE_SIDELOBE_DB), chebwin(n, RANGE_SIDELOBE_DB), atol=1e-9)


def test_two_people_two_range_bins_apart_at_the_same_speed_are_two_targets() -> None:
    """Two people crossing, 30 cm (two 15 cm range bins) apart, on either side of the radar's axis,
    walking at the same speed: one range-Doppler cell each, side by side. The range window's main
    lobe decides whether the fainter is a peak of its own (a Hann window's: 16 % of frames)."""
    ch, rng = chain(), np.random.default_rng(7)
    a = math.radians(15)
    frames, told_apart = 100, 0
    for _ in range(frames):
        r = 3.0 + rng.uniform(0.0, 0.15)  # anywhere within a range bin
        pos = np.array([[-r * math.sin(a), r * math.cos(a), 0.0], [(r + 0.3) * math.sin(a), (r + 0.3) * math.cos(a), 0.0]])
        tg = ch.process(synthesize(pos, np.array([0.8, 0.8]), np.array([1.0, 0.7]), P, rng)).targets
        told_apart += len(tg) == 2 and {int(np.sign(x)) for x in tg.xyz_m[:, 0]} == {-1, 1}
    assert told_apart >= 0.5 * frames


def test_someone_standing_is_a_still_target_and_a_walker_is_not() -> None:
    """With frame_average, a target found only in the still part (breathing, nothing moving in its
    range bins) says so: the tracker takes it as someone not walking."""
    standing = walker(1, (2.5, 0.6), (2.5, 0.6), 0.0)
    walking = walker(2, (4.0, -0.6), (1.5, -0.6), 1.0)
    scene = Scene(cfg=SimScene(scenario="empty"), walkers=[standing, walking])
    ch, rng = chain(clutter="frame_average"), np.random.default_rng(5)
    said: dict[int, list[bool]] = {1: [], 2: []}
    for f in range(120):
        t = f * 0.02  # the walker is moving all the while (2.5 m takes them 2.5 s and more)
        tg = ch.process(radar_cube(scene, t, P, rng)).targets
        if f < 40:  # the slow average over frames learns the room first
            continue
        for s in scene.people(t):
            r, _, az = truth_of(s, t)
            near = [i for i in range(len(tg)) if abs(tg.range_m[i] - r) < 0.3 and abs(tg.azimuth_rad[i] - az) * r < 0.5]
            said[s.walker.id] += [bool(tg.still[i]) for i in near]
    assert len(said[1]) > 40 and np.mean(said[1]) >= 0.9, said[1]  # standing: found in the still part
    # walking: hardly ever (measured 1 of 86: a piece of the walker's changed echo clear of their motion)
    assert len(said[2]) > 40 and np.mean(said[2]) <= 0.05, said[2]
    assert not chain().process(radar_cube(scene, 1.0, P, rng)).targets.still.any()  # no still part: never said


def test_no_more_than_one_false_target_per_hundred_empty_frames() -> None:
    scene = build_scene(SimScene(scenario="empty"))
    ch, rng = chain(), np.random.default_rng(3)
    false = sum(len(ch.process(radar_cube(scene, f * 0.05, P, rng)).targets) for f in range(300))
    assert false <= 3


def test_a_point_target_is_where_it_was_put() -> None:
    ch, rng = chain(angle_method="bartlett"), np.random.default_rng(4)
    for r, az, el, v in [(3.0, 20, 0, 1.0), (2.0, -35, 5, 0.8), (4.0, 30, -5, -0.5)]:
        a, e = math.radians(az), math.radians(el)
        pos = np.array([[r * math.cos(e) * math.sin(a), r * math.cos(e) * math.cos(a), r * math.sin(e)]])
        tg = ch.process(synthesize(pos, np.array([v]), np.array([1.0]), P, rng)).targets
        assert len(tg) == 1
        assert tg.range_m[0] == pytest.approx(r, abs=0.15)
        assert math.degrees(tg.azimuth_rad[0]) == pytest.approx(az, abs=2)
        assert math.degrees(tg.elevation_rad[0]) == pytest.approx(el, abs=2)
        assert tg.radial_velocity_mps[0] == pytest.approx(v, abs=ch.params.velocity_resolution_mps)
        # proper spherical coordinates, not the paper's equation (3)
        assert tg.xyz_m[0] == pytest.approx(pos[0], abs=0.2)


def test_a_faint_targets_azimuth_is_read_from_both_rows_of_the_array() -> None:
    """On the 2x2 array each row of two gives the azimuth's phase; both together, the noise's share
    halves. A faint point (about 21 dB) at 20°: one row alone reads it 1.8° RMS off, both 1.3°."""
    ch, rng = chain(), np.random.default_rng(5)
    a = math.radians(20)
    pos = np.array([[3.0 * math.sin(a), 3.0 * math.cos(a), 0.0]])
    err = []
    for _ in range(200):
        tg = ch.process(synthesize(pos, np.array([0.7]), np.array([0.15]), P, rng)).targets
        assert len(tg) >= 1
        err.append(tg.azimuth_rad[int(np.argmax(tg.snr_db))] - a)
    assert math.degrees(float(np.sqrt(np.mean(np.square(err))))) < 1.5


def test_a_targets_radial_velocity_is_read_between_doppler_bins() -> None:
    """A bin is 0.26 m/s wide: a velocity half-way between two is read within a fifth of a bin, not
    at either bin's centre."""
    ch, rng = chain(), np.random.default_rng(6)
    res = ch.params.velocity_resolution_mps
    for v in (1.5 * res, -2.5 * res, 4.3 * res):
        tg = ch.process(synthesize(np.array([[0.5, 2.5, 0.0]]), np.array([v]), np.array([1.0]), P, rng)).targets
        assert len(tg) == 1
        assert tg.radial_velocity_mps[0] == pytest.approx(v, abs=0.2 * res)


@pytest.mark.parametrize("cfar", ["ca1d", "ca2d", "os2d", "peaks"])
def test_every_cfar_finds_a_lone_walker(cfar) -> None:
    scene = Scene(cfg=SimScene(scenario="empty"), walkers=[walker(1, (4.0, 0.3), (1.0, 0.3), 1.2)])
    ch, rng = chain(cfar=cfar, guard=1, train=4, threshold_db=12), np.random.default_rng(5)
    hits = 0
    for k in range(10):
        t = 1.0 + 0.1 * k
        r = truth_of(scene.people(t)[0], t)[0]
        tg = ch.process(radar_cube(scene, t, P, rng)).targets
        hits += bool(len(tg)) and float(np.min(np.abs(tg.range_m - r))) < 0.3
    assert hits >= 9


def test_each_target_carries_its_azimuths_noise_from_the_radars_noise_model() -> None:
    """An array with no 2x2 square of elements (an L of three, as the BGT60's) publishes every
    target with how far off its azimuth is at its SNR, by the configured model: a fainter target's
    is larger, and a radar said to be twice as sharp publishes half (within the model's limits)."""
    from service import keys
    from service.config.workers import AzimuthNoise, RadarWorker
    from service.radar.worker import RadarStep
    from service.runtime.testnode import TestNode

    ell = ChirpParams(rx_positions_lambda=((0.0, 0.0), (0.5, 0.0), (0.0, 0.5)))
    scene = build_scene(SimScene(people=5))
    rng = np.random.default_rng(4)
    cubes = [cube_message(radar_cube(scene, 0.37 * f, ell, rng), ell) for f in range(12)]
    sigmas = {}
    for name, noise in (("default", AzimuthNoise()), ("sharp", AzimuthNoise(sigma_rad=0.023, min_rad=0.001))):
        node, got = TestNode(RadarStep(RadarWorker(azimuth_noise=noise))), []
        for cube in cubes:
            node.advance(0.05)
            (targets, *_) = node.feed(keys.raw("radar", "radar0"), cube)  # through the wire codec, both ways
            got += [(t.snr_db, t.azimuth_sigma_rad) for t in targets.body.targets]
        sigmas[name] = np.array(got, float)
    default, sharp = sigmas["default"], sigmas["sharp"]
    assert len(default) >= 6 and np.array_equal(default[:, 0], sharp[:, 0])  # the same targets
    order = np.argsort(default[:, 0])
    assert np.all(np.diff(default[order, 1]) <= 1e-12)  # fainter: larger (never smaller)
    inside = (default[:, 1] > 0.01) & (default[:, 1] < 0.15)
    assert inside.any()
    assert np.allclose(sharp[inside, 1], default[inside, 1] / 2)


def test_an_echo_of_one_wave_has_no_residual_and_two_in_one_cell_have_one() -> None:
    """On the 2x2 array a lone point's echo is one plane wave (residual under 0.02); two points of
    equal strength at one range and speed, 30° apart in azimuth and 20° in elevation (a head and a
    leg beside a torso), are not (over 0.2), and the worker publishes the second's azimuth as the
    less sure. (Two at one height are not told so: both rows of the square see the same.)"""
    from service import keys
    from service.config.workers import RadarWorker
    from service.radar.worker import RadarStep
    from service.runtime.testnode import TestNode

    ch, rng = chain(), np.random.default_rng(7)
    one = np.array([[3.0 * math.sin(0.1), 3.0 * math.cos(0.1), 0.0]])
    two = np.array([[3.0 * math.cos(e) * math.sin(a), 3.0 * math.cos(e) * math.cos(a), 3.0 * math.sin(e)]
                    for a, e in ((math.radians(-15), math.radians(-10)), (math.radians(15), math.radians(10)))])
    lone = synthesize(one, np.array([0.8]), np.array([1.0]), P, rng)
    pair = synthesize(two, np.array([0.8, 0.8]), np.array([1.0, 1.0]), P, rng)
    t1, t2 = ch.process(lone).targets, ch.process(pair).targets
    assert t1.wave_residual is not None and t2.wave_residual is not None
    assert len(t1) == 1 and float(t1.wave_residual[0]) < 0.02
    assert float(t2.wave_residual[int(np.argmax(t2.snr_db))]) > 0.2
    sigma = []
    for cube in (lone, pair):
        node = TestNode(RadarStep(RadarWorker()))
        node.advance(0.05)
        (targets, *_) = node.feed(keys.raw("radar", "radar0"), cube_message(cube, P))
        sigma.append(max(targets.body.targets, key=lambda t: t.snr_db).azimuth_sigma_rad)
    assert sigma[1] > 3 * sigma[0]


def test_dbscan_matches_the_definition() -> None:
    pts = np.array([[0, 0], [0.2, 0], [0.4, 0], [3, 3], [3.1, 3], [10, 10]], float)
    assert dbscan(pts, 0.25, 1).tolist() == [0, 0, 0, 1, 1, 2]
    assert dbscan(pts, 0.25, 2).tolist() == [0, 0, 0, 1, 1, -1]
    assert dbscan(np.zeros((0, 2)), 1, 1).size == 0


def test_a_ti_style_cube_of_other_shape_goes_through_the_chain() -> None:
    """TDM-MIMO cube: 2 TX x 4 RX, 128 chirps, complex I/Q: the real OpenRadar asset."""
    raw = np.load(ROOT.parent / "shared" / "data" / "radar_ti_openradar_adc" / "doppler_example_1.npy")
    fix = lambda v: ((v.astype(np.int64) + 32768) % 65536) - 32768  # noqa: E731 (unsigned codes, see SOURCE.md)
    cube = (fix(raw.real) + 1j * fix(raw.imag)).astype(np.complex64)  # [chirps, virtual, samples]
    cube = cube.transpose(1, 0, 2)  # [virtual rx, chirps, samples]
    from schemas import RadarCube

    msg = RadarCube(adc=cube, carrier_hz=77.42e9, bandwidth_hz=60e12 * 128 / 2.5e6, sample_rate_hz=2.5e6,
                    chirp_duration_s=128 / 2.5e6, chirp_period_s=92e-6, num_tx=1,
                    rx_positions_lambda=[(0.5 * i, 0.0) for i in range(8)])
    out = RadarChain(cube_params(msg), ChainConfig(max_range_m=8.0)).process(msg.adc)
    assert out.power.shape == (128, 128)
    assert len(out.targets) >= 1  # the notebook's mover and reflector


def test_ifx_recording_of_a_person_breathing_gives_a_target_near_the_sensor() -> None:
    from service.datasets import ifx_cubes

    gen, hz = ifx_cubes(ROOT.parent / "shared" / "data" / "radar_bgt60tr13c_person_breathing")
    msgs = [m for _, m, _ in gen]
    # a person breathing is still within a frame: only the average over frames removes the room and not them
    ch = RadarChain(cube_params(msgs[0]), ChainConfig(max_range_m=0.87, min_range_m=0.05, threshold_db=10,
                                                      clutter="frame_average"))
    ranges = [t for m in msgs for t in ch.process(m.adc).targets.range_m]
    assert len(ranges) > 0.5 * len(msgs)  # a target in most frames
    # Where the chain puts them must be where what moves between frames is, found here with plain
    # numpy (range FFT, minus the mean over frames, strongest bin): the recording has no truth.
    res = cube_params(msgs[0]).range_resolution_m
    adc = np.stack([m.adc for m in msgs])
    spec = np.fft.rfft(adc - adc.mean(axis=-1, keepdims=True), axis=-1)
    moving = (np.abs(spec - spec.mean(axis=0, keepdims=True)) ** 2).mean(axis=(0, 1, 2))
    peak_m = (int(np.argmax(moving[2:])) + 2) * res
    assert abs(float(np.median(ranges)) - peak_m) <= 1.5 * res, (np.median(ranges), peak_m)
    q25, q75 = np.percentile(ranges, [25, 75])
    assert q75 - q25 <= 3 * res  # someone sitting still: the range holds from frame to frame


# --- the TI driver --------------------------------------------------------------------------


def test_parser_resynchronises_after_garbage_and_cut_frames() -> None:
    rng = np.random.default_rng(6)
    frames = [build_frame(i, rng.random((i % 5 + 1, 4)), snr_db=np.full(i % 5 + 1, 12.5), stats=(1, 2, 3, 4, 5, 6))
              for i in range(20)]
    stream = b""
    for i, f in enumerate(frames):
        stream += rng.bytes(int(rng.integers(0, 50)))
        if i % 7 == 3:
            stream += f[: len(f) // 2]  # a cut frame, then the whole one
        stream += f
    p = FrameParser()
    out = []
    for k in range(0, len(stream), 37):
        out += p.feed(stream[k : k + 37])
    assert [f.frame_number for f in out] == list(range(20))
    assert p.bad_frames == 3
    assert out[4].snr_db.tolist() == [12.5] * 5 and out[4].stats["active_frame_cpu_load"] == 5


def _pty() -> tuple[int, str]:
    master, slave = os.openpty()
    tty.setraw(slave)
    tty.setraw(master)
    return master, os.ttyname(slave)


def test_ti_driver_reads_frames_through_real_pseudo_terminals(tmp_path, endpoint, spawn) -> None:
    cli_m, cli_name = _pty()
    data_m, data_name = _pty()
    cfgfile = tmp_path / "chirp.cfg"
    cfgfile.write_text("% demo\nsensorStop\nflushCfg\nchannelCfg 15 7 0\nsensorStart\n")
    cfg = tmp_path / "c.toml"
    cfg.write_text(f'robot = "ti"\n[zenoh]\nlisten = ["{endpoint}"]\n[[sensors]]\nname = "ti0"\nkind = "ti_mmwave"\n'
                   f'cli_port = "{cli_name}"\ndata_port = "{data_name}"\ncfg_file = "{cfgfile}"\n'
                   '[workers.fusion]\nenabled = false\n[workers.radar]\nradar = "ti0"\nenabled = false\n'
                   '[workers.detect]\nenabled = false\n')
    got: list[RadarPoints] = []
    commands: list[str] = []
    health: dict = {}
    stop = threading.Event()
    rng = np.random.default_rng(7)
    frames = [build_frame(i, np.column_stack([rng.random((3, 3)), np.full(3, 0.5)]), snr_db=np.full(3, 20.0)) for i in range(30)]

    def cli_emulator() -> None:
        buf = b""
        while not stop.is_set():
            try:
                buf += os.read(cli_m, 256)
            except OSError:
                return
            while b"\n" in buf:
                line, buf = buf.split(b"\n", 1)
                commands.append(line.decode())
                os.write(cli_m, line + b"\r\nDone\r\nmmwDemo:/>")

    def data_emulator() -> None:
        wait_for(lambda: "sensorStart" in commands, 30, what="the driver to start the sensor")
        # A frame sent before the node's session has reached ours would be lost on the way, not by the
        # driver: its first health message says the route is there.
        wait_for(lambda: "h" in health, 30, what="the node's first health message")
        time.sleep(0.5)
        for i, f in enumerate(frames):
            os.write(data_m, rng.bytes(int(rng.integers(1, 40))))
            if i % 10 == 5:
                os.write(data_m, f[: len(f) - 20])  # cut
            os.write(data_m, f)
            time.sleep(0.02)

    threads = [threading.Thread(target=cli_emulator, daemon=True), threading.Thread(target=data_emulator, daemon=True)]
    import zenoh

    from service.bus import zenoh_config

    with zenoh.open(zenoh_config("peer", listen=[endpoint])) as s:
        s.declare_subscriber("fusewatch/ti/raw/radar/ti0",
                             lambda smp: got.append(decode(smp.payload.to_bytes(), RadarPoints).body))
        s.declare_subscriber("fusewatch/ti/health/ti0", lambda smp: health.update(h=decode(smp.payload.to_bytes()).body))
        node = spawn("node", "ti0", "--config", str(cfg), "--connect", endpoint, name="ti")
        for t in threads:
            t.start()
        wait_for(lambda: len(got) >= 30, 40,
                 what=f"30 frames (got {len(got)}; commands {commands}; health {'h' in health}; {node.output()[-500:]})")
        assert [p.frame_number for p in got] == list(range(30))
        assert np.allclose(got[7].xyz_m, np.frombuffer(frames[7][48:48 + 48], "<f4").reshape(3, 4)[:, :3])
        assert got[7].snr_db.tolist() == [20.0, 20.0, 20.0]
        assert commands[:4] == ["sensorStop", "flushCfg", "channelCfg 15 7 0", "sensorStart"]
        wait_for(lambda: "h" in health and health["h"].decode_errors.get("uart") == 3, 5, what="bad frames in health")
    stop.set()


def test_raw_cube_files_load_with_their_parameters(tmp_path) -> None:
    import json

    from drivers.radar.cube_file import load
    from service.errors import DriverError

    rng = np.random.default_rng(8)
    iq = rng.integers(-2000, 2000, (3, 4, 24, 64, 2)).astype("<i2")
    (tmp_path / "cap.bin").write_bytes(iq.tobytes())
    meta = {"rx": 4, "chirps": 24, "samples": 64, "carrier_hz": 60e9, "bandwidth_hz": 1e9, "sample_rate_hz": 2e6,
            "chirp_duration_s": 32e-6, "chirp_period_s": 4e-4}
    (tmp_path / "cap.json").write_text(json.dumps(meta))
    cubes, m = load(tmp_path / "cap.bin")
    assert cubes.shape == (3, 4, 24, 64) and cubes.dtype == np.complex64
    assert cubes[1, 2, 3, 4] == complex(iq[1, 2, 3, 4, 0], iq[1, 2, 3, 4, 1])
    del meta["bandwidth_hz"]
    (tmp_path / "cap.json").write_text(json.dumps(meta))
    with pytest.raises(DriverError, match="cap.json: bandwidth_hz: missing"):
        load(tmp_path / "cap.bin")


@pytest.mark.skipif(not (ROOT.parent / "shared" / "data" / "radar_ti_openradar_adc").exists(), reason="no recordings")
def test_eval_radar_on_the_real_recordings_agrees_with_what_their_sources_say() -> None:
    from service.evaluate.radar import evaluate

    rows = {r["recording"]: r for r in evaluate(ROOT.parent / "shared" / "data")}
    person = rows["bgt60_person_breathing"]
    assert person["frames_with_target"] > 0.9  # type: ignore[operator]
    assert abs(person["median_range_m"] - person["moving_energy_peak_m"]) <= 1.5 * person["range_resolution_m"]  # type: ignore[operator]
    mover = rows["openradar_simple_frame_1"]  # the notebook: a target moving towards the radar near bin 40
    assert abs(mover["nearest_to_mover_m"] - mover["mover_said_m"]) <= 2 * mover["range_resolution_m"]  # type: ignore[operator]
    for n in (2, 3):  # corner reflectors, no positions documented: at least that many targets stay with clutter off
        assert rows[f"bgt60_{n}_reflectors"]["targets_per_frame_median"] >= n  # type: ignore[operator]
