"""The Slamtec RPLIDAR A1 / A2 serial protocol: requests, response descriptors, scan nodes
(../shared/HARDWARE.md; checked against Slamtec/rplidar_sdk sdk/include/sl_lidar_cmd.h and
sl_lidar_protocol.h)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

SYNC = 0xA5
SYNC2 = 0x5A
STOP = 0x25
RESET = 0x40
SCAN = 0x20
FORCE_SCAN = 0x21
GET_INFO = 0x50
GET_HEALTH = 0x52
SET_MOTOR_PWM = 0xF0

TYPE_INFO = 0x04
TYPE_HEALTH = 0x06
TYPE_SCAN = 0x81
DESCRIPTOR_BYTES = 7
NODE_BYTES = 5
SCAN_DESCRIPTOR = bytes.fromhex("A55A0500004081")
HEALTH_NAMES = {0: "good", 1: "warning", 2: "error"}


def request(command: int, payload: bytes = b"") -> bytes:
    """A request; one with a payload carries its size and an XOR checksum of every byte."""
    if not payload:
        return bytes([SYNC, command])
    body = bytes([SYNC, command, len(payload)]) + payload
    check = 0
    for b in body:
        check ^= b
    return body + bytes([check])


@dataclass(frozen=True)
class Descriptor:
    length: int
    mode: int  # 0 = one response, 1 = a stream of them
    type: int


def parse_descriptor(data: bytes) -> Descriptor:
    if len(data) != DESCRIPTOR_BYTES or data[0] != SYNC or data[1] != SYNC2:
        raise ValueError(f"bad response descriptor {data.hex()}")
    word = int.from_bytes(data[2:6], "little")
    return Descriptor(word & 0x3FFFFFFF, word >> 30, data[6])


def descriptor(length: int, mode: int, kind: int) -> bytes:
    return bytes([SYNC, SYNC2]) + ((length & 0x3FFFFFFF) | (mode << 30)).to_bytes(4, "little") + bytes([kind])


@dataclass(frozen=True)
class Nodes:
    start: np.ndarray  # bool: this node begins a revolution
    quality: np.ndarray  # uint8, 0-63
    angle_deg: np.ndarray  # float32, clockwise from the lidar's forward
    distance_m: np.ndarray  # float32; NaN = no return


def node_valid(raw: np.ndarray) -> np.ndarray:
    """[N, 5] uint8 -> bool [N]: the start bit and its inverse differ, and the check bit is set."""
    b0 = raw[:, 0]
    valid: np.ndarray = ((b0 & 1) != ((b0 >> 1) & 1)) & ((raw[:, 1] & 1) == 1)
    return valid


def parse_nodes(raw: np.ndarray) -> Nodes:
    """[N, 5] uint8 of valid nodes."""
    b = raw.astype(np.uint16)
    angle_q6 = (b[:, 1] >> 1) | (b[:, 2] << 7)
    dist_q2 = b[:, 3] | (b[:, 4] << 8)
    dist = np.where(dist_q2 == 0, np.nan, dist_q2.astype(np.float32) / 4000.0).astype(np.float32)
    return Nodes((raw[:, 0] & 1) == 1, (raw[:, 0] >> 2).astype(np.uint8), (angle_q6 / 64.0).astype(np.float32), dist)


def encode_nodes(angle_deg: np.ndarray, distance_m: np.ndarray, quality: int = 47) -> bytes:
    """Scan nodes for one revolution (the first starts it); used by the emulator."""
    n = len(angle_deg)
    start = np.zeros(n, np.uint8)
    start[0] = 1
    angle_q6 = np.round(np.asarray(angle_deg) * 64).astype(np.uint32) & 0x7FFF
    d = np.nan_to_num(np.asarray(distance_m, np.float64), nan=0.0, posinf=0.0)
    dist_q2 = np.clip(np.round(d * 4000), 0, 0xFFFF).astype(np.uint32)
    raw = np.empty((n, 5), np.uint8)
    raw[:, 0] = start | ((1 - start) << 1) | (np.where(dist_q2 > 0, quality, 0) << 2).astype(np.uint8)
    raw[:, 1] = ((angle_q6 & 0x7F) << 1 | 1).astype(np.uint8)
    raw[:, 2] = (angle_q6 >> 7).astype(np.uint8)
    raw[:, 3] = (dist_q2 & 0xFF).astype(np.uint8)
    raw[:, 4] = (dist_q2 >> 8).astype(np.uint8)
    return raw.tobytes()
