"""The one LEB128 varint (:mod:`mrgs.codec.varint`): round trips, known bytes, bad input."""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st

from mrgs.codec import varint
from mrgs.codec.varint import U32, U64, VarintError

#: Values and their bytes as every LEB128 implementation writes them.
KNOWN = [(0, "00"), (1, "01"), (127, "7f"), (128, "8001"), (300, "ac02"),
         (16383, "ff7f"), (16384, "808001"), (U32, "ffffffff0f"),
         (U64, "ffffffffffffffffff01")]
#: Signed values and their varint.zigzag bytes (Protocol Buffers' sint32).
KNOWN_SIGNED = [(0, "00"), (-1, "01"), (1, "02"), (-2, "03"), (63, "7e"), (-64, "7f"),
                (64, "8001"), (2**31 - 1, "feffffff0f"), (-(2**31), "ffffffff0f")]


@pytest.mark.parametrize(("n", "hexbytes"), KNOWN)
def test_known_bytes(n: int, hexbytes: str) -> None:
    assert varint.encode_uvarint(n).hex() == hexbytes
    assert varint.decode_uvarint(bytes.fromhex(hexbytes)) == (n, len(hexbytes) // 2)


@pytest.mark.parametrize(("n", "hexbytes"), KNOWN_SIGNED)
def test_known_signed_bytes(n: int, hexbytes: str) -> None:
    assert varint.encode_svarint(n).hex() == hexbytes
    assert varint.unzigzag(varint.decode_uvarint(bytes.fromhex(hexbytes))[0]) == n


@given(st.integers(0, U64), st.binary(max_size=8), st.binary(max_size=8))
def test_round_trip_inside_other_bytes(n: int, before: bytes, after: bytes) -> None:
    data = before + varint.encode_uvarint(n) + after
    assert varint.decode_uvarint(data, len(before)) == (n, len(data) - len(after))


@given(st.integers(-(2**31), 2**31 - 1))
def test_zigzag_round_trip(n: int) -> None:
    assert varint.unzigzag(varint.zigzag(n)) == n
    assert varint.zigzag(n) >= 0
    assert varint.unzigzag(varint.decode_uvarint(varint.encode_svarint(n))[0]) == n


def test_out_of_range_values_are_refused() -> None:
    for bad in (-1, U64 + 1):
        with pytest.raises(ValueError, match="outside"):
            varint.encode_uvarint(bad)
    with pytest.raises(ValueError, match=r"outside 0\.\.65535"):
        varint.encode_uvarint(65536, 0xFFFF)
    for bad in (2**31, -(2**31) - 1):
        with pytest.raises(ValueError, match="int32"):
            varint.encode_svarint(bad)


@given(st.integers(128, U64))
def test_cut_short_is_truncated(n: int) -> None:
    data = varint.encode_uvarint(n)
    with pytest.raises(VarintError) as err:
        varint.decode_uvarint(data[:-1])
    assert err.value.truncated
    with pytest.raises(VarintError):
        varint.decode_uvarint(data, end=len(data) - 1)


def test_longer_than_allowed_is_overlong() -> None:
    with pytest.raises(VarintError) as err:
        varint.decode_uvarint(b"\x80" * 10 + b"\x01")
    assert not err.value.truncated
    with pytest.raises(VarintError) as err:
        varint.decode_uvarint(varint.encode_uvarint(2**35), max_bytes=5)
    assert not err.value.truncated
