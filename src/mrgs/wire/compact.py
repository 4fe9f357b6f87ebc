"""The compact SE(2) pose of the wire format: 5..12 bytes instead of three f32 or f64.

``x sv, y sv`` in millimetres (zigzag LEB128 varints), ``theta u16`` in 2π/65536 rad
steps. Used by pose messages and shared alignments; :func:`quantize` is what a pose
becomes after a round trip, so a sender can use exactly what its receivers will read.
"""

from __future__ import annotations

import math
import struct

from mrgs.codec.varint import U32, VarintError, decode_uvarint, encode_svarint, unzigzag
from mrgs.errors import WireError
from mrgs.geometry import Pose2

__all__ = ["pack_compact_pose", "quantize", "read_compact_pose"]

_THETA = struct.Struct(">H")
_STEPS = 1 << 16


def pack_compact_pose(pose: Pose2) -> bytes:
    """``x, y`` in millimetres (zigzag varints) and ``theta`` in 2π/65536 steps (u16).

    Raises:
        ValueError: A coordinate beyond ±2147 km or not finite.
    """
    turns = (pose.theta / (2.0 * math.pi)) % 1.0
    step = round(turns * _STEPS) % _STEPS
    return (encode_svarint(round(pose.x * 1000.0)) + encode_svarint(round(pose.y * 1000.0))
            + _THETA.pack(step))


def _sv(data: bytes, pos: int, end: int, what: str) -> tuple[int, int]:
    try:
        z, pos = decode_uvarint(data, pos, end)
    except VarintError as exc:
        if exc.truncated:
            raise WireError(f"message truncated while reading {what}", "truncated") from None
        raise WireError(f"{what}: overlong varint", "bad_field") from None
    if z > U32:
        raise WireError(f"{what} = {z} exceeds {U32}", "bad_field")
    return unzigzag(z), pos


def read_compact_pose(data: bytes, pos: int, end: int) -> tuple[Pose2, int]:
    """The pose at ``data[pos:end]`` and the position after it.

    Raises:
        WireError: Truncated (``truncated``) or a coordinate out of range (``bad_field``).
    """
    x, pos = _sv(data, pos, end, "pose x")
    y, pos = _sv(data, pos, end, "pose y")
    if pos + _THETA.size > end:
        raise WireError("message truncated while reading pose theta", "truncated")
    (step,) = _THETA.unpack_from(data, pos)
    theta = step * (2.0 * math.pi / _STEPS)
    pose = Pose2(x / 1000.0, y / 1000.0, theta - 2.0 * math.pi if theta > math.pi else theta)
    return pose, pos + _THETA.size


def quantize(pose: Pose2) -> Pose2:
    """``pose`` as a receiver of :func:`pack_compact_pose` reads it."""
    raw = pack_compact_pose(pose)
    return read_compact_pose(raw, 0, len(raw))[0]
