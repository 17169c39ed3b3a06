"""TI mmWave SDK UART output: frames on the magic word, a header, then TLVs.

Frame: magic 02 01 04 03 06 05 08 07, then eight uint32 (version, total packet length,
platform, frame number, CPU cycles, detected objects, TLV count, subframe), then TLVs of
(uint32 type, uint32 payload length, payload). The packet is padded to a multiple of 32 bytes.
Parsing is pure (bytes in, frames out) so it can be tested without a sensor.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, field

import numpy as np

MAGIC = b"\x02\x01\x04\x03\x06\x05\x08\x07"
HEADER = struct.Struct("<8I")
HEADER_LEN = len(MAGIC) + HEADER.size
TLV = struct.Struct("<2I")
MAX_PACKET = 1 << 20

DETECTED_POINTS, RANGE_PROFILE, NOISE_PROFILE, AZIMUTH_HEATMAP, RANGE_DOPPLER, STATS, SIDE_INFO = 1, 2, 3, 4, 5, 6, 7
STATS_FIELDS = ("inter_frame_processing_us", "transmit_output_us", "inter_frame_margin_us",
                "inter_chirp_margin_us", "active_frame_cpu_load", "inter_frame_cpu_load")


@dataclass
class TIFrame:
    frame_number: int
    xyz_m: np.ndarray  # [N, 3] float32, sensor frame (x right, y forward, z up)
    velocity_mps: np.ndarray  # [N]
    snr_db: np.ndarray  # [N]
    range_profile: np.ndarray | None = None
    range_doppler: np.ndarray | None = None
    stats: dict[str, int] = field(default_factory=dict)


@dataclass
class FrameParser:
    """Feed bytes as they arrive; complete frames come out. Garbage and cut frames are skipped
    by resynchronising on the next magic word, and counted."""

    range_bins: int | None = None  # for the range-Doppler TLV's shape
    buf: bytearray = field(default_factory=bytearray)
    frames: int = 0
    bad_frames: int = 0
    skipped_bytes: int = 0

    def reset(self) -> None:
        """A new connection: nothing of the last one is parsed on it (the counts go on)."""
        self.buf.clear()

    def feed(self, data: bytes) -> list[TIFrame]:
        self.buf += data
        out: list[TIFrame] = []
        while True:
            i = self.buf.find(MAGIC)
            if i < 0:
                keep = len(MAGIC) - 1  # a magic word may straddle the next read
                if len(self.buf) > keep:
                    self.skipped_bytes += len(self.buf) - keep
                    del self.buf[: len(self.buf) - keep]
                return out
            if i > 0:
                self.skipped_bytes += i
                del self.buf[:i]
            if len(self.buf) < HEADER_LEN:
                return out
            version, total, platform, number, cycles, n_obj, n_tlv, sub = HEADER.unpack_from(self.buf, len(MAGIC))
            if total < HEADER_LEN or total > MAX_PACKET or n_tlv > 64:
                self._bad(1)
                continue
            # A cut frame: another magic word arrives before this packet is complete.
            nxt = self.buf.find(MAGIC, len(MAGIC), min(total, len(self.buf)))
            if nxt > 0:
                self._bad(nxt)
                continue
            if len(self.buf) < total:
                return out
            packet = bytes(self.buf[:total])
            del self.buf[:total]
            try:
                out.append(self._parse(packet, number, n_obj, n_tlv))
                self.frames += 1
            except (ValueError, struct.error):
                self.bad_frames += 1

    def _bad(self, skip: int) -> None:
        self.bad_frames += 1
        self.skipped_bytes += skip
        del self.buf[:skip]

    def _parse(self, packet: bytes, number: int, n_obj: int, n_tlv: int) -> TIFrame:
        off = HEADER_LEN
        xyz = np.zeros((0, 3), np.float32)
        vel = np.zeros(0, np.float32)
        snr = None
        frame = TIFrame(number, xyz, vel, np.zeros(0, np.float32))
        for _ in range(n_tlv):
            if off + TLV.size > len(packet):
                raise ValueError("TLV header past the end of the packet")
            kind, length = TLV.unpack_from(packet, off)
            off += TLV.size
            if off + length > len(packet):
                raise ValueError(f"TLV {kind} of {length} bytes runs past the packet")
            body = packet[off : off + length]
            off += length
            if kind == DETECTED_POINTS:
                if length != 16 * n_obj:
                    raise ValueError(f"{n_obj} points need {16 * n_obj} bytes, TLV has {length}")
                pts = np.frombuffer(body, "<f4").reshape(n_obj, 4)
                frame.xyz_m, frame.velocity_mps = pts[:, :3].copy(), pts[:, 3].copy()
            elif kind == SIDE_INFO:
                if length != 4 * n_obj:
                    raise ValueError(f"side info for {n_obj} points needs {4 * n_obj} bytes, has {length}")
                si = np.frombuffer(body, "<i2").reshape(n_obj, 2)
                snr = si[:, 0].astype(np.float32) * 0.1
            elif kind == RANGE_PROFILE:
                frame.range_profile = np.frombuffer(body, "<u2").astype(np.float32) / 512.0  # Q9 -> log2 units
            elif kind == RANGE_DOPPLER:
                rd = np.frombuffer(body, "<u2")
                bins = self.range_bins or (len(frame.range_profile) if frame.range_profile is not None else 0)
                if bins and rd.size % bins == 0:
                    frame.range_doppler = rd.reshape(bins, -1).astype(np.float32)
            elif kind == STATS and length >= 24:
                frame.stats = dict(zip(STATS_FIELDS, struct.unpack_from("<6I", body)))
        frame.snr_db = snr if snr is not None else np.zeros(frame.xyz_m.shape[0], np.float32)
        return frame


def build_frame(number: int, points: np.ndarray, snr_db: np.ndarray | None = None,
                range_profile: np.ndarray | None = None, stats: tuple[int, ...] | None = None) -> bytes:
    """A frame as the sensor sends it (used by the emulator and tests). points: [N, 4] x, y, z, v."""
    pts = np.asarray(points, "<f4").reshape(-1, 4)
    tlvs = [(DETECTED_POINTS, pts.tobytes())]
    if snr_db is not None:
        si = np.stack([np.round(np.asarray(snr_db) * 10), np.full(len(pts), 50)], axis=1).astype("<i2")
        tlvs.append((SIDE_INFO, si.tobytes()))
    if range_profile is not None:
        tlvs.append((RANGE_PROFILE, np.asarray(range_profile, "<u2").tobytes()))
    if stats is not None:
        tlvs.append((STATS, struct.pack("<6I", *stats)))
    body = b"".join(TLV.pack(k, len(v)) + v for k, v in tlvs)
    total = HEADER_LEN + len(body)
    total += (-total) % 32
    header = MAGIC + HEADER.pack(0x03050004, total, 0xA6843, number, 0, len(pts), len(tlvs), 0)
    return (header + body).ljust(total, b"\0")
