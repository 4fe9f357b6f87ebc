"""The signed binary message format of mrgs (format version 2).

Every message is ``header || body || tag``; fixed-size numbers are big-endian,
``uv`` is an unsigned LEB128 varint and ``sv`` a zigzag-coded signed one::

    magic      2   b"MR"
    version    u8  format version (2; format 1 began b"MRGS" 0x01, see below)
    kind       u8  :class:`Kind`
    flags      u8  bit 0 reply, bit 1 body carries a pose, bit 2 delta keeps the
                   base's GridInfo (omitted); other bits 0
    id_len     u8  1..64
    robot_id   id_len bytes, UTF-8, charset [A-Za-z0-9._:-]
    epoch      uv  (< 2**64) changes when the robot restarts
    seq        uv  (< 2**64) per (robot, epoch), grows with every message
    map_ver    uv  (< 2**32) map version the message brings / describes (per epoch)
    body_len   uv  (< 2**32)
    stamp      f64 seconds, finite
    body       body_len bytes, by kind (below)
    tag        16  HMAC-SHA256(team key, header || body), first 128 bits (RFC 2104 §5)

Bodies: ``GridInfo`` is ``width uv, height uv, resolution f64, origin x, y,
theta f64, row0 sv, col0 sv, tile uv, anchor uv`` (the version whose keyframe
started the lattice); a codec name is ``u8 length +
ASCII``; a pose is three f32 (x, y, theta).

* keyframe: ``GridInfo, map_hash[8], codec, [pose], payload`` (codec of the cells)
* delta: ``base uv, mode u8 (0 XOR with base, 1 absolute), GridInfo (or, with
  flag bit 2, n_tiles uv and tile uv), map_hash[8], codec, n_changed uv, [pose],
  packbits(changed-tile mask), payload`` (codec of the changed tiles stacked as a
  ``(n_changed * T) x T`` grid, in tile order)
* pose: ``x sv, y sv`` (millimetres), ``theta u16`` (2π/65536 rad steps): 5..12 bytes
  instead of 12, well inside the 5 cm / 2° deadband poses are sent with
* digest: ``GridInfo, map_hash[8], hash_bytes u8, hashes`` (one per tile; a *summary*
  digest has ``hash_bytes`` 0 and no tile hashes)
* request: ``target id (u8 length + bytes), target_epoch uv, mode u8 (0 keyframe,
  1 everything since ``have``, 2 listed tiles), have uv, have_hash[8],
  digest_version uv, n uv, n x (i sv, j sv)`` (lattice tile indices)
* status: opaque bytes (a signed JSON status document, say)
* alignment: a global alignment the sender computed (:mod:`mrgs.wire.alignment`)

Format 1 (magic ``MRGS``, 32-byte tag, f32 poses) is not decoded: its messages are
``bad_version`` rejections, as is any version other than :data:`FORMAT_VERSION`.
The fixed cost of a message is ``14 + len(robot_id)`` bytes of header at least
(varints grow with their values; the epoch, microseconds since 1970, takes 8) plus the
16-byte tag: :func:`frame_overhead` measures it per message.

Decoding validates everything and raises :class:`~mrgs.errors.WireError` with a
short ``reason``: ``truncated``, ``trailing``, ``bad_magic``, ``bad_version``,
``bad_kind``, ``oversized``, ``bad_signature``, ``bad_field`` or ``codec``.
"""

from __future__ import annotations

import hashlib
import hmac
import math
import re
import struct
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from enum import IntEnum
from typing import NamedTuple

import numpy as np
import numpy.typing as npt
import xxhash

from mrgs.codec import get_codec
from mrgs.codec.base import Codec
from mrgs.codec.varint import (
    U32,
    U64,
    VarintError,
    decode_uvarint,
    encode_svarint,
    encode_uvarint,
    unzigzag,
)
from mrgs.errors import CodecError, ConfigError, WireError
from mrgs.geometry import Pose2
from mrgs.grid import CellArray
from mrgs.lattice import Placement
from mrgs.wire.alignment import SharedAlignment, pack_alignment, read_alignment
from mrgs.wire.compact import pack_compact_pose, read_compact_pose

__all__ = [
    "FORMAT_VERSION",
    "MAGIC",
    "TAG_BYTES",
    "Delta",
    "Digest",
    "GridInfo",
    "Keyframe",
    "Kind",
    "Limits",
    "Message",
    "PoseUpdate",
    "Request",
    "RequestMode",
    "SharedAlignment",
    "StatusBody",
    "Verified",
    "decode_message",
    "decode_verified",
    "encode_message",
    "frame_overhead",
    "map_hash",
    "pack_compact_pose",
    "peek_kind",
    "verify_message",
]

MAGIC = b"MR"
FORMAT_VERSION = 2
#: Bytes of the HMAC-SHA256 tag kept (RFC 2104 §5: the leftmost t >= 80 bits, t >= L/2).
TAG_BYTES = 16
_V1_MAGIC = b"MRGS"
HASH_BYTES = 8
MAX_ID_BYTES = 64
FLAG_REPLY = 0x01
FLAG_POSE = 0x02
FLAG_SAME_GRID = 0x04

_HEAD = struct.Struct(">2sBBBB")
_STAMP = struct.Struct(">d")
_ORIGIN = struct.Struct(">dddd")
_POSE = struct.Struct(">fff")
_U32 = U32
_U64 = U64


_uv = encode_uvarint
_sv = encode_svarint

_ID_RE = re.compile(r"[A-Za-z0-9._:\-]{1,64}")


class Kind(IntEnum):
    """Message kinds."""

    KEYFRAME = 1
    DELTA = 2
    POSE = 3
    DIGEST = 4
    REQUEST = 5
    STATUS = 6
    ALIGNMENT = 7


class RequestMode(IntEnum):
    """What a request asks for."""

    KEYFRAME = 0
    SINCE = 1
    TILES = 2


class DeltaMode(IntEnum):
    """How a delta's tiles are coded."""

    XOR = 0
    ABSOLUTE = 1


@dataclass(frozen=True)
class Limits:
    """Bounds every decoded message must respect.

    Attributes:
        max_message: Largest message in bytes.
        max_side: Largest grid width or height in cells.
        max_cells: Largest ``width * height``.
        min_tile: Smallest tile edge.
        max_tile: Largest tile edge.
        max_request_tiles: Most tiles one request may list.
    """

    max_message: int = 16 << 20
    max_side: int = 65535
    max_cells: int = 1 << 26
    min_tile: int = 4
    max_tile: int = 1024
    max_request_tiles: int = 1 << 16


DEFAULT_LIMITS = Limits()


@dataclass(frozen=True)
class GridInfo:
    """A map's metadata and its place in the epoch lattice."""

    width: int
    height: int
    resolution: float
    origin: Pose2
    row0: int
    col0: int
    tile: int
    anchor: int

    @property
    def placement(self) -> Placement:
        """The lattice placement of the map."""
        return Placement(self.row0, self.col0, self.height, self.width, self.tile)


@dataclass(eq=False)
class Keyframe:
    """A whole map."""

    info: GridInfo
    map_hash: bytes
    codec: str
    payload: bytes
    cells: CellArray
    pose: Pose2 | None = None


@dataclass(eq=False)
class Delta:
    """The tiles that changed since ``base`` (XOR with the base's, or absolute).

    ``info`` is ``None`` when the map keeps the base's metadata (it is then not
    sent); ``mask`` has one entry per tile of the new map.
    """

    base: int
    mode: DeltaMode
    info: GridInfo | None
    map_hash: bytes
    codec: str
    payload: bytes
    mask: npt.NDArray[np.bool_]
    tiles: CellArray
    pose: Pose2 | None = None


@dataclass(frozen=True)
class PoseUpdate:
    """The robot's pose (map to base_link) at the header's stamp."""

    pose: Pose2


@dataclass(eq=False)
class Digest:
    """What a robot holds: map version (header), whole-map hash and per-tile hashes."""

    info: GridInfo
    map_hash: bytes
    hash_bytes: int
    hashes: npt.NDArray[np.uint64]


@dataclass(eq=False)
class Request:
    """A request to ``target`` for a keyframe, the changes since ``have``, or tiles."""

    target: str
    target_epoch: int
    mode: RequestMode
    have: int
    have_hash: bytes
    digest_version: int = 0
    tiles: npt.NDArray[np.int32] = field(
        default_factory=lambda: np.zeros((0, 2), np.int32))


@dataclass(frozen=True)
class StatusBody:
    """Opaque signed content (the node's JSON status, for instance)."""

    payload: bytes


Body = Keyframe | Delta | PoseUpdate | Digest | Request | StatusBody | SharedAlignment

_KIND_OF: dict[type, Kind] = {
    Keyframe: Kind.KEYFRAME, Delta: Kind.DELTA, PoseUpdate: Kind.POSE,
    Digest: Kind.DIGEST, Request: Kind.REQUEST, StatusBody: Kind.STATUS,
    SharedAlignment: Kind.ALIGNMENT,
}


@dataclass(eq=False)
class Message:
    """A decoded (or to-be-encoded) message."""

    robot_id: str
    epoch: int
    seq: int
    version: int
    stamp: float
    body: Body
    reply: bool = False

    @property
    def kind(self) -> Kind:
        """The kind of the body."""
        return _KIND_OF[type(self.body)]


def map_hash(info: GridInfo, cells: CellArray) -> bytes:
    """8-byte XXH3-64 digest of a map's metadata and cells (bit-for-bit identity).

    An integrity check of the rebuilt map, not a signature (the HMAC authenticates):
    XXH3 runs ~20x faster than SHA-256, and this hash is taken on every map sent and
    rebuilt.
    """
    h = xxhash.xxh3_64(_pack_info(info))
    h.update(np.ascontiguousarray(cells, dtype=np.int8).data)
    return h.digest()


def check_robot_id(robot_id: str, what: str = "robot id") -> bytes:
    """UTF-8 bytes of a valid robot id.

    Raises:
        WireError: Empty, longer than 64 bytes, or outside ``[A-Za-z0-9._:-]``
            (reason ``bad_field``).
    """
    if not isinstance(robot_id, str) or not _ID_RE.fullmatch(robot_id):
        raise WireError(f"{what} {robot_id!r} must be 1..64 characters of [A-Za-z0-9._:-]",
                        "bad_field")
    return robot_id.encode("ascii")


def check_key(key: bytes) -> bytes:
    """The team key, at least 16 bytes.

    Raises:
        ConfigError: The key is not bytes or shorter than 16 bytes.
    """
    if not isinstance(key, bytes | bytearray) or len(key) < 16:
        raise ConfigError("the team key must be at least 16 bytes")
    return bytes(key)


# ---------------------------------------------------------------------------- encoding

def _pack_info(info: GridInfo) -> bytes:
    o = info.origin
    return b"".join((_uv(info.width, 0xFFFF), _uv(info.height, 0xFFFF),
                     _ORIGIN.pack(info.resolution, o.x, o.y, o.theta), _sv(info.row0),
                     _sv(info.col0), _uv(info.tile, 0xFFFF), _uv(info.anchor, _U32)))


def _pack_name(name: str) -> bytes:
    raw = name.encode("ascii")
    return bytes([len(raw)]) + raw


def _pack_pose(pose: Pose2 | None) -> bytes:
    return b"" if pose is None else _POSE.pack(*pose)


def _hash(value: bytes, what: str) -> bytes:
    if len(value) != HASH_BYTES:
        raise ValueError(f"{what} is {len(value)} bytes, not {HASH_BYTES}")
    return value


def _pack_body(body: Body) -> bytes:
    if isinstance(body, Keyframe):
        return b"".join((_pack_info(body.info), _hash(body.map_hash, "map hash"),
                         _pack_name(body.codec), _pack_pose(body.pose), body.payload))
    if isinstance(body, Delta):
        grid = (_pack_info(body.info) if body.info is not None
                else _uv(int(body.mask.shape[0]), _U32) + _uv(int(body.tiles.shape[-1]), 0xFFFF))
        return b"".join((_uv(body.base, _U32), bytes([int(body.mode)]), grid,
                         _hash(body.map_hash, "map hash"),
                         _pack_name(body.codec), _uv(int(body.tiles.shape[0]), _U32),
                         _pack_pose(body.pose),
                         np.packbits(body.mask).tobytes(), body.payload))
    if isinstance(body, PoseUpdate):
        return pack_compact_pose(body.pose)
    if isinstance(body, StatusBody):
        return bytes(body.payload)
    if isinstance(body, SharedAlignment):
        return pack_alignment(body)
    if isinstance(body, Digest):
        nb = body.hash_bytes
        be = body.hashes.astype(">u8").view(np.uint8).reshape(-1, 8)[:, 8 - nb:]
        return b"".join((_pack_info(body.info), _hash(body.map_hash, "map hash"), bytes([nb]),
                         be.tobytes()))
    tiles = b"".join(_sv(int(v)) for v in np.asarray(body.tiles).ravel())
    return b"".join((_pack_name(body.target), _uv(body.target_epoch), bytes([int(body.mode)]),
                     _uv(body.have, _U32), _hash(body.have_hash, "request hash"),
                     _uv(body.digest_version, _U32),
                     _uv(int(np.asarray(body.tiles).shape[0]), _U32), tiles))


def _tag(key: bytes, signed: bytes) -> bytes:
    """The leftmost :data:`TAG_BYTES` of HMAC-SHA256 (RFC 2104 §5 truncation)."""
    return hmac.new(key, signed, hashlib.sha256).digest()[:TAG_BYTES]


def encode_message(msg: Message, key: bytes) -> bytes:
    """Serialise and sign a message.

    Raises:
        WireError: A field is out of range (reason ``bad_field``).
    """
    rid = check_robot_id(msg.robot_id)
    flags = FLAG_REPLY if msg.reply else 0
    if isinstance(msg.body, Keyframe | Delta) and msg.body.pose is not None:
        flags |= FLAG_POSE
    if isinstance(msg.body, Delta) and msg.body.info is None:
        flags |= FLAG_SAME_GRID
    try:
        body = _pack_body(msg.body)
        head = b"".join((_HEAD.pack(MAGIC, FORMAT_VERSION, int(msg.kind), flags, len(rid)),
                         rid, _uv(msg.epoch), _uv(msg.seq), _uv(msg.version, _U32),
                         _uv(len(body), _U32), _STAMP.pack(msg.stamp)))
    except (struct.error, UnicodeEncodeError, ValueError, OverflowError) as e:
        raise WireError(f"message header field out of range: {e}", "bad_field") from e
    signed = head + body
    return signed + _tag(key, signed)


def compress(raw: bytes, width: int, codecs: Sequence[str]) -> tuple[str, bytes]:
    """Encode ``raw`` with each of ``codecs`` and keep the smallest payload.

    Returns:
        ``(codec name, payload)``.
    """
    best: tuple[str, bytes] | None = None
    for name in codecs:
        payload = get_codec(name).encode(raw, width)
        if best is None or len(payload) < len(best[1]):
            best = (name, payload)
    if best is None:
        raise ConfigError("no codec to choose from")
    return best


# ---------------------------------------------------------------------------- decoding

class _Reader:
    """Bounded cursor over a body; running past the end is ``truncated``."""

    def __init__(self, data: bytes, start: int, end: int) -> None:
        self.data, self.pos, self.end = data, start, end

    def take(self, n: int, what: str) -> bytes:
        if n < 0 or self.pos + n > self.end:
            raise WireError(f"message truncated while reading {what}", "truncated")
        out = self.data[self.pos:self.pos + n]
        self.pos += n
        return out

    def unpack(self, s: struct.Struct, what: str) -> tuple[object, ...]:
        return s.unpack(self.take(s.size, what))

    def uv(self, what: str, limit: int = _U64) -> int:
        try:
            n, self.pos = decode_uvarint(self.data, self.pos, self.end)
        except VarintError as exc:
            if exc.truncated:
                raise WireError(f"message truncated while reading {what}", "truncated") from None
            raise _bad(f"{what}: overlong varint") from None
        if n > limit:
            raise _bad(f"{what} = {n} exceeds {limit}")
        return n

    def sv(self, what: str) -> int:
        return unzigzag(self.uv(what, _U32))

    def rest(self) -> bytes:
        out = self.data[self.pos:self.end]
        self.pos = self.end
        return out

    def done(self, what: str) -> None:
        if self.pos != self.end:
            raise WireError(f"{self.end - self.pos} stray bytes after the {what}", "bad_field")


def _bad(msg: str) -> WireError:
    return WireError(msg, "bad_field")


def _finite(v: float, what: str) -> float:
    if not math.isfinite(v):
        raise _bad(f"{what} is not finite: {v!r}")
    return v


def _read_info(r: _Reader, lim: Limits) -> GridInfo:
    w, h = r.uv("grid width", 0xFFFF), r.uv("grid height", 0xFFFF)
    res, x, y, th = r.unpack(_ORIGIN, "grid origin")
    row0, col0 = r.sv("lattice row"), r.sv("lattice column")
    tile, anchor = r.uv("tile size", 0xFFFF), r.uv("lattice anchor", _U32)
    assert isinstance(res, float) and isinstance(x, float)
    assert isinstance(y, float) and isinstance(th, float)
    if w > lim.max_side or h > lim.max_side or w * h > lim.max_cells:
        raise WireError(f"grid {w}x{h} exceeds the limits", "oversized")
    if not math.isfinite(res) or res <= 0.0:
        raise _bad(f"grid resolution {res!r} is not finite and positive")
    origin = Pose2(_finite(x, "origin x"), _finite(y, "origin y"), _finite(th, "origin theta"))
    if not lim.min_tile <= tile <= lim.max_tile:
        raise _bad(f"tile size {tile} outside {lim.min_tile}..{lim.max_tile}")
    if max(abs(row0), abs(col0)) > 1 << 30:
        raise _bad(f"lattice offset ({row0}, {col0}) out of range")
    info = GridInfo(w, h, res, origin, row0, col0, tile, anchor)
    if info.placement.n_tiles * tile * tile > 4 * lim.max_cells + (1 << 20):
        raise WireError("tile cover of the grid exceeds the limits", "oversized")
    return info


def _read_name(r: _Reader, what: str) -> str:
    n = r.take(1, what)[0]
    raw = r.take(n, what)
    try:
        return raw.decode("ascii")
    except UnicodeDecodeError as e:
        raise _bad(f"{what} is not ASCII") from e


def _read_pose(r: _Reader) -> Pose2:
    x, y, th = r.unpack(_POSE, "pose")
    assert isinstance(x, float) and isinstance(y, float) and isinstance(th, float)
    return Pose2(_finite(x, "pose x"), _finite(y, "pose y"), _finite(th, "pose theta"))


def _read_compact_pose(r: _Reader) -> Pose2:
    pose, r.pos = read_compact_pose(r.data, r.pos, r.end)
    return pose


def _codec(name: str) -> Codec:
    try:
        return get_codec(name)
    except CodecError as e:
        raise WireError(f"unknown codec {name!r}", "codec") from e


def _decompress(name: str, payload: bytes, width: int, size: int) -> bytes:
    try:
        return _codec(name).decode(payload, width, size)
    except CodecError as e:
        raise WireError(f"{name} payload does not decode: {e}", "codec") from e
    except (ValueError, MemoryError, OverflowError) as e:
        raise WireError(f"{name} payload does not decode: {e}", "codec") from e


def _read_keyframe(r: _Reader, has_pose: bool, lim: Limits) -> Keyframe:
    info = _read_info(r, lim)
    mh = r.take(HASH_BYTES, "map hash")
    codec = _read_name(r, "codec name")
    pose = _read_pose(r) if has_pose else None
    payload = r.rest()
    raw = _decompress(codec, payload, info.width, info.width * info.height)
    cells = np.frombuffer(raw, np.int8).reshape(info.height, info.width)
    _check_cells(cells)
    return Keyframe(info, mh, codec, payload, cells, pose)


def _check_cells(cells: CellArray) -> None:
    if cells.size and (int(cells.min()) < -1 or int(cells.max()) > 100):
        raise _bad("map cells outside -1..100")


def _read_delta(r: _Reader, has_pose: bool, same_grid: bool, lim: Limits) -> Delta:
    base = r.uv("delta base", _U32)
    mode = r.take(1, "delta mode")[0]
    if mode not in (0, 1):
        raise _bad(f"delta mode {mode} unknown")
    info: GridInfo | None = None
    if same_grid:
        n, t = r.uv("tile count", _U32), r.uv("tile size", 0xFFFF)
        if not lim.min_tile <= t <= lim.max_tile:
            raise _bad(f"tile size {t} outside {lim.min_tile}..{lim.max_tile}")
        if n * t * t > 4 * lim.max_cells + (1 << 20):
            raise WireError(f"delta over {n} tiles exceeds the limits", "oversized")
    else:
        info = _read_info(r, lim)
        n, t = info.placement.n_tiles, info.tile
    mh = r.take(HASH_BYTES, "map hash")
    codec = _read_name(r, "codec name")
    k = r.uv("changed tile count", _U32)
    if k > n:
        raise _bad(f"{k} changed tiles of only {n}")
    pose = _read_pose(r) if has_pose else None
    bits = np.unpackbits(np.frombuffer(r.take((n + 7) // 8, "tile mask"), np.uint8))
    if bits[n:].any():
        raise _bad("delta tile mask has bits past the last tile")
    mask = bits[:n].astype(bool)
    if int(mask.sum()) != k:
        raise _bad(f"delta tile mask has {int(mask.sum())} bits set, header says {k}")
    payload = r.rest()
    if k * t * t > lim.max_cells:
        raise WireError(f"{k} tiles of {t}x{t} exceed the limits", "oversized")
    raw = _decompress(codec, payload, t, k * t * t)
    tiles = np.frombuffer(raw, np.int8).reshape(k, t, t)
    if mode == DeltaMode.ABSOLUTE:
        _check_cells(tiles)
    return Delta(base, DeltaMode(mode), info, mh, codec, payload, mask, tiles, pose)


def _read_digest(r: _Reader, lim: Limits) -> Digest:
    info = _read_info(r, lim)
    mh = r.take(HASH_BYTES, "map hash")
    nb = r.take(1, "hash size")[0]
    if not 0 <= nb <= 8:
        raise _bad(f"tile hash size {nb} outside 0..8")
    n = info.placement.n_tiles if nb else 0
    raw = np.frombuffer(r.take(n * nb, "tile hashes"), np.uint8).reshape(n, nb)
    full = np.zeros((n, 8), np.uint8)
    full[:, 8 - nb:] = raw
    hashes = full.view(">u8").reshape(n).astype(np.uint64)
    r.done("digest")
    return Digest(info, mh, nb, hashes)


def _read_request(r: _Reader, lim: Limits) -> Request:
    target = _read_name(r, "request target")
    check_robot_id(target, "request target")
    epoch = r.uv("request epoch")
    mode = r.take(1, "request mode")[0]
    if mode not in (0, 1, 2):
        raise _bad(f"request mode {mode} unknown")
    have = r.uv("request version", _U32)
    hh = r.take(HASH_BYTES, "request hash")
    dv, n = r.uv("digest version", _U32), r.uv("request tile count", _U32)
    if n > lim.max_request_tiles:
        raise WireError(f"request lists {n} tiles", "oversized")
    tiles = np.array([r.sv("request tile") for _ in range(2 * n)], np.int32).reshape(n, 2)
    r.done("request")
    return Request(target, epoch, RequestMode(mode), have, hh, dv, tiles)


class Verified(NamedTuple):
    """A message whose signature checked out; its body is not read yet.

    Only :func:`verify_message` makes these: the sender's id, epoch and sequence number
    can be trusted to come from a holder of the team key.
    """

    robot_id: str
    epoch: int
    seq: int
    version: int
    stamp: float
    kind: Kind
    flags: int
    data: bytes
    body_at: int
    body_end: int


def verify_message(data: bytes, key: bytes, limits: Limits = DEFAULT_LIMITS) -> Verified:
    """Check one message's header and signature (in constant time); the body is not read.

    Cheap enough for a transport callback: a HMAC over the bytes, no decompression.

    Raises:
        WireError: Malformed header, oversized, unsigned or forged (``reason`` says).
    """
    if not isinstance(data, bytes):
        data = bytes(data)
    if data[:4] == _V1_MAGIC:
        raise WireError("format version 1 message (MRGS header); this is format "
                        f"{FORMAT_VERSION}", "bad_version")
    if data[:2] != MAGIC[:len(data[:2])]:
        raise WireError("not an mrgs message (bad magic)", "bad_magic")
    if len(data) > limits.max_message:
        raise WireError(f"message of {len(data)} bytes exceeds {limits.max_message}", "oversized")
    if len(data) < _HEAD.size:
        raise WireError(f"message of {len(data)} bytes is shorter than a header", "truncated")
    _, version, kind, flags, id_len = _HEAD.unpack_from(data)
    if version != FORMAT_VERSION:
        raise WireError(f"unknown format version {version}", "bad_version")
    if kind not in Kind.__members__.values():
        raise WireError(f"unknown message kind {kind}", "bad_kind")
    if not 1 <= id_len <= MAX_ID_BYTES:
        raise _bad(f"robot id length {id_len} outside 1..{MAX_ID_BYTES}")
    fixed_at = _HEAD.size + id_len
    if len(data) < fixed_at + 4 + _STAMP.size + TAG_BYTES:
        raise WireError("message truncated inside its header", "truncated")
    h = _Reader(data, fixed_at, len(data) - TAG_BYTES)
    epoch, seq = h.uv("epoch"), h.uv("sequence number")
    map_ver, body_len = h.uv("map version", _U32), h.uv("body length", _U32)
    (stamp,) = h.unpack(_STAMP, "stamp")
    assert isinstance(stamp, float)
    body_at = h.pos
    end = body_at + body_len
    if end + TAG_BYTES > len(data):
        raise WireError(f"message truncated: body of {body_len} bytes announced", "truncated")
    if end + TAG_BYTES < len(data):
        raise WireError(f"{len(data) - end - TAG_BYTES} trailing bytes after the tag", "trailing")
    if not hmac.compare_digest(_tag(key, data[:end]), data[end:end + TAG_BYTES]):
        raise WireError("signature does not match the team key", "bad_signature")
    try:
        robot_id = data[_HEAD.size:fixed_at].decode("ascii")
    except UnicodeDecodeError as e:
        raise _bad("robot id is not ASCII") from e
    check_robot_id(robot_id)
    if flags & ~(FLAG_REPLY | FLAG_POSE | FLAG_SAME_GRID):
        raise _bad(f"unknown flag bits {flags:#04x}")
    _finite(stamp, "stamp")
    return Verified(robot_id, epoch, seq, map_ver, stamp, Kind(kind), flags, data, body_at, end)


def decode_verified(v: Verified, limits: Limits = DEFAULT_LIMITS) -> Message:
    """Read and validate the body of a :func:`verify_message` result.

    Raises:
        WireError: The body is malformed or oversized (``reason`` says).
    """
    kind, flags = v.kind, v.flags
    has_pose = bool(flags & FLAG_POSE)
    same_grid = bool(flags & FLAG_SAME_GRID)
    if same_grid and kind != Kind.DELTA:
        raise _bad("same-grid flag on a message kind other than delta")
    if has_pose and kind not in (Kind.KEYFRAME, Kind.DELTA):
        raise _bad("pose flag on a message kind without a pose")
    r = _Reader(v.data, v.body_at, v.body_end)
    reader: dict[int, Callable[[], Body]] = {
        Kind.KEYFRAME: lambda: _read_keyframe(r, has_pose, limits),
        Kind.DELTA: lambda: _read_delta(r, has_pose, same_grid, limits),
        Kind.POSE: lambda: PoseUpdate(_read_compact_pose(r)),
        Kind.DIGEST: lambda: _read_digest(r, limits),
        Kind.REQUEST: lambda: _read_request(r, limits),
        Kind.STATUS: lambda: StatusBody(r.rest()),
        Kind.ALIGNMENT: lambda: read_alignment(v.data, v.body_at, v.body_end),
    }
    body = reader[kind]()
    if kind == Kind.POSE:
        r.done("pose")
    return Message(v.robot_id, v.epoch, v.seq, v.version, v.stamp, body,
                   bool(flags & FLAG_REPLY))


def decode_message(data: bytes, key: bytes, limits: Limits = DEFAULT_LIMITS) -> Message:
    """Parse, verify and validate one message.

    The signature is checked (in constant time) before any body field is read.

    Raises:
        WireError: The message is malformed, oversized, unsigned or forged; its
            ``reason`` names the problem.
    """
    return decode_verified(verify_message(data, key, limits), limits)


def peek_kind(data: bytes) -> tuple[int, bool]:
    """``(kind, reply flag)`` read from an encoded message's header, unverified.

    For accounting and routing of bytes this robot sealed itself; ``(-1, False)`` when
    ``data`` is not a format :data:`FORMAT_VERSION` message.
    """
    if len(data) < _HEAD.size or data[:2] != MAGIC or data[2] != FORMAT_VERSION:
        return -1, False
    return data[3], bool(data[4] & FLAG_REPLY)


def frame_overhead(data: bytes) -> int:
    """Bytes of ``data`` that are header and tag rather than body (0 if not a message)."""
    if peek_kind(data)[0] < 0:
        return 0
    h = _Reader(data, _HEAD.size + data[5], len(data))
    try:
        for what in ("epoch", "sequence number", "map version"):
            h.uv(what)
        body_len = h.uv("body length")
    except WireError:
        return 0
    return max(0, len(data) - body_len)
