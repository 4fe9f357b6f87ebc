"""General-purpose byte codecs: the techniques of the seed's Table 3.1 plus modern ones.

All of them ignore ``width`` (they see the grid as a byte string). Every
``decode`` bounds its output to the expected ``size`` before it allocates or
produces more (see :mod:`mrgs.codec.base`).
"""

from __future__ import annotations

import lzma
import threading
import zlib
from typing import Any

import brotli
import lz4.block
import snappy
import zstandard

from mrgs.codec.base import check_decoded, check_size
from mrgs.codec.varint import VarintError, decode_uvarint
from mrgs.errors import CodecError

__all__ = [
    "BrotliCodec",
    "Lz4Codec",
    "LzmaCodec",
    "QuickLzCodec",
    "SnappyCodec",
    "ZlibCodec",
    "ZstdCodec",
]


class ZlibCodec:
    """DEFLATE in a zlib stream (RFC 1950) at a fixed level."""

    def __init__(self, name: str, level: int) -> None:
        self.name = name
        self.level = level

    def encode(self, raw: bytes | memoryview, width: int) -> bytes:
        """Compress with ``zlib.compress``."""
        return zlib.compress(raw, self.level)

    def decode(self, payload: bytes | memoryview, width: int, size: int) -> bytes:
        """Inflate at most ``size + 1`` bytes and require the stream to end exactly."""
        check_size(self.name, size)
        return _decode_stream(self.name, zlib.decompressobj(), zlib.error, payload, size)


class LzmaCodec:
    """LZMA in the classic ``.lzma`` container (13-byte header) at a fixed preset.

    The dictionary is the preset's, capped at the next power of two above the
    input (at least 4 KiB): a dictionary larger than the input cannot find
    more matches, so the payload is the same but a preset-9 encoder does not
    allocate 674 MiB for a 1 MB grid.
    """

    def __init__(self, name: str, preset: int) -> None:
        self.name = name
        self.preset = preset
        self._dict = _PRESET_DICT[preset]

    def encode(self, raw: bytes | memoryview, width: int) -> bytes:
        """Compress with ``lzma.compress(format=FORMAT_ALONE)``."""
        dict_size = max(4096, min(self._dict, 1 << max(0, len(raw) - 1).bit_length()))
        filters: list[dict[str, Any]] = [
            {"id": lzma.FILTER_LZMA1, "preset": self.preset, "dict_size": dict_size}
        ]
        return lzma.compress(raw, format=lzma.FORMAT_ALONE, filters=filters)

    def decode(self, payload: bytes | memoryview, width: int, size: int) -> bytes:
        """Decode at most ``size + 1`` bytes with a memory limit derived from ``size``."""
        check_size(self.name, size)
        d = lzma.LZMADecompressor(format=lzma.FORMAT_ALONE, memlimit=8 * size + (8 << 20))
        return _decode_stream(self.name, d, lzma.LZMAError, payload, size)


def _decode_stream(name: str, d: Any, errors: type[Exception], payload: bytes | memoryview,
                   size: int) -> bytes:
    """Run a zlib/lzma decompressor for at most ``size + 1`` bytes; the stream must end exactly."""
    try:
        out: bytes = d.decompress(payload, size + 1)
    except errors as e:
        raise CodecError(f"{name}: corrupt payload: {e}") from e
    if len(out) > size:
        raise CodecError(f"{name}: payload decodes to more than {size} bytes")
    if not d.eof or d.unused_data:
        raise CodecError(f"{name}: truncated payload or trailing bytes")
    return check_decoded(name, out, size)


#: Dictionary size of each xz/liblzma preset (``xz --help`` / liblzma docs).
_PRESET_DICT = {0: 256 << 10, 1: 1 << 20, 2: 2 << 20, 3: 4 << 20, 4: 4 << 20,
                5: 8 << 20, 6: 8 << 20, 7: 16 << 20, 8: 32 << 20, 9: 64 << 20}


class Lz4Codec:
    """LZ4 block format without a size prefix (the seed's ``LZ4_compress``)."""

    def __init__(self, name: str, mode: str = "default", level: int = 0) -> None:
        self.name = name
        self.mode = mode
        self.level = level

    def encode(self, raw: bytes | memoryview, width: int) -> bytes:
        """Compress one LZ4 block (``mode`` ``default`` or ``high_compression``)."""
        out: bytes = lz4.block.compress(
            raw, mode=self.mode, compression=self.level, store_size=False
        )
        return out

    def decode(self, payload: bytes | memoryview, width: int, size: int) -> bytes:
        """Decode into a buffer of exactly ``size`` bytes."""
        check_size(self.name, size)
        try:
            out: bytes = lz4.block.decompress(payload, uncompressed_size=size)
        except lz4.block.LZ4BlockError as e:
            raise CodecError(f"{self.name}: corrupt payload or wrong size: {e}") from e
        return check_decoded(self.name, out, size)


class SnappyCodec:
    """Snappy raw format (its varint length prefix is checked before decoding)."""

    def __init__(self, name: str = "snappy") -> None:
        self.name = name

    def encode(self, raw: bytes | memoryview, width: int) -> bytes:
        """Compress with ``snappy.compress``."""
        out: bytes = snappy.compress(bytes(raw))
        return out

    def decode(self, payload: bytes | memoryview, width: int, size: int) -> bytes:
        """Check the stored length against ``size``, then decompress."""
        check_size(self.name, size)
        data = bytes(payload)
        stored = _snappy_length(data)
        if stored != size:
            raise CodecError(f"{self.name}: payload holds {stored} bytes, expected {size}")
        try:
            out: bytes = snappy.uncompress(data)
        except snappy.UncompressError as e:
            raise CodecError(f"{self.name}: corrupt payload") from e
        return check_decoded(self.name, out, size)


def _snappy_length(data: bytes) -> int | None:
    """The length (a varint of at most 5 bytes) that opens a Snappy block, or ``None``."""
    try:
        return decode_uvarint(data, max_bytes=5)[0]
    except VarintError:
        return None


class ZstdCodec:
    """A Zstandard frame with its content size, at a fixed level."""

    def __init__(self, name: str, level: int) -> None:
        self.name = name
        self.level = level
        self._local = threading.local()

    def _cctx(self) -> zstandard.ZstdCompressor:
        cctx: zstandard.ZstdCompressor | None = getattr(self._local, "cctx", None)
        if cctx is None:
            cctx = zstandard.ZstdCompressor(level=self.level, write_content_size=True)
            self._local.cctx = cctx
        return cctx

    def encode(self, raw: bytes | memoryview, width: int) -> bytes:
        """Compress one frame (a per-thread context, since contexts are not thread-safe)."""
        return self._cctx().compress(raw)

    def decode(self, payload: bytes | memoryview, width: int, size: int) -> bytes:
        """Check the frame's content size against ``size``, then decompress."""
        check_size(self.name, size)
        try:
            stored = zstandard.frame_content_size(payload)
            if stored != size:
                raise CodecError(f"{self.name}: frame holds {stored} bytes, expected {size}")
            out = zstandard.ZstdDecompressor().decompress(
                payload, max_output_size=size, allow_extra_data=False
            )
        except zstandard.ZstdError as e:
            raise CodecError(f"{self.name}: corrupt payload: {e}") from e
        return check_decoded(self.name, out, size)


class BrotliCodec:
    """Brotli (RFC 7932) at a fixed quality."""

    def __init__(self, name: str, quality: int) -> None:
        self.name = name
        self.quality = quality

    def encode(self, raw: bytes | memoryview, width: int) -> bytes:
        """Compress with ``brotli.compress``."""
        out: bytes = brotli.compress(bytes(raw), quality=self.quality)
        return out

    def decode(self, payload: bytes | memoryview, width: int, size: int) -> bytes:
        """Decompress with an output limit and require the stream to end exactly."""
        check_size(self.name, size)
        d = brotli.Decompressor()
        try:
            parts = [d.process(bytes(payload), output_buffer_limit=size + 1)]
            n = len(parts[0])
            while not d.is_finished():
                if n > size or d.can_accept_more_data():
                    break
                parts.append(d.process(b"", output_buffer_limit=size + 1 - n))
                n += len(parts[-1])
        except brotli.error as e:
            raise CodecError(f"{self.name}: corrupt payload: {e}") from e
        if n > size:
            raise CodecError(f"{self.name}: payload decodes to more than {size} bytes")
        if not d.is_finished():
            raise CodecError(f"{self.name}: truncated payload")
        return check_decoded(self.name, b"".join(parts), size)


class QuickLzCodec:
    """QuickLZ through the optional ``quicklz`` module of ``pyquicklz``, at its built-in level.

    mrgs does not depend on it: pyquicklz 1.4.1 (2016) is unmaintained and wraps
    the GPL-licensed QuickLZ sources. The header's sizes are checked before decoding.
    """

    def __init__(self, module: Any, name: str = "quicklz") -> None:
        self.name = name
        self._q = module

    def encode(self, raw: bytes | memoryview, width: int) -> bytes:
        """Compress with ``quicklz.compress`` (an empty input is an empty payload)."""
        if not len(raw):
            return b""
        out: bytes = self._q.compress(bytes(raw))
        return out

    def decode(self, payload: bytes | memoryview, width: int, size: int) -> bytes:
        """Check the header's compressed and decompressed sizes, then decompress."""
        check_size(self.name, size)
        data = bytes(payload)
        if size == 0 and not data:
            return b""
        if len(data) < 3 or (data[0] & 2 and len(data) < 9):
            raise CodecError(f"{self.name}: payload of {len(data)} bytes is too short")
        if data[0] & 2:
            csize, dsize = int.from_bytes(data[1:5], "little"), int.from_bytes(data[5:9], "little")
        else:
            csize, dsize = data[1], data[2]
        if csize != len(data) or dsize != size:
            raise CodecError(f"{self.name}: header says {csize} → {dsize} bytes, "
                             f"payload has {len(data)} and {size} are expected")
        try:
            out: bytes = self._q.decompress(data)
        except (ValueError, RuntimeError) as e:
            raise CodecError(f"{self.name}: corrupt payload: {e}") from e
        return check_decoded(self.name, out, size)
