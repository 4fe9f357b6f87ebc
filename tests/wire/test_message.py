"""Round trips and validation of every message kind (:mod:`mrgs.wire.message`)."""

from __future__ import annotations

import struct

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from mrgs.errors import ConfigError, WireError
from mrgs.geometry import Pose2
from mrgs.wire import (
    FORMAT_VERSION,
    Delta,
    DeltaMode,
    Digest,
    Endpoint,
    GridInfo,
    Keyframe,
    Kind,
    Limits,
    Message,
    PoseUpdate,
    Request,
    RequestMode,
    StatusBody,
    decode_message,
    encode_message,
    map_hash,
)
from mrgs.wire.message import TAG_BYTES, compress, frame_overhead, pack_compact_pose, peek_kind

KEY = b"test-team-key-0123456789"
IDS = st.from_regex(r"[A-Za-z0-9._:\-]{1,64}", fullmatch=True)
F32 = st.floats(-1e4, 1e4, allow_nan=False, width=32)
FIN = st.floats(-1e6, 1e6, allow_nan=False)


@st.composite
def infos(draw: st.DrawFn, max_side: int = 40) -> GridInfo:
    return GridInfo(draw(st.integers(0, max_side)), draw(st.integers(0, max_side)),
                    draw(st.floats(1e-3, 10.0)), Pose2(draw(FIN), draw(FIN), draw(FIN)),
                    draw(st.integers(-5000, 5000)), draw(st.integers(-5000, 5000)),
                    draw(st.sampled_from([4, 8, 16])), draw(st.integers(0, 2**32 - 1)))


def _cells(draw: st.DrawFn, shape: tuple[int, ...]) -> np.ndarray:
    n = int(np.prod(shape))
    vals = draw(st.lists(st.sampled_from([-1, 0, 100, 37]), min_size=n, max_size=n))
    return np.array(vals, np.int8).reshape(shape)


@st.composite
def keyframes(draw: st.DrawFn) -> Keyframe:
    info = draw(infos())
    cells = _cells(draw, (info.height, info.width))
    name, payload = compress(cells.tobytes(), info.width, [draw(st.sampled_from(
        ["lz4", "zstd-3", "deflate"]))])
    pose = draw(st.none() | st.builds(Pose2, F32, F32, F32))
    return Keyframe(info, map_hash(info, cells), name, payload, cells, pose)


@st.composite
def deltas(draw: st.DrawFn) -> Delta:
    info = draw(infos(24))
    n, t = info.placement.n_tiles, info.tile
    mask = np.array(draw(st.lists(st.booleans(), min_size=n, max_size=n)), bool)
    k = int(mask.sum())
    tiles = _cells(draw, (k, t, t))
    name, payload = compress(tiles.tobytes(), t, ["zstd-3"])
    same = draw(st.booleans())
    return Delta(draw(st.integers(0, 2**32 - 1)), draw(st.sampled_from(list(DeltaMode))),
                 None if same else info, bytes(draw(st.binary(min_size=8, max_size=8))),
                 name, payload, mask, tiles,
                 draw(st.none() | st.builds(Pose2, F32, F32, F32)))


@st.composite
def digests(draw: st.DrawFn) -> Digest:
    info = draw(infos())
    nb = draw(st.integers(0, 8))
    n = info.placement.n_tiles if nb else 0
    hashes = np.array(draw(st.lists(st.integers(0, 2 ** (8 * nb) - 1), min_size=n,
                                    max_size=n)), np.uint64)
    return Digest(info, draw(st.binary(min_size=8, max_size=8)), nb, hashes)


@st.composite
def requests(draw: st.DrawFn) -> Request:
    k = draw(st.integers(0, 20))
    tiles = np.array(draw(st.lists(st.tuples(st.integers(-2**31, 2**31 - 1),
                                             st.integers(-2**31, 2**31 - 1)),
                                   min_size=k, max_size=k)), np.int32).reshape(k, 2)
    return Request(draw(IDS), draw(st.integers(0, 2**64 - 1)),
                   draw(st.sampled_from(list(RequestMode))), draw(st.integers(0, 2**32 - 1)),
                   draw(st.binary(min_size=8, max_size=8)), draw(st.integers(0, 2**32 - 1)),
                   tiles)


BODIES = (keyframes() | deltas() | digests() | requests()
          | st.builds(PoseUpdate, st.builds(Pose2, *(st.integers(-10**6, 10**6).map(
              lambda v: v / 1000.0),) * 2, st.integers(0, 32768).map(
              lambda v: v * (2.0 * 3.141592653589793 / 65536))))
          | st.builds(StatusBody, st.binary(max_size=200)))


@st.composite
def messages(draw: st.DrawFn) -> Message:
    return Message(draw(IDS), draw(st.integers(0, 2**64 - 1)), draw(st.integers(0, 2**64 - 1)),
                   draw(st.integers(0, 2**32 - 1)), draw(FIN), draw(BODIES),
                   draw(st.booleans()))


def _same_body(a: object, b: object) -> None:
    assert type(a) is type(b)
    for name, va in vars(a).items():
        vb = getattr(b, name)
        if isinstance(va, np.ndarray):
            assert np.array_equal(va, vb), name
            if va.size:
                assert va.dtype.kind == np.asarray(vb).dtype.kind, name
        else:
            assert va == vb, name


@given(messages())
def test_every_kind_round_trips(msg: Message) -> None:
    data = encode_message(msg, KEY)
    back = decode_message(data, KEY)
    assert back.kind == msg.kind
    assert (back.robot_id, back.epoch, back.seq, back.version, back.stamp, back.reply) == (
        msg.robot_id, msg.epoch, msg.seq, msg.version, msg.stamp, msg.reply)
    _same_body(msg.body, back.body)


@pytest.mark.parametrize("strategy", [keyframes(), deltas(), digests(), requests()],
                         ids=["keyframe", "delta", "digest", "request"])
@given(data=st.data())
def test_each_kind_round_trips(strategy: st.SearchStrategy[object], data: st.DataObject
                               ) -> None:
    body = data.draw(strategy)
    msg = Message("alpha", 3, 9, 4, 1.5, body)  # type: ignore[arg-type]
    back = decode_message(encode_message(msg, KEY), KEY)
    assert back.kind == msg.kind and back.kind in set(Kind)
    _same_body(body, back.body)


def _pose_message(**kw: object) -> bytes:
    fields = {"robot_id": "alpha", "epoch": 1, "seq": 1, "version": 0, "stamp": 2.5,
              "body": PoseUpdate(Pose2(1.0, 2.0, 0.5))} | kw
    return encode_message(Message(**fields), KEY)  # type: ignore[arg-type]


def test_forged_message_is_bad_signature() -> None:
    data = _pose_message()
    with pytest.raises(WireError) as e:
        decode_message(data, b"another-team-key-xxxxxxx")
    assert e.value.reason == "bad_signature"


def test_unknown_version_is_bad_version() -> None:
    data = bytearray(_pose_message())
    data[2] = FORMAT_VERSION + 1
    with pytest.raises(WireError) as e:
        decode_message(bytes(data), KEY)
    assert e.value.reason == "bad_version"


def test_format_1_message_is_bad_version() -> None:
    """A message of the old format (``MRGS`` 0x01 header, 32-byte tag) is a counted rejection."""
    import hashlib
    import hmac
    head = b"MRGS" + bytes([1, int(Kind.POSE), 0, 5]) + b"alpha" + bytes([1, 1, 0, 12])
    signed = head + struct.pack(">d", 2.5) + struct.pack(">fff", 1.0, 2.0, 0.5)
    old = signed + hmac.new(KEY, signed, hashlib.sha256).digest()
    with pytest.raises(WireError) as e:
        decode_message(old, KEY)
    assert e.value.reason == "bad_version"
    from mrgs.wire import TeamMaps
    team = TeamMaps(Endpoint("beta", KEY))
    assert team.receive(old) == []
    assert team.rejected["bad_version"] == 1


def test_tag_is_hmac_sha256_truncated_to_128_bits() -> None:
    import hashlib
    import hmac
    data = _pose_message()
    assert TAG_BYTES == 16
    assert data[-16:] == hmac.new(KEY, data[:-16], hashlib.sha256).digest()[:16]


@given(st.floats(-2e6, 2e6), st.floats(-2e6, 2e6), st.floats(-100.0, 100.0))
def test_compact_pose_is_within_a_millimetre_and_a_step(x: float, y: float, th: float) -> None:
    import math
    back = decode_message(_pose_message(body=PoseUpdate(Pose2(x, y, th))), KEY).body
    assert isinstance(back, PoseUpdate)
    assert abs(back.pose.x - x) <= 5e-4 + 1e-9 and abs(back.pose.y - y) <= 5e-4 + 1e-9
    d = (back.pose.theta - th + math.pi) % (2 * math.pi) - math.pi
    assert abs(d) <= math.pi / 65536 + 1e-9
    assert -math.pi <= back.pose.theta <= math.pi


def test_pose_message_overhead_is_measured() -> None:
    data = _pose_message()
    body = len(pack_compact_pose(Pose2(1.0, 2.0, 0.5)))
    assert frame_overhead(data) == len(data) - body
    assert peek_kind(data) == (int(Kind.POSE), False)
    assert frame_overhead(b"garbage") == 0 and peek_kind(b"MRGS\x01xx") == (-1, False)


@pytest.mark.parametrize(("offset", "value", "reason"), [
    (0, ord("X"), "bad_magic"), (3, 99, "bad_kind"), (5, 0, "bad_field"), (5, 65, "bad_field"),
])
def test_header_fields_are_checked(offset: int, value: int, reason: str) -> None:
    data = bytearray(_pose_message())
    data[offset] = value
    with pytest.raises(WireError) as e:
        decode_message(bytes(data), KEY)
    assert e.value.reason == reason


def test_truncated_and_extended_messages() -> None:
    data = _pose_message()
    for cut in (0, 3, 8, 20, len(data) - 1):
        with pytest.raises(WireError) as e:
            decode_message(data[:cut], KEY)
        assert e.value.reason == "truncated", cut
    with pytest.raises(WireError) as e:
        decode_message(data + b"\x00", KEY)
    assert e.value.reason == "trailing"


def test_oversized_message_is_rejected() -> None:
    data = _pose_message()
    with pytest.raises(WireError) as e:
        decode_message(data, KEY, Limits(max_message=len(data) - 1))
    assert e.value.reason == "oversized"


def test_oversized_grid_is_rejected() -> None:
    cells = np.zeros((30, 40), np.int8)
    info = GridInfo(40, 30, 0.05, Pose2(), 0, 0, 8, 1)
    name, payload = compress(cells.tobytes(), 40, ["zstd-3"])
    data = encode_message(Message("alpha", 1, 1, 1, 0.0,
                                  Keyframe(info, map_hash(info, cells), name, payload, cells)),
                          KEY)
    assert decode_message(data, KEY).kind == Kind.KEYFRAME
    with pytest.raises(WireError) as e:
        decode_message(data, KEY, Limits(max_cells=1000))
    assert e.value.reason == "oversized"


def _resign(data: bytes) -> bytes:
    import hashlib
    import hmac
    return data[:-16] + hmac.new(KEY, data[:-16], hashlib.sha256).digest()[:16]


def test_signed_but_invalid_fields_are_bad_field() -> None:
    data = bytearray(_pose_message())
    y_at = len(data) - 16 - 2 - 2  # pose body: x (2 bytes), y (2 bytes), theta (2 bytes)
    data[y_at] = 0x00              # y becomes a 1-byte varint: one byte is left over
    with pytest.raises(WireError) as e:
        decode_message(_resign(bytes(data)), KEY)
    assert e.value.reason == "bad_field"


def test_corrupt_payload_under_a_valid_signature_is_codec() -> None:
    cells = np.zeros((30, 40), np.int8)
    info = GridInfo(40, 30, 0.05, Pose2(), 0, 0, 8, 1)
    data = encode_message(Message("alpha", 1, 1, 1, 0.0, Keyframe(
        info, map_hash(info, cells), "zstd-3", b"\x28\xb5\x2f\xfd garbage", cells)), KEY)
    with pytest.raises(WireError) as e:
        decode_message(data, KEY)
    assert e.value.reason == "codec"
    data = encode_message(Message("alpha", 1, 1, 1, 0.0, Keyframe(
        info, map_hash(info, cells), "no-such-codec", b"", cells)), KEY)
    with pytest.raises(WireError) as e:
        decode_message(data, KEY)
    assert e.value.reason == "codec"


@pytest.mark.parametrize("rid", ["", "x" * 65, "has space", "ünï", "a/b"])
def test_bad_robot_ids_are_refused(rid: str) -> None:
    with pytest.raises(WireError) as e:
        Endpoint(rid, KEY)
    assert e.value.reason == "bad_field"


def test_short_team_key_is_a_config_error() -> None:
    with pytest.raises(ConfigError, match="16 bytes"):
        Endpoint("alpha", b"short")


def test_endpoint_sequence_grows() -> None:
    ep = Endpoint("alpha", KEY, epoch=7)
    a = ep.open(ep.seal(0, 1.0, PoseUpdate(Pose2())))
    b = ep.open(ep.seal(0, 2.0, PoseUpdate(Pose2())))
    assert (a.epoch, a.seq, b.seq) == (7, 1, 2)
