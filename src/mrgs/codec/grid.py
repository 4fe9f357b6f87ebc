"""The ``mrgs-*`` codecs: lossless codecs designed for occupancy grids.

Occupancy grids use few values (GMapping, Karto and Hector maps only -1, 0 and
100; their PGM exports only 0, 205 and 254) and are made of large uniform
areas bounded by thin walls. Both codecs first find the grid's alphabet and
then pick a coding, which the payload's header names:

``mrgs-pack`` (fast)
    Every cell becomes a 2-bit symbol index; each ``2×2`` quad of cells is
    one byte and the four quads of a ``4×4`` tile follow each other, so
    vertical neighbours sit a byte or two apart instead of a row apart. The
    tiles are compressed with Zstandard level 1. A quarter of the data reaches
    the LZ stage, in a layout where its matches are long: faster than LZ4
    on the raw grid and stronger than LZMA at its slowest. Grids of 5 to 16
    values are packed 4 bits a cell, row by row.
``mrgs-cm`` (strong)
    A context-modelling binary range coder (:mod:`mrgs.codec._cm_kernel`) over
    the causal 6-neighbourhood W, WW, NW, N, NE, NN, with uniform ``8×8``
    blocks coded by one flag. This is the model of the entropy bound that
    ``mrgs bench compression`` prints, so it reaches that bound.

``mrgs-cm`` codes grids of 2 to 4 values; with 5 to 16 it uses the 4-bit
pack. Grids of more than 16 values, such as Cartographer-style probability
maps, take the generic coding of both: each row minus the row above (mod 256),
compressed with Zstandard. Empty and constant grids have codings of their own.

Payload layout (all integers little-endian)::

    tag        u8      version << 4 | coding
    size       varint  number of cells
    width      varint  row length
    body       ...     coding-specific (see the _decode_* functions)
    crc32      u32     zlib.crc32 of everything before it

The CRC makes a corrupt payload fail loudly instead of decoding to a wrong
grid; ``size`` and ``width`` must equal the caller's.
"""

from __future__ import annotations

import struct
import zlib
from enum import IntEnum

import numpy as np
import numpy.typing as npt

from mrgs.codec._cm_kernel import cm_decode, cm_encode
from mrgs.codec._pack_kernel import (
    histogram,
    pack_rows,
    pack_tiles,
    presence,
    quad_pairs,
    unpack_rows,
    unpack_tiles,
)
from mrgs.codec.base import check_size, rows_of
from mrgs.codec.general import ZstdCodec
from mrgs.codec.varint import VarintError, decode_uvarint, encode_uvarint
from mrgs.errors import CodecError

__all__ = ["Coding", "GridCodec", "payload_coding"]

_VERSION = 1
_CRC = struct.Struct("<I")
_BLOCK = 8
_SAMPLE = 61
#: Up to this many cells the alphabet is taken exactly at once (a wrong guess costs a
#: second coding pass; the exact pass costs little on small grids).
_EXACT_BELOW = 1 << 17
_U8 = npt.NDArray[np.uint8]


class Coding(IntEnum):
    """How a ``mrgs-*`` payload body is coded (the low nibble of its tag)."""

    EMPTY = 0
    CONSTANT = 1
    PACK = 2
    CM = 3
    GENERIC = 4


class GridCodec:
    """A ``mrgs-*`` codec; ``strategy`` is ``"pack"`` or ``"cm"``.

    Args:
        name: Registry name.
        strategy: ``"pack"`` (fast) or ``"cm"`` (strong).
        zstd_level: Zstandard level of the pack and generic codings.
    """

    def __init__(self, name: str, strategy: str, zstd_level: int = 1) -> None:
        if strategy not in ("pack", "cm"):
            raise CodecError(f"{name}: unknown strategy {strategy!r} (pack or cm)")
        self.name = name
        self.strategy = strategy
        self.zstd_level = zstd_level
        self._zstd = ZstdCodec(f"{name} inner frame", zstd_level)

    def encode(self, raw: bytes | memoryview, width: int) -> bytes:
        """Compress row-major cells ``raw`` with rows of ``width`` (see :mod:`mrgs.codec.base`).

        The alphabet is first guessed from every 61st cell (ranked by frequency);
        the coding kernels check every cell against it and, if one falls
        outside, the exact alphabet is taken from a full pass.
        """
        cells = np.frombuffer(raw, np.uint8)
        h, w = rows_of(self.name, cells.size, width)
        head = encode_uvarint(cells.size) + encode_uvarint(width)
        if cells.size == 0:
            return self._finish(Coding.EMPTY, b"", head)
        counts = histogram(cells, _SAMPLE)
        if cells.size > _EXACT_BELOW:
            guess = np.argsort(-counts, kind="stable")[: int(np.count_nonzero(counts))]
            if guess.size <= 4:
                small = self._encode_small(cells, h, w, guess)
                if small is not None:
                    return self._finish(*small, head)
        seen = presence(cells)
        ranked = np.argsort(-(counts + seen), kind="stable")
        alphabet = ranked[: int(np.count_nonzero(seen))]
        if alphabet.size == 1:
            return self._finish(Coding.CONSTANT, bytes([int(alphabet[0])]), head)
        if alphabet.size <= 4:
            small = self._encode_small(cells, h, w, alphabet)
            if small is None:
                raise CodecError(f"{self.name}: internal error: alphabet check failed")
            return self._finish(*small, head)
        if alphabet.size <= 16:
            lut = np.zeros(256, np.uint8)
            lut[alphabet] = np.arange(alphabet.size, dtype=np.uint8)
            packed = pack_rows(cells, lut, h, w, 4)
            body = _alphabet_bytes(alphabet) + self._zstd.encode(packed.data, 0)
            return self._finish(Coding.PACK, body, head)
        return self._finish(Coding.GENERIC, self._zstd.encode(_delta(cells, h, w), 0), head)

    def _encode_small(self, cells: _U8, h: int, w: int,
                      alphabet: npt.NDArray[np.intp]) -> tuple[Coding, bytes] | None:
        """Code a grid of at most 4 values; ``None`` if a cell is not in ``alphabet``."""
        k = int(alphabet.size)
        if k == 1:
            if presence(cells).sum() != 1:
                return None
            return Coding.CONSTANT, bytes([int(alphabet[0])])
        lut = np.full(256, 0x80, np.uint8)
        lut[alphabet] = np.arange(k, dtype=np.uint8)
        if self.strategy == "cm":
            bad = (lut >> 7).astype(np.uint8)
            grid = np.full((h + 2, w + 4), alphabet[0], np.uint8)
            grid[2:, 2:-2] = cells.reshape(h, w)
            out, n = cm_encode(grid, lut & 3, bad, k, _BLOCK)
            if n < 0:
                return None
            if n <= out.size:
                return Coding.CM, _alphabet_bytes(alphabet) + bytes([_BLOCK]) + out[:n].tobytes()
        tiles = np.full((-(-h // 4) * 4, -(-w // 4) * 4), alphabet[0], np.uint8)
        tiles[:h, :w] = cells.reshape(h, w)
        packed, acc = pack_tiles(tiles, lut)
        if acc & 0x80:
            return None
        table = [int(v) for v in alphabet] + [int(alphabet[0])] * (4 - k)
        return Coding.PACK, bytes([k, *table]) + self._zstd.encode(packed.data, 0)

    def decode(self, payload: bytes | memoryview, width: int, size: int) -> bytes:
        """Decompress into exactly ``size`` bytes, or raise :class:`CodecError`."""
        check_size(self.name, size)
        data = bytes(payload)
        if len(data) < 7:
            raise CodecError(f"{self.name}: payload of {len(data)} bytes is too short")
        if _CRC.unpack_from(data, len(data) - 4)[0] != zlib.crc32(data[:-4]):
            raise CodecError(f"{self.name}: payload checksum mismatch (corrupt or truncated)")
        tag = data[0]
        if tag >> 4 != _VERSION:
            raise CodecError(f"{self.name}: unsupported payload version {tag >> 4}")
        stored, pos = _read_varint(self.name, data, 1)
        stored_w, pos = _read_varint(self.name, data, pos)
        if stored != size or stored_w != width:
            raise CodecError(
                f"{self.name}: payload holds {stored} cells in rows of {stored_w}, "
                f"expected {size} in rows of {width}"
            )
        h, w = rows_of(self.name, size, width)
        body = data[pos:-4]
        try:
            coding = Coding(tag & 0x0F)
        except ValueError:
            raise CodecError(f"{self.name}: unknown coding {tag & 0x0F}") from None
        out = _DECODERS[coding](self.name, body, h, w)
        if len(out) != size:
            raise CodecError(f"{self.name}: payload decodes to {len(out)} bytes, expected {size}")
        return out

    def _finish(self, coding: Coding, body: bytes, head: bytes) -> bytes:
        data = bytes([_VERSION << 4 | coding]) + head + body
        return data + _CRC.pack(zlib.crc32(data))


def payload_coding(payload: bytes | memoryview) -> Coding:
    """The :class:`Coding` a ``mrgs-*`` payload says it uses (no validation)."""
    if not len(payload):
        raise CodecError("empty mrgs payload")
    try:
        return Coding(payload[0] & 0x0F)
    except ValueError:
        raise CodecError(f"unknown mrgs coding {payload[0] & 0x0F}") from None


def _alphabet_bytes(alphabet: npt.NDArray[np.intp]) -> bytes:
    return bytes([alphabet.size]) + bytes(alphabet.astype(np.uint8))


def _read_varint(name: str, data: bytes, pos: int) -> tuple[int, int]:
    try:
        return decode_uvarint(data, pos)
    except VarintError:
        raise CodecError(f"{name}: malformed varint in payload header") from None


def _alphabet(name: str, body: bytes, kmax: int) -> tuple[int, _U8, int]:
    """``(k, alphabet padded to 16 entries, offset of the rest)`` of a body."""
    if not body:
        raise CodecError(f"{name}: payload body is empty")
    k = body[0]
    if not 2 <= k <= kmax or len(body) < 1 + k:
        raise CodecError(f"{name}: bad alphabet size {k} in payload")
    alpha = np.frombuffer(body, np.uint8, k, 1)
    if np.unique(alpha).size != k:
        raise CodecError(f"{name}: repeated values in payload alphabet")
    padded = np.full(16, alpha[0], np.uint8)
    padded[:k] = alpha
    return k, padded, 1 + k


def _zstd_exact(name: str, frame: bytes, size: int) -> bytes:
    try:
        return _INNER.decode(frame, 0, size)
    except CodecError as e:
        raise CodecError(f"{name}: {e}") from e


def _decode_empty(name: str, body: bytes, h: int, w: int) -> bytes:
    if body:
        raise CodecError(f"{name}: empty-grid payload carries {len(body)} body bytes")
    return b""


def _decode_constant(name: str, body: bytes, h: int, w: int) -> bytes:
    if len(body) != 1:
        raise CodecError(f"{name}: constant-grid payload needs 1 body byte, has {len(body)}")
    return body * (h * w)


def _decode_pack(name: str, body: bytes, h: int, w: int) -> bytes:
    if body and 2 <= body[0] <= 4:
        if len(body) < 5:
            raise CodecError(f"{name}: truncated symbol table in payload")
        th, tw = (h + 3) // 4, (w + 3) // 4
        packed = _zstd_exact(name, body[5:], th * tw * 4)
        table = np.frombuffer(body, np.uint8, 4, 1)
        full = unpack_tiles(np.frombuffer(packed, np.uint8), quad_pairs(table), th, tw)
        grid: bytes = full.view(np.uint8)[:h, :w].tobytes()
        return grid
    _, alpha, pos = _alphabet(name, body, 16)
    packed = _zstd_exact(name, body[pos:], h * ((w + 1) // 2))
    return bytes(unpack_rows(np.frombuffer(packed, np.uint8), alpha, h, w, 4).data)


def _decode_cm(name: str, body: bytes, h: int, w: int) -> bytes:
    k, alpha, pos = _alphabet(name, body, 4)
    if len(body) < pos + 1 or not 1 <= body[pos] <= 64:
        raise CodecError(f"{name}: bad block size in payload")
    bs = body[pos]
    code = np.frombuffer(body, np.uint8, offset=pos + 1)
    grid, consumed = cm_decode(code, alpha, h, w, k, bs)
    if consumed > code.size:
        raise CodecError(f"{name}: range-coded body is truncated")
    out: bytes = grid[2:, 2 : w + 2].tobytes()
    return out


def _decode_generic(name: str, body: bytes, h: int, w: int) -> bytes:
    delta = np.frombuffer(_zstd_exact(name, body, h * w), np.uint8).reshape(h, w)
    return np.cumsum(delta, axis=0, dtype=np.uint8).tobytes()


def _delta(cells: _U8, h: int, w: int) -> bytes:
    """Each row minus the row above, mod 256 (the first row as is)."""
    g = cells.reshape(h, w)
    d = g.copy()
    np.subtract(g[1:], g[:-1], out=d[1:])
    return d.tobytes()


_INNER = ZstdCodec("inner frame", 1)

_DECODERS = {
    Coding.EMPTY: _decode_empty,
    Coding.CONSTANT: _decode_constant,
    Coding.PACK: _decode_pack,
    Coding.CM: _decode_cm,
    Coding.GENERIC: _decode_generic,
}
