"""Fuzzing the decoder and the receiver: every bad input is a counted ``WireError``."""

from __future__ import annotations

import hashlib
import hmac

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from mrgs.errors import WireError
from mrgs.geometry import Pose2
from mrgs.grid import OccupancyGrid
from mrgs.wire import Endpoint, MapPublisher, StreamConfig, TeamMaps, decode_message

KEY = b"test-team-key-0123456789"
REASONS = {"truncated", "trailing", "bad_magic", "bad_version", "bad_kind", "oversized",
           "bad_signature", "bad_field", "codec", "replay", "stale_epoch"}


def _stream() -> tuple[list[bytes], OccupancyGrid]:
    rng = np.random.default_rng(5)
    pub = MapPublisher(Endpoint("alpha", KEY, epoch=1), StreamConfig(tile=8, codecs=("zstd-3",),
                                                                     keyframe_codecs=("lz4",)))
    g = np.full((40, 50), -1, np.int8)
    g[5:30, 5:40] = 0
    grid = OccupancyGrid(g, 0.05, Pose2(0.5, 0.5, 0.0))
    msgs = pub.publish(grid, 1.0, Pose2(1.0, 1.0, 0.0))
    g2 = g.copy()
    g2[rng.integers(0, 40, 30), rng.integers(0, 50, 30)] = 100
    grid2 = OccupancyGrid(g2, 0.05, grid.origin)
    msgs += pub.publish(grid2, 2.0)
    msgs.append(pub.pose_message(Pose2(2.0, 1.0, 0.1), 2.5))
    msgs.append(pub.digest(3.0))
    return msgs, grid2


VALID, LAST = _stream()


def _resigned(data: bytes) -> bytes:
    return data[:-16] + hmac.new(KEY, data[:-16], hashlib.sha256).digest()[:16]


def _check(data: bytes) -> None:
    try:
        decode_message(data, KEY)
    except WireError as e:
        assert e.reason in REASONS, e.reason


@given(st.binary(max_size=400))
def test_random_bytes_only_raise_wire_errors(data: bytes) -> None:
    with pytest.raises(WireError) as e:
        decode_message(data, KEY)
    assert e.value.reason in REASONS


@given(st.binary(max_size=300))
def test_random_bytes_behind_a_valid_header_only_raise_wire_errors(tail: bytes) -> None:
    _check(VALID[0][:44] + tail)
    _check(_resigned(VALID[1][:60] + tail + b"\x00" * 32))


@st.composite
def mutations(draw: st.DrawFn) -> tuple[bytes, bool]:
    """A mutated valid message, and whether it was re-signed with the team key."""
    data = bytearray(draw(st.sampled_from(VALID)))
    op = draw(st.sampled_from(["flip", "truncate", "extend", "splice"]))
    if op == "flip":
        for _ in range(draw(st.integers(1, 4))):
            i = draw(st.integers(0, len(data) - 1))
            data[i] ^= 1 << draw(st.integers(0, 7))
    elif op == "truncate":
        data = data[:draw(st.integers(0, len(data) - 1))]
    elif op == "extend":
        data += draw(st.binary(min_size=1, max_size=40))
    else:
        i = draw(st.integers(0, len(data)))
        data[i:i + draw(st.integers(0, 20))] = draw(st.binary(max_size=20))
    resign = draw(st.booleans()) and len(data) > 32
    out = bytes(data)
    return (_resigned(out) if resign else out), resign


@given(mutations())
def test_mutated_messages_are_rejected_with_a_reason(mut: tuple[bytes, bool]) -> None:
    data, resigned = mut
    if data in VALID:
        return
    if not resigned:
        with pytest.raises(WireError) as e:
            decode_message(data, KEY)
        assert e.value.reason in REASONS
    else:
        _check(data)


@given(st.lists(mutations(), min_size=1, max_size=8))
def test_receiver_keeps_its_last_good_map(muts: list[tuple[bytes, bool]]) -> None:
    muts = [(d, r) for d, r in muts if not r and d not in VALID]
    team = TeamMaps(Endpoint("bravo", KEY, epoch=2))
    for m in VALID:
        team.receive(m, 4.0)
    state = team.get("alpha")
    assert state is not None and state.map is not None and state.map.equals(LAST)
    rejected = sum(team.rejected.values())
    for data, _ in muts:
        team.receive(data, 5.0)
    after = team.get("alpha")
    assert after is not None and after.map is not None
    assert after.map.equals(LAST)
    assert sum(team.rejected.values()) == rejected + len(muts)
    assert set(team.rejected) <= REASONS


@given(st.lists(mutations(), min_size=1, max_size=8))
def test_receiver_never_raises_on_signed_garbage(muts: list[tuple[bytes, bool]]) -> None:
    team = TeamMaps(Endpoint("bravo", KEY, epoch=2))
    for m in VALID:
        team.receive(m, 4.0)
    for data, _ in muts:
        team.receive(data, 5.0)
    handled = team.rejected.total() + team.accepted.total() + team.ignored.total()
    assert handled == len(VALID) + len(muts)


def test_replayed_messages_are_counted_as_replay() -> None:
    team = TeamMaps(Endpoint("bravo", KEY, epoch=2))
    for m in VALID:
        team.receive(m, 4.0)
    for m in VALID:
        team.receive(m, 4.5)
    assert team.rejected["replay"] == len(VALID)
    state = team.get("alpha")
    assert state is not None and state.map is not None and state.map.equals(LAST)
