"""The radar chain as plain functions on numpy arrays: cube -> targets.

Range FFT (Dolph-Chebyshev) -> static clutter removal -> Doppler FFT (Hann) -> non-coherent
integration over receivers -> CFAR (1D on the mean-over-Doppler range profile, or 2D) -> per-cell
angles (Capon or Bartlett, from the array's horizontal row and vertical column) -> Cartesian ->
DBSCAN -> targets.
With ``clutter = "frame_average"`` the static part each frame removes is also compared with a slow
average over frames, and what changed (people standing still, breathing) is detected again in the
zero-Doppler row, where nothing moves.

Conventions: radar frame x right, y forward (boresight), z up; azimuth positive to the right,
elevation positive up; radial velocity positive moving away from the radar.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np
import scipy.fft as sfft

from service.radar.cfar import ca_cfar_1d, ca_cfar_2d, os_cfar_2d
from service.radar.cluster import dbscan

C = 299_792_458.0
ANGLE_GRID = np.deg2rad(np.arange(-75.0, 75.01, 0.5))
# The range FFT's window: Dolph-Chebyshev, every sidelobe 45 dB down (Hann's first: 31), its main
# lobe narrower than Hann's (0.91 against 0.98 bins to -6 dB): two people a range bin or two apart
# (crossing, 15 cm bins) are told apart more often. 45 dB: the least SciPy deems fit for spectra.
RANGE_SIDELOBE_DB = 45.0


def chebyshev_window(n: int, sidelobe_db: float) -> np.ndarray:
    """The Dolph-Chebyshev window of ``n`` points, every sidelobe ``sidelobe_db`` down (as
    scipy.signal.windows.chebwin, which tests/test_radar.py checks it against). Written here
    because importing scipy.signal costs every process of the pipeline 0.7 s and, all told, about
    40 MB (the supervisor imports every worker's module before it forks them)."""
    if n < 2:
        return np.ones(n)
    order = n - 1
    beta = np.cosh(np.arccosh(10 ** (sidelobe_db / 20)) / order)
    x = beta * np.cos(np.pi * np.arange(n) / n)
    # the Chebyshev polynomial of that order at x, sampled around the unit circle
    inside = np.abs(x) <= 1
    p = np.where(inside, np.cos(order * np.arccos(np.where(inside, x, 0.0))),
                 np.cosh(order * np.arccosh(np.maximum(np.abs(x), 1.0))))
    p = np.where(x < -1, (2 * (n % 2) - 1) * p, p)
    if n % 2:
        w = np.real(np.fft.fft(p))[: (n + 1) // 2]
        w = np.concatenate((w[:0:-1], w))
    else:
        w = np.real(np.fft.fft(p * np.exp(1j * np.pi / n * np.arange(n))))[: n // 2 + 1]
        w = np.concatenate((w[:0:-1], w[1:]))
    result: np.ndarray = w / w.max()
    return result


@dataclass(frozen=True)
class CubeParams:
    """What the chain needs to know about a cube, from its message."""

    carrier_hz: float
    bandwidth_hz: float
    sample_rate_hz: float
    chirp_duration_s: float
    chirp_period_s: float
    rx: int
    chirps: int
    samples: int
    real: bool
    num_tx: int = 1
    positions_lambda: tuple[tuple[float, float], ...] = ()

    @property
    def wavelength_m(self) -> float:
        return C / (self.carrier_hz + self.bandwidth_hz / 2)

    @property
    def range_bins(self) -> int:
        return self.samples // 2 if self.real else self.samples

    @property
    def range_resolution_m(self) -> float:
        # bin spacing: (fs / N) / slope * c / 2, with slope = B / T_ramp
        slope = self.bandwidth_hz / self.chirp_duration_s
        return (self.sample_rate_hz / self.samples) * C / (2 * slope)

    @property
    def doppler_bins(self) -> int:
        return self.chirps // self.num_tx

    @property
    def velocity_resolution_mps(self) -> float:
        return self.wavelength_m / (2 * self.doppler_bins * self.chirp_period_s * self.num_tx)


MASK_SHIFTS = np.array([-1, 0, 1])  # the still part is kept a range bin or more from anything moving
GONE_RATIO = 0.5  # frame_average: a range bin holding under half the background's power has lost what stood there


@dataclass(frozen=True)
class ChainConfig:
    cfar: str = "peaks"  # peaks | ca1d | ca2d | os2d
    guard: int = 2
    train: int = 8
    threshold_db: float = 15.0
    angle_method: str = "capon"  # capon | bartlett
    max_range_m: float = 4.5
    min_range_m: float = 0.3
    eps_m: float = 0.35
    min_samples: int = 1
    max_cells: int = 64
    loading: float = 0.05  # diagonal loading for Capon, relative to the snapshot power
    clutter: str = "chirp_mean"  # chirp_mean: what does not change within a frame | frame_average: and the still part | none
    clutter_alpha: float = 0.05  # frame_average: weight of each new frame in the background


@dataclass
class Targets:
    range_m: np.ndarray
    radial_velocity_mps: np.ndarray
    azimuth_rad: np.ndarray
    elevation_rad: np.ndarray
    xyz_m: np.ndarray  # [N, 3] radar frame
    snr_db: np.ndarray
    cells: np.ndarray
    # made only of the still part (frame_average): what changed from frame to frame but not within
    # one, with nothing moving in its range bins: someone standing, breathing, not walking
    still: np.ndarray
    # how far the strongest cell's echo is from one plane wave, 0..1 (wave_residual); None where
    # the array has no 2x2 square of elements to tell it by
    wave_residual: np.ndarray | None = None

    def __len__(self) -> int:
        return int(self.range_m.shape[0])


@dataclass
class ChainOutput:
    targets: Targets
    power: np.ndarray  # [doppler, range] linear power (integrated over receivers)
    noise: float


@dataclass
class RadarChain:
    """Precomputes windows and steering vectors for one cube shape; ``process`` is the hot path."""

    params: CubeParams
    config: ChainConfig = field(default_factory=ChainConfig)

    def __post_init__(self) -> None:
        p = self.params
        self.range_window = chebyshev_window(p.samples, RANGE_SIDELOBE_DB).astype(np.float32)
        self.doppler_window = np.hanning(p.doppler_bins + 2)[1:-1].astype(np.float32)[:, None]
        self.ranges = np.arange(p.range_bins) * p.range_resolution_m
        # Doppler bins stay in FFT order (no fftshift on the hot path): bin k is fftfreq's k.
        self.velocities = np.fft.fftfreq(p.doppler_bins, 1.0 / p.doppler_bins) * p.velocity_resolution_mps
        self.alpha = 10 ** (self.config.threshold_db / 10)
        self._kernel = np.ones((3, 3), np.uint8)
        self._background: np.ndarray | None = None
        self.range_ok = (self.ranges >= self.config.min_range_m) & (self.ranges <= self.config.max_range_m)
        pos = np.asarray(p.positions_lambda or [(0.0, 0.0)] * (p.rx * p.num_tx), float)
        self.row, self.col = _row_and_column(pos)
        # Steering vectors over the angle grid for the row (azimuth) and the column (elevation).
        self.a_row = np.exp(2j * np.pi * pos[self.row, 0][None, :] * np.sin(ANGLE_GRID)[:, None])
        self.a_col = np.exp(2j * np.pi * pos[self.col, 1][None, :] * np.sin(ANGLE_GRID)[:, None])
        self._row_spacing = float(np.ptp(pos[self.row, 0])) if self.row.size > 1 else 0.5
        self._col_spacing = float(np.ptp(pos[self.col, 1])) if self.col.size > 1 else 0.5
        # A 2x2 array has two rows of two (and two columns): each pair sees the same phase step
        self.row_pairs = _pairs_like(pos, self.row)
        self.col_pairs = _pairs_like(pos, self.col)
        self.square = _square(self.row_pairs, self.col_pairs)

    def spectrum(self, adc: np.ndarray) -> np.ndarray:
        """Complex range-Doppler cube [virtual rx, doppler (FFT order), range] after clutter removal."""
        return self._spectrum(adc)[0]

    def _spectrum(self, adc: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        """The range-Doppler cube, and with frame_average the still part [virtual rx, range]."""
        p = self.params
        x = adc
        if p.num_tx > 1:
            # TX-interleaved chirps: [rx, chirp*tx, s] -> [tx*rx, chirp, s]
            x = x.reshape(p.rx, p.doppler_bins, p.num_tx, p.samples).transpose(2, 0, 1, 3).reshape(-1, p.doppler_bins, p.samples)
        if p.real:
            r = sfft.rfft(x * self.range_window, axis=-1)[..., : p.range_bins]
        else:
            r = sfft.fft(x * self.range_window, axis=-1)
        mean = r.mean(axis=1, keepdims=True)
        still = self._still_part(mean[:, 0, :]) if self.config.clutter == "frame_average" else None
        if self.config.clutter != "none":  # none: static targets stay (corner reflectors, a calibration)
            r -= mean  # static clutter: what does not change over the chirps of a frame
        r *= self.doppler_window
        return sfft.fft(r, axis=1, overwrite_x=True), still

    def _still_part(self, mean: np.ndarray) -> np.ndarray:
        """frame_average: what changed in a frame's static part [virtual rx, range] against a slow
        average over frames. A person standing still (breathing, swaying) changes from frame to
        frame and stays; walls and furniture do not. Where something that stood has left (the
        frame holds under GONE_RATIO of the background's power) the background forgets it at
        once: its image there would be a ghost for 1/alpha frames."""
        if self._background is None or self._background.shape != mean.shape:
            self._background = mean.copy()
        bg = self._background
        gone = _power(mean) < GONE_RATIO * _power(bg)
        bg[:, gone] = mean[:, gone]
        still: np.ndarray = mean - bg
        bg += self.config.clutter_alpha * still
        return still

    def _add_still(self, still: np.ndarray, rd: np.ndarray, power: np.ndarray, moving: np.ndarray) -> None:
        """Put the still part in the zero-Doppler row of the map, away (a range bin or more) from
        where something moves: a walker's own static part would be a second target beside them."""
        s = still * float(self.doppler_window.sum())  # the Doppler FFT's gain at zero
        free = np.ones(power.shape[1], bool)
        free[_clamp((moving[:, None] + MASK_SHIFTS).ravel(), 0, free.size - 1)] = False
        rd[:, 0, free] = s[:, free]
        power[0, free] = _power(s)[free] / s.shape[0]

    def detect(self, power: np.ndarray, floor: float) -> np.ndarray:
        """Detected (doppler, range) cells as an [N, 2] index array; ``floor`` is the noise level."""
        cfg = self.config
        if cfg.cfar == "ca1d":
            profile = power.mean(axis=0)
            hit_r, noise_r = ca_cfar_1d(profile, cfg.guard, cfg.train, cfg.threshold_db)
            hit_r &= self.range_ok
            # In a detected range bin, keep the Doppler cells that stand above that bin's noise.
            cells = (power > (10 ** (cfg.threshold_db / 10)) * noise_r[None, :]) & hit_r[None, :]
            if hit_r.any():
                # and always each detected bin's Doppler peak
                rb = np.flatnonzero(hit_r)
                cells[np.argmax(power[:, rb], axis=0), rb] = True
        elif cfg.cfar == "peaks":
            # Local maxima above the map's noise floor: robust when people fill the CFAR window.
            cells = (power > self.alpha * floor) & self.range_ok[None, :]
            if cells.any():
                cells &= power >= cv2.dilate(power, self._kernel, borderType=cv2.BORDER_REPLICATE)
        elif cfg.cfar == "ca2d":
            cells, _ = ca_cfar_2d(power, cfg.guard, cfg.train, cfg.threshold_db)
            cells &= self.range_ok[None, :]
        elif cfg.cfar == "os2d":
            cells, _ = os_cfar_2d(power, cfg.guard, cfg.train, cfg.threshold_db)
            cells &= self.range_ok[None, :]
        else:
            raise ValueError(f"unknown CFAR {cfg.cfar!r}; use peaks, ca1d, ca2d or os2d")
        idx = np.argwhere(cells)
        if idx.shape[0] > cfg.max_cells:
            idx = idx[np.argsort(-power[idx[:, 0], idx[:, 1]])[: cfg.max_cells]]
        return idx

    def angles(self, snaps: np.ndarray, steer: np.ndarray, elems: np.ndarray) -> np.ndarray:
        """Angle per snapshot [N, V] from the elements ``elems``, by Capon or Bartlett."""
        if elems.size < 2:
            return np.zeros(snaps.shape[0])
        if elems.size == 2:
            # Two elements, one snapshot per cell: Capon and Bartlett both peak where the
            # steering phase equals the phase between the elements; solve for it directly, from
            # every pair of elements that far apart (their cross-products summed: on the 2x2
            # array the second row halves the noise's share of the phase; radar-only seeds 1-6,
            # moving targets' azimuth error 0.058 -> 0.053 rad RMS)
            dpos = self._spacing(steer)
            first, second = self.row_pairs if steer is self.a_row else self.col_pairs
            phase = np.angle(np.einsum("np,np->n", snaps[:, second], snaps[:, first].conj()))
            result: np.ndarray = np.arcsin(_clamp(phase / (2 * np.pi * dpos), -1, 1))
            return result
        x = snaps[:, elems]  # [N, E]
        if self.config.angle_method == "bartlett":
            spec = np.abs(np.einsum("ae,ne->na", steer.conj(), x)) ** 2
        else:
            r = np.einsum("ni,nj->nij", x, x.conj())
            power = np.real(np.einsum("nii->n", r)) / elems.size
            r = r + (self.config.loading * power + 1e-12)[:, None, None] * np.eye(elems.size)[None]
            rinv = np.linalg.inv(r)
            denom = np.real(np.einsum("ae,nef,af->na", steer.conj(), rinv, steer))
            spec = 1.0 / np.maximum(denom, 1e-20)
        angles: np.ndarray = ANGLE_GRID[np.argmax(spec, axis=1)]
        return angles

    def _sub_bin_velocities(self, logp: np.ndarray, d: np.ndarray, rb: np.ndarray) -> np.ndarray:
        """Each cell's radial velocity between Doppler bins (0.26 m/s wide on the 60 GHz radar): a
        parabola through the cell and its Doppler neighbours (in dB; the axis wraps). A zero-Doppler
        cell (the still part, or what clutter removal left) stays at 0. Radar-only seeds 1-6, moving
        targets: the Doppler error's median 0.083 -> 0.037 m/s, RMS 0.269 -> 0.247."""
        nd = logp.shape[0]
        frac = np.where(d != 0, _peak_offset(logp[(d - 1) % nd, rb], logp[d, rb], logp[(d + 1) % nd, rb]), 0.0)
        result: np.ndarray = self.velocities[d] + frac * self.params.velocity_resolution_mps
        return result

    def _spacing(self, steer: np.ndarray) -> float:
        return self._row_spacing if steer is self.a_row else self._col_spacing

    def process(self, adc: np.ndarray) -> ChainOutput:
        rd, still = self._spectrum(adc)
        power = np.einsum("vdr,vdr->dr", rd.real, rd.real) + np.einsum("vdr,vdr->dr", rd.imag, rd.imag)
        power /= rd.shape[0]
        flat = power.ravel()
        noise = float(np.partition(flat, flat.size // 2)[flat.size // 2]) + 1e-20  # median: most cells are noise
        idx = self.detect(power, noise)
        if still is not None:
            self._add_still(still, rd, power, idx[:, 1])
            idx = self.detect(power, noise)
        if idx.shape[0] == 0:
            return ChainOutput(no_targets(), power, noise)
        snaps = rd[:, idx[:, 0], idx[:, 1]].T  # [N, V]
        u = np.sin(self.angles(snaps, self.a_row, self.row))  # sin(az) cos(el)
        el = self.angles(snaps, self.a_col, self.col)
        cos_el = np.cos(el)
        rng = self.ranges[idx[:, 1]]
        # x = R cos(el) sin(az) = R u;  y = R cos(el) cos(az);  z = R sin(el)
        xyz = np.empty((idx.shape[0], 3))
        xyz[:, 0] = rng * u
        xyz[:, 1] = rng * np.sqrt(np.maximum(cos_el * cos_el - u * u, 0.0))
        xyz[:, 2] = rng * np.sin(el)
        cell_power = power[idx[:, 0], idx[:, 1]]
        # Sub-bin range: a parabola through the peak and its range neighbours (in dB).
        logp = np.log(power + 1e-20)
        d, rb, last = idx[:, 0], idx[:, 1], power.shape[1] - 1
        frac = _peak_offset(logp[d, np.maximum(rb - 1, 0)], logp[d, rb], logp[d, np.minimum(rb + 1, last)])
        xyz *= (1.0 + frac * self.params.range_resolution_m / np.maximum(rng, 1e-9))[:, None]
        labels = dbscan(xyz[:, :2], self.config.eps_m, self.config.min_samples)
        still_cell = idx[:, 0] == 0 if still is not None else None  # the still part is the zero-Doppler row
        square = snaps[:, self.square] if self.square is not None else None
        targets = _group(labels, self._sub_bin_velocities(logp, d, rb), xyz, cell_power, noise, still_cell, square)
        return ChainOutput(targets, power, noise)


def _row_and_column(pos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Elements of the longest horizontal row and the longest vertical column of the array."""
    rows: dict[float, list[int]] = {}
    cols: dict[float, list[int]] = {}
    for i, (h, v) in enumerate(pos):
        rows.setdefault(round(float(v), 3), []).append(i)
        cols.setdefault(round(float(h), 3), []).append(i)
    row = max(rows.values(), key=len)
    col = max(cols.values(), key=len)
    # the row must not repeat a horizontal position (TDM arrays can overlap): keep the first of each
    row = list({round(float(pos[i, 0]), 3): i for i in reversed(row)}.values())[::-1]
    return np.asarray(sorted(row, key=lambda i: pos[i, 0])), np.asarray(sorted(col, key=lambda i: pos[i, 1]))


def _clamp(x: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """np.clip without its overhead (a few microseconds a call, ten calls a frame)."""
    result: np.ndarray = np.minimum(np.maximum(x, lo), hi)
    return result


def _peak_offset(left: np.ndarray, peak: np.ndarray, right: np.ndarray) -> np.ndarray:
    """Where, in bins (-0.5..0.5), the vertex of a parabola through a peak and its two neighbours
    lies from the peak (values in dB)."""
    den = np.minimum(left - 2 * peak + right, -1e-9)  # a peak curves down; flat gives no shift
    result: np.ndarray = _clamp(0.5 * (left - right) / den, -0.5, 0.5)
    return result


def _pairs_like(pos: np.ndarray, elems: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Every pair of elements (first[k], second[k]) whose offset is the one between the two elements
    of ``elems`` (a row or a column of two): each pair sees the same phase difference."""
    if elems.size != 2:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    step = pos[elems[1]] - pos[elems[0]]
    pairs = [(i, j) for i in range(len(pos)) for j in range(len(pos)) if np.allclose(pos[j] - pos[i], step, atol=1e-3)]
    return np.array([i for i, _ in pairs]), np.array([j for _, j in pairs])


def _power(x: np.ndarray) -> np.ndarray:
    """Power summed over the receivers, per range bin, of [virtual rx, range] values."""
    result: np.ndarray = np.einsum("vr,vr->r", x.real, x.real) + np.einsum("vr,vr->r", x.imag, x.imag)
    return result


def no_targets() -> Targets:
    """A frame with no targets."""
    z = np.zeros(0)
    return Targets(z, z, z, z, np.zeros((0, 3)), z, np.zeros(0, np.int64), np.zeros(0, bool))


def _square(row_pairs: tuple[np.ndarray, np.ndarray], col_pairs: tuple[np.ndarray, np.ndarray]) -> np.ndarray | None:
    """Four elements on a square, [a, a + the row's step, a + the column's, a + both], or None."""
    right = dict(zip(row_pairs[0].tolist(), row_pairs[1].tolist()))
    up = dict(zip(col_pairs[0].tolist(), col_pairs[1].tolist()))
    for a, b in right.items():
        if a in up and b in up:
            return np.array([a, b, up[a], up[b]])
    return None


def wave_residual(x: np.ndarray) -> np.ndarray:
    """[N] how far each snapshot of a 2x2 square of elements [N, 4] (ordered as _square) is from
    one plane wave, 0..1. One wave's phases add alike across the square's two diagonals
    (x0 x3 = x1 x2), so the residual is what else the echo holds from another direction in both
    azimuth and elevation: a person's head and legs beside, above and below the torso. (Sources at
    one height look alike to both rows, so they leave none.) It says how far off the azimuth is
    better than the SNR does (AzimuthNoise.from_residual, with what was measured)."""
    a, b = x[:, 0] * x[:, 3], x[:, 1] * x[:, 2]
    result: np.ndarray = np.abs(a - b) / np.maximum(np.abs(a) + np.abs(b), 1e-30)
    return result


def _group(labels: np.ndarray, vel: np.ndarray, xyz: np.ndarray, power: np.ndarray, noise: float,
           still_cell: np.ndarray | None = None, square: np.ndarray | None = None) -> Targets:
    """One target per cluster, where its strongest cell is (limbs and sidelobes pull a centroid
    off the body); its cells are counted. ``still_cell``: which cells are the still part's;
    ``square``: each cell's snapshot on the array's 2x2 square, for its peak's wave_residual."""
    keep = labels >= 0
    if not keep.any():
        return no_targets()
    labels, vel, xyz, power = labels[keep], vel[keep], xyz[keep], power[keep]
    n = int(labels.max()) + 1
    peak = [-1] * n
    lab = labels.tolist()
    for i in np.argsort(-power).tolist():  # strongest first: the first cell seen per label is its peak
        if peak[lab[i]] < 0:
            peak[lab[i]] = i
    xyz_c = xyz[peak]
    r_c = np.sqrt(np.einsum("ij,ij->i", xyz_c, xyz_c))
    return Targets(
        range_m=r_c,
        radial_velocity_mps=vel[peak],
        azimuth_rad=np.arctan2(xyz_c[:, 0], xyz_c[:, 1]),
        elevation_rad=np.arcsin(_clamp(xyz_c[:, 2] / np.maximum(r_c, 1e-9), -1, 1)),
        xyz_m=xyz_c,
        snr_db=10 * np.log10(power[peak] / noise),
        cells=np.bincount(labels, minlength=n),
        still=(np.bincount(labels, ~still_cell[keep], n) == 0) if still_cell is not None else np.zeros(n, bool),
        wave_residual=wave_residual(square[keep][peak]) if square is not None else None,
    )
