"""The body of a shared-alignment message: a global alignment one robot computed.

A robot that ran a global search between two grids of its merge tree publishes the
result, so that a teammate holding the same grids verifies it by tracking instead of
searching again (:mod:`mrgs.node.alignments`). Body (``uv``/``sv`` LEB128 varints)::

    body_version u8   1 (anything else: ``bad_version``)
    flags        u8   bit 0: the search accepted the alignment; other bits 0
    grids        8    XXH3-64 of both grids (their geometry and cells)
    side A       n uv (1..255), n x member (ids strictly increasing)
    side B       the same; no robot on both sides
    transform    compact pose (x, y mm sv; theta u16): B's frame into A's
    acceptance   u16  ω x 65535
    overlap      u16  x 65535
    margin       u16  x 65535 (the evidence margin over the runner-up hypothesis)

A member is ``id (u8 length + ASCII), epoch uv, version uv (< 2**32)``: the map version
of that robot in the grid. A side's frame is its lowest id's map frame (the merge tree's
component frame). Two one-robot sides with 6-character ids take 56..63 bytes.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from itertools import pairwise

from mrgs.codec.varint import U32, U64, VarintError, decode_uvarint, encode_uvarint
from mrgs.errors import WireError
from mrgs.geometry import Pose2
from mrgs.wire.compact import pack_compact_pose, read_compact_pose

__all__ = ["BODY_VERSION", "MAX_MEMBERS", "Member", "SharedAlignment", "pack_alignment",
           "read_alignment"]

BODY_VERSION = 1
MAX_MEMBERS = 255
GRIDS_BYTES = 8
_ACCEPTED = 0x01
_SCALE = 65535
_ID_RE = re.compile(r"[A-Za-z0-9._:\-]{1,64}")


@dataclass(frozen=True)
class Member:
    """One robot's map in a grid: its id, epoch and map version."""

    robot: str
    epoch: int
    version: int


@dataclass(frozen=True)
class SharedAlignment:
    """A global alignment of grid B (side ``b``) into grid A (side ``a``).

    ``acceptance``, ``overlap`` and ``margin`` are in 0..1 (sent in 1/65535 steps).
    """

    grids: bytes
    a: tuple[Member, ...]
    b: tuple[Member, ...]
    transform: Pose2
    accepted: bool
    acceptance: float
    overlap: float
    margin: float

    @property
    def pair(self) -> tuple[tuple[str, ...], tuple[str, ...]]:
        """The robot ids of both sides."""
        return tuple(m.robot for m in self.a), tuple(m.robot for m in self.b)


def _unit(v: float) -> int:
    return round(min(1.0, max(0.0, v)) * _SCALE) if math.isfinite(v) else 0


def _pack_side(side: tuple[Member, ...]) -> bytes:
    out = [encode_uvarint(len(side), MAX_MEMBERS)]
    for m in side:
        raw = m.robot.encode("ascii")
        out += [bytes([len(raw)]), raw, encode_uvarint(m.epoch, U64),
                encode_uvarint(m.version, U32)]
    return b"".join(out)


def pack_alignment(body: SharedAlignment) -> bytes:
    """The body's bytes.

    Raises:
        ValueError: A field is out of range or the sides are not valid (checked as the
            decoder checks them).
    """
    if len(body.grids) != GRIDS_BYTES:
        raise ValueError(f"grids hash is {len(body.grids)} bytes, not {GRIDS_BYTES}")
    try:
        _check_sides(body.a, body.b)
    except WireError as exc:
        raise ValueError(str(exc)) from None
    return b"".join((
        bytes([BODY_VERSION, _ACCEPTED if body.accepted else 0]), body.grids,
        _pack_side(body.a), _pack_side(body.b), pack_compact_pose(body.transform),
        b"".join(_unit(v).to_bytes(2, "big")
                 for v in (body.acceptance, body.overlap, body.margin)),
    ))


class _Cursor:
    def __init__(self, data: bytes, pos: int, end: int) -> None:
        self.data, self.pos, self.end = data, pos, end

    def take(self, n: int, what: str) -> bytes:
        if self.pos + n > self.end:
            raise WireError(f"message truncated while reading {what}", "truncated")
        out = self.data[self.pos:self.pos + n]
        self.pos += n
        return out

    def uv(self, what: str, limit: int) -> int:
        try:
            n, self.pos = decode_uvarint(self.data, self.pos, self.end)
        except VarintError as exc:
            if exc.truncated:
                raise WireError(f"message truncated while reading {what}",
                                "truncated") from None
            raise WireError(f"{what}: overlong varint", "bad_field") from None
        if n > limit:
            raise WireError(f"{what} = {n} exceeds {limit}", "bad_field")
        return n


def _read_side(c: _Cursor, what: str) -> tuple[Member, ...]:
    n = c.uv(f"{what} size", MAX_MEMBERS)
    out = []
    for _ in range(n):
        size = c.take(1, f"{what} robot id")[0]
        raw = c.take(size, f"{what} robot id")
        try:
            robot = raw.decode("ascii")
        except UnicodeDecodeError:
            raise WireError(f"{what} robot id is not ASCII", "bad_field") from None
        out.append(Member(robot, c.uv(f"{what} epoch", U64), c.uv(f"{what} version", U32)))
    return tuple(out)


def _check_sides(a: tuple[Member, ...], b: tuple[Member, ...]) -> None:
    for side, what in ((a, "side A"), (b, "side B")):
        if not side:
            raise WireError(f"{what} of a shared alignment is empty", "bad_field")
        ids = [m.robot for m in side]
        if any(not _ID_RE.fullmatch(r) for r in ids):
            raise WireError(f"{what} has an invalid robot id", "bad_field")
        if any(x >= y for x, y in pairwise(ids)):
            raise WireError(f"{what} robot ids are not strictly increasing", "bad_field")
    if {m.robot for m in a} & {m.robot for m in b}:
        raise WireError("a robot on both sides of a shared alignment", "bad_field")


def read_alignment(data: bytes, pos: int, end: int) -> SharedAlignment:
    """Decode the body at ``data[pos:end]`` (all of it).

    Raises:
        WireError: ``bad_version`` (another body version), ``truncated``, ``bad_field``.
    """
    c = _Cursor(data, pos, end)
    version, flags = c.take(2, "alignment header")
    if version != BODY_VERSION:
        raise WireError(f"shared alignment body version {version}", "bad_version")
    if flags & ~_ACCEPTED:
        raise WireError(f"unknown shared alignment flags {flags:#04x}", "bad_field")
    grids = c.take(GRIDS_BYTES, "grids hash")
    a, b = _read_side(c, "side A"), _read_side(c, "side B")
    _check_sides(a, b)
    transform, c.pos = read_compact_pose(data, c.pos, end)
    raw = c.take(6, "alignment scores")
    scores = [int.from_bytes(raw[i:i + 2], "big") / _SCALE for i in (0, 2, 4)]
    if c.pos != end:
        raise WireError(f"{end - c.pos} stray bytes after the shared alignment", "bad_field")
    return SharedAlignment(grids, a, b, transform, bool(flags & _ACCEPTED), *scores)
