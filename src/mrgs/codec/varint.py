"""LEB128 varints, the one implementation behind the wire format and the codec headers.

An unsigned integer is written 7 bits at a time, least significant group first, with the
high bit of each byte set while more bytes follow (``300 -> ac 02``). Signed integers are
zigzag-mapped first (``0, -1, 1, -2 -> 0, 1, 2, 3``), as in Protocol Buffers.
"""

from __future__ import annotations

__all__ = [
    "U32",
    "U64",
    "VarintError",
    "decode_uvarint",
    "encode_svarint",
    "encode_uvarint",
    "unzigzag",
    "zigzag",
]

U32 = (1 << 32) - 1
U64 = (1 << 64) - 1


class VarintError(ValueError):
    """A varint that runs past the end of its data (``truncated``) or past ``max_bytes``.

    Callers turn it into their own error (:class:`~mrgs.errors.CodecError`,
    :class:`~mrgs.errors.WireError`) with their context.
    """

    def __init__(self, message: str, truncated: bool) -> None:
        super().__init__(message)
        self.truncated = truncated


def encode_uvarint(n: int, limit: int = U64) -> bytes:
    """LEB128 of ``0 <= n <= limit``.

    Raises:
        ValueError: ``n`` is outside ``0..limit``.
    """
    if not 0 <= n <= limit:
        raise ValueError(f"{n} outside 0..{limit}")
    out = bytearray()
    while True:
        b, n = n & 0x7F, n >> 7
        out.append(b | (0x80 if n else 0))
        if not n:
            return bytes(out)


def zigzag(n: int) -> int:
    """Signed -> unsigned: ``0, -1, 1, -2, ... -> 0, 1, 2, 3, ...``."""
    return (n << 1) ^ -1 if n < 0 else n << 1


def unzigzag(z: int) -> int:
    """The inverse of :func:`zigzag`."""
    return (z >> 1) ^ -(z & 1)


def encode_svarint(n: int) -> bytes:
    """Zigzag LEB128 of a signed 32-bit ``n``.

    Raises:
        ValueError: ``n`` is outside the int32 range.
    """
    if not -(1 << 31) <= n < 1 << 31:
        raise ValueError(f"{n} outside the int32 range")
    return encode_uvarint(zigzag(n))


def decode_uvarint(data: bytes | bytearray | memoryview, pos: int = 0, end: int | None = None,
                   max_bytes: int = 10) -> tuple[int, int]:
    """The varint at ``data[pos:end]``: ``(value, position after it)``.

    Raises:
        VarintError: The data ends before the last byte (``truncated``), or the varint is
            longer than ``max_bytes``.
    """
    stop = len(data) if end is None else end
    value = 0
    for i in range(max_bytes):
        if pos + i >= stop:
            raise VarintError("varint runs past the end of the data", truncated=True)
        b = data[pos + i]
        value |= (b & 0x7F) << (7 * i)
        if not b & 0x80:
            return value, pos + i + 1
    raise VarintError(f"varint longer than {max_bytes} bytes", truncated=False)
