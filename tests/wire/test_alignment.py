"""The shared-alignment message (:mod:`mrgs.wire.alignment`): round trips, size, rejection."""

from __future__ import annotations

import hashlib
import hmac
import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from mrgs.errors import WireError
from mrgs.geometry import Pose2
from mrgs.wire import Endpoint, Kind
from mrgs.wire.alignment import Member, SharedAlignment, pack_alignment, read_alignment
from mrgs.wire.compact import quantize
from mrgs.wire.team import TeamMaps

KEY = b"test-team-key-0123456789"
IDS = st.from_regex(r"[A-Za-z0-9._:\-]{1,64}", fullmatch=True)
UNIT = st.floats(0.0, 1.0)
COORD = st.floats(-2000.0, 2000.0, allow_nan=False)


@st.composite
def alignments(draw: st.DrawFn) -> SharedAlignment:
    ids = sorted(draw(st.sets(IDS, min_size=2, max_size=8)))
    cut = draw(st.integers(1, len(ids) - 1))
    a_ids, b_ids = ids[:cut], ids[cut:]
    if draw(st.booleans()):
        a_ids, b_ids = b_ids, a_ids

    def side(robots: list[str]) -> tuple[Member, ...]:
        return tuple(Member(r, draw(st.integers(0, 2**64 - 1)),
                            draw(st.integers(0, 2**32 - 1))) for r in robots)

    return SharedAlignment(draw(st.binary(min_size=8, max_size=8)), side(a_ids), side(b_ids),
                           Pose2(draw(COORD), draw(COORD), draw(st.floats(-3.14, 3.14))),
                           draw(st.booleans()), draw(UNIT), draw(UNIT), draw(UNIT))


def _close(got: SharedAlignment, want: SharedAlignment) -> None:
    assert (got.grids, got.a, got.b, got.accepted) == (want.grids, want.a, want.b,
                                                       want.accepted)
    assert got.transform == quantize(want.transform)
    assert abs(got.transform.x - want.transform.x) <= 5e-4
    assert abs(got.transform.y - want.transform.y) <= 5e-4
    turn = math.remainder(got.transform.theta - want.transform.theta, 2 * math.pi)
    assert abs(turn) <= math.pi / 65536 + 1e-12
    for g, w in ((got.acceptance, want.acceptance), (got.overlap, want.overlap),
                 (got.margin, want.margin)):
        assert abs(g - w) <= 0.5 / 65535 + 1e-12


@given(alignments())
def test_body_round_trip(body: SharedAlignment) -> None:
    raw = pack_alignment(body)
    _close(read_alignment(raw, 0, len(raw)), body)


@given(alignments())
def test_signed_message_round_trip(body: SharedAlignment) -> None:
    me, you = Endpoint("robot1", KEY, 5), Endpoint("robot2", KEY, 6)
    msg = you.open(me.seal(0, 12.5, body))
    assert msg.kind == Kind.ALIGNMENT and msg.robot_id == "robot1"
    assert isinstance(msg.body, SharedAlignment)
    _close(msg.body, body)


def leaf_pair(epoch: int = 1_700_000_000 << 24) -> SharedAlignment:
    return SharedAlignment(bytes(range(8)), (Member("robot1", epoch, 12),),
                           (Member("robot2", epoch + 7, 11),), Pose2(4.59, 2.27, 0.364),
                           True, 0.995, 0.61, 0.83)


def test_a_leaf_pair_is_about_a_hundred_bytes() -> None:
    """Header (robot id, epoch, seq, stamp) + body + 16-byte tag."""
    body = pack_alignment(leaf_pair())
    assert 56 <= len(body) <= 63
    data = Endpoint("robot1", KEY, 1_700_000_000 << 24).seal(0, 1e9, leaf_pair())
    assert len(data) <= 110


@given(alignments(), st.data())
def test_truncated_or_extended_body_is_rejected(body: SharedAlignment, data: st.DataObject
                                                ) -> None:
    raw = pack_alignment(body)
    cut = data.draw(st.integers(0, len(raw) - 1))
    with pytest.raises(WireError) as exc:
        read_alignment(raw[:cut], 0, cut)
    assert exc.value.reason in {"truncated", "bad_field", "bad_version"}
    longer = raw + data.draw(st.binary(min_size=1, max_size=4))
    with pytest.raises(WireError):
        read_alignment(longer, 0, len(longer))


@pytest.mark.parametrize(("mutate", "reason"), [
    (lambda raw: bytes([2]) + raw[1:], "bad_version"),
    (lambda raw: raw[:1] + bytes([raw[1] | 0x80]) + raw[2:], "bad_field"),
])
def test_unknown_version_or_flags(mutate: object, reason: str) -> None:
    raw = pack_alignment(leaf_pair())
    bad = mutate(raw)  # type: ignore[operator]
    with pytest.raises(WireError) as exc:
        read_alignment(bad, 0, len(bad))
    assert exc.value.reason == reason


@pytest.mark.parametrize("sides", [
    ((), (Member("b", 0, 0),)),                                      # empty side
    ((Member("b", 0, 0), Member("a", 0, 0)), (Member("c", 0, 0),)),  # not sorted
    ((Member("a", 0, 0),), (Member("a", 1, 1),)),                    # on both sides
    ((Member("a b", 0, 0),), (Member("c", 0, 0),)),                  # invalid id
])
def test_invalid_sides_are_neither_sent_nor_read(
        sides: tuple[tuple[Member, ...], tuple[Member, ...]]) -> None:
    body = SharedAlignment(bytes(8), sides[0], sides[1], Pose2(), True, 1.0, 1.0, 1.0)
    with pytest.raises(ValueError):
        pack_alignment(body)
    good = leaf_pair()
    raw = bytearray(pack_alignment(good))
    # the same bytes with side B's id replaced by side A's: a robot on both sides
    at = raw.index(b"robot2")
    raw[at:at + 6] = b"robot1"
    with pytest.raises(WireError) as exc:
        read_alignment(bytes(raw), 0, len(raw))
    assert exc.value.reason == "bad_field"


def test_forged_and_malformed_messages_are_counted_rejections() -> None:
    """Through the team's admission: a wrong key is ``bad_signature``; a signed but
    malformed body is counted under its reason; nothing reaches a map receiver."""
    team = TeamMaps(Endpoint("robot2", KEY, 9))
    forged = Endpoint("robot1", b"not-the-team-key-0123456789", 5).seal(0, 1.0, leaf_pair())
    assert team.admit(forged) is None
    me = Endpoint("robot1", KEY, 5)
    good = me.seal(0, 1.0, leaf_pair())
    # flip the body's version byte and re-sign: well signed, but not a version we read
    raw = bytearray(good[:-16])
    raw[raw.index(bytes(range(8))) - 2] = 9
    resigned = bytes(raw) + hmac.new(KEY, bytes(raw), hashlib.sha256).digest()[:16]
    v = team.admit(resigned)
    assert v is not None and team.open(v) is None
    assert team.rejected.as_dict() == {"bad_signature": 1, "bad_version": 1}
    v = team.admit(me.seal(0, 2.0, leaf_pair()))
    assert v is not None
    msg = team.open(v)
    assert msg is not None and team.apply(msg) == []
    assert team.receivers == {} and team.ignored["alignment"] == 1
