"""Netpbm greyscale images (PGM): binary ``P5`` and plain ``P2``.

The header is ``magic width height maxval``, its tokens separated by any
whitespace, with ``#`` comments running to the end of a line anywhere before
the single whitespace byte that ends the header. ``maxval`` is 1..65535; above
255 each binary sample takes two bytes, most significant first. Arrays keep the
file's row order: row 0 is the top row of the image.

Only the first image of a file is read; bytes after its raster are ignored
(the format allows several images in one file).
"""

from __future__ import annotations

from pathlib import Path
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from mrgs.errors import MapFileError

__all__ = [
    "PgmHeader",
    "parse_pgm",
    "parse_pgm_header",
    "raster_bytes",
    "read_pgm",
    "read_pgm_header",
    "write_pgm",
]

PixelArray = npt.NDArray[np.uint8] | npt.NDArray[np.uint16]

_WHITESPACE = b" \t\n\r\v\f"
_MAGICS = (b"P2", b"P5")


class PgmHeader(NamedTuple):
    """The header of a PGM file.

    Attributes:
        magic: ``"P5"`` (binary) or ``"P2"`` (plain).
        width: Columns.
        height: Rows.
        maxval: Largest sample value, 1..65535.
        offset: Byte offset of the raster (the first sample).
    """

    magic: str
    width: int
    height: int
    maxval: int
    offset: int

    @property
    def sample_bytes(self) -> int:
        """Bytes per binary sample: 1 when ``maxval < 256``, else 2."""
        return 1 if self.maxval < 256 else 2

    @property
    def raster_size(self) -> int:
        """Bytes of a ``P5`` raster: ``width * height * sample_bytes``."""
        return self.width * self.height * self.sample_bytes


def _skip_space_and_comments(data: bytes, pos: int) -> int:
    n = len(data)
    while pos < n:
        c = data[pos : pos + 1]
        if c in _WHITESPACE and c:
            pos += 1
        elif c == b"#":
            end = data.find(b"\n", pos)
            cr = data.find(b"\r", pos)
            if end < 0 or (0 <= cr < end):
                end = cr
            pos = n if end < 0 else end + 1
        else:
            break
    return pos


def _read_int(data: bytes, pos: int, field: str, name: str) -> tuple[int, int]:
    pos = _skip_space_and_comments(data, pos)
    start = pos
    while pos < len(data) and data[pos : pos + 1].isdigit():
        pos += 1
    if pos == start:
        got = "end of file" if start >= len(data) else repr(data[start : start + 8])
        raise MapFileError(f"{name}: PGM header: expected {field}, got {got}")
    if pos - start > 18:
        raise MapFileError(f"{name}: PGM header: {field} has {pos - start} digits")
    return int(data[start:pos]), pos


def parse_pgm_header(data: bytes, name: str = "<bytes>") -> PgmHeader:
    """Parse the header of a PGM image held in ``data``.

    Args:
        data: The file contents (at least the header).
        name: File name used in error messages.

    Raises:
        MapFileError: Not a P2/P5 file, or a malformed header.
    """
    magic = data[:2]
    if magic not in _MAGICS:
        raise MapFileError(f"{name}: not a PGM file (magic {magic!r}, expected b'P5' or b'P2')")
    if len(data) < 3 or (data[2:3] not in _WHITESPACE and data[2:3] != b"#"):
        raise MapFileError(f"{name}: PGM header: no whitespace after magic {magic!r}")
    width, pos = _read_int(data, 2, "width", name)
    height, pos = _read_int(data, pos, "height", name)
    maxval, pos = _read_int(data, pos, "maxval", name)
    if width <= 0 or height <= 0:
        raise MapFileError(f"{name}: PGM header: image size {width}x{height} is empty")
    if not 0 < maxval < 65536:
        raise MapFileError(f"{name}: PGM header: maxval {maxval} is outside 1..65535")
    if data[pos : pos + 1] == b"#":
        ends = [i for i in (data.find(b"\n", pos), data.find(b"\r", pos)) if i >= 0]
        pos = min(ends) if ends else len(data)
    if pos >= len(data) or data[pos : pos + 1] not in _WHITESPACE:
        raise MapFileError(f"{name}: PGM header: no whitespace after maxval (file truncated?)")
    return PgmHeader(magic.decode(), width, height, maxval, pos + 1)


def _check_maxval(pixels: PixelArray, maxval: int, name: str) -> None:
    if maxval not in (255, 65535) and pixels.size and int(pixels.max()) > maxval:
        bad = int(np.count_nonzero(pixels > maxval))
        raise MapFileError(f"{name}: {bad} PGM samples exceed maxval {maxval}")


def parse_pgm(data: bytes, name: str = "<bytes>") -> tuple[PixelArray, int]:
    """Decode a whole PGM image held in ``data``; see :func:`read_pgm`."""
    header = parse_pgm_header(data, name)
    shape = (header.height, header.width)
    count = header.width * header.height
    if header.magic == "P5":
        available = len(data) - header.offset
        if available < header.raster_size:
            raise MapFileError(
                f"{name}: PGM raster truncated: {available} of {header.raster_size} bytes "
                f"({header.width}x{header.height}, maxval {header.maxval})"
            )
        pixels: PixelArray
        if header.sample_bytes == 1:
            pixels = np.frombuffer(data, np.uint8, count, header.offset).reshape(shape).copy()
        else:
            wide = np.frombuffer(data, np.dtype(">u2"), count, header.offset)
            pixels = wide.astype(np.uint16).reshape(shape)
    else:
        body = data[header.offset :]
        if b"#" in body:
            body = b"\n".join(line.split(b"#", 1)[0] for line in body.splitlines())
        tokens = body.split()
        if len(tokens) < count:
            raise MapFileError(
                f"{name}: plain PGM truncated: {len(tokens)} of {count} samples "
                f"({header.width}x{header.height})"
            )
        try:
            values = np.array(tokens[:count], dtype=np.int64)
        except ValueError as exc:
            raise MapFileError(f"{name}: plain PGM has a non-numeric sample ({exc})") from None
        except OverflowError:
            raise MapFileError(f"{name}: plain PGM has a sample outside 0..{header.maxval} "
                               "(too many digits)") from None
        if values.size and (int(values.min()) < 0 or int(values.max()) > header.maxval):
            bad = int(np.count_nonzero((values < 0) | (values > header.maxval)))
            raise MapFileError(f"{name}: {bad} PGM samples are outside 0..{header.maxval}")
        if header.maxval < 256:
            pixels = values.astype(np.uint8).reshape(shape)
        else:
            pixels = values.astype(np.uint16).reshape(shape)
    _check_maxval(pixels, header.maxval, name)
    return pixels, header.maxval


def _read_bytes(path: str | Path) -> bytes:
    try:
        return Path(path).read_bytes()
    except FileNotFoundError:
        raise MapFileError(f"{path}: image file does not exist") from None
    except OSError as exc:
        raise MapFileError(f"{path}: cannot read image file: {exc.strerror or exc}") from None


def read_pgm(path: str | Path) -> tuple[PixelArray, int]:
    """Read a P5 or P2 PGM file.

    Args:
        path: The image file.

    Returns:
        ``(pixels, maxval)``: a 2-D ``uint8`` array (``uint16`` when maxval > 255)
        with row 0 the top row of the image, and the file's maxval.

    Raises:
        MapFileError: Missing, truncated or garbled file; samples above maxval.
    """
    return parse_pgm(_read_bytes(path), str(path))


def read_pgm_header(path: str | Path) -> PgmHeader:
    """Read only the header of a PGM file.

    Raises:
        MapFileError: Missing file or malformed header.
    """
    return parse_pgm_header(_read_bytes(path), str(path))


def raster_bytes(path: str | Path) -> bytes:
    """Exactly the raster bytes of a binary (P5) PGM file: ``width * height`` samples.

    No byte is dropped or appended: the result has ``header.raster_size`` bytes,
    and anything after the first image is left out.

    Raises:
        MapFileError: Not a P5 file, malformed header or truncated raster.
    """
    data = _read_bytes(path)
    header = parse_pgm_header(data, str(path))
    if header.magic != "P5":
        raise MapFileError(f"{path}: raster_bytes needs a binary P5 PGM, got {header.magic}")
    end = header.offset + header.raster_size
    if end > len(data):
        raise MapFileError(
            f"{path}: PGM raster truncated: {len(data) - header.offset} of "
            f"{header.raster_size} bytes"
        )
    return data[header.offset : end]


def write_pgm(
    path: str | Path,
    array: npt.ArrayLike,
    maxval: int | None = None,
    comment: str | None = None,
    plain: bool = False,
) -> Path:
    """Write a 2-D array as a PGM file (row 0 is the top row).

    Args:
        path: Output file.
        array: 2-D ``uint8`` or ``uint16`` samples (other integer types are accepted
            when their values fit ``0..maxval``).
        maxval: The header's maxval; defaults to 255 for ``uint8`` data, else 65535.
        comment: Optional one-line header comment.
        plain: Write plain ``P2`` text instead of binary ``P5``.

    Returns:
        The path written.

    Raises:
        MapFileError: Not 2-D, empty, or values outside ``0..maxval``.
    """
    out = Path(path)
    a = np.asarray(array)
    if a.ndim != 2 or a.size == 0:
        raise MapFileError(f"{out}: PGM image must be a non-empty 2-D array, got {a.shape}")
    if not np.issubdtype(a.dtype, np.integer):
        raise MapFileError(f"{out}: PGM samples must be integers, got {a.dtype}")
    mv = maxval if maxval is not None else (255 if a.dtype == np.uint8 else 65535)
    if not 0 < mv < 65536:
        raise MapFileError(f"{out}: PGM maxval {mv} is outside 1..65535")
    if int(a.min()) < 0 or int(a.max()) > mv:
        raise MapFileError(f"{out}: PGM samples must lie in 0..{mv}, got {a.min()}..{a.max()}")
    head = b"P2\n" if plain else b"P5\n"
    if comment:
        head += b"# " + comment.replace("\n", " ").encode() + b"\n"
    head += f"{a.shape[1]} {a.shape[0]}\n{mv}\n".encode()
    if plain:
        lines = [" ".join(map(str, row)) for row in a.astype(np.int64).tolist()]
        body = ("\n".join(lines) + "\n").encode()
    else:
        body = a.astype(np.uint8 if mv < 256 else ">u2").tobytes()
    try:
        out.write_bytes(head + body)
    except OSError as exc:
        raise MapFileError(f"{out}: cannot write PGM: {exc.strerror or exc}") from None
    return out
