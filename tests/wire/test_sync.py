"""Map-stream state machines: deltas, gaps and repair, restarts, partitions, late joiners."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest

from mrgs.errors import ConfigError
from mrgs.geometry import Pose2
from mrgs.grid import OccupancyGrid
from mrgs.wire import (
    Delta,
    DeltaMode,
    Endpoint,
    Keyframe,
    Kind,
    MapPublisher,
    Message,
    Request,
    RequestMode,
    StreamConfig,
    TeamMaps,
)

KEY = b"test-team-key-0123456789"
CFG = StreamConfig(tile=16, codecs=("zstd-3",), keyframe_codecs=("zstd-3",),
                   keyframe_interval=0.0, digest_interval=0.0)
Grow = Callable[[OccupancyGrid, int, int, int], OccupancyGrid]


def _pair(cfg: StreamConfig = CFG, epoch: int = 10) -> tuple[MapPublisher, TeamMaps]:
    a, b = Endpoint("alpha", KEY, epoch=epoch), Endpoint("bravo", KEY, epoch=20)
    return MapPublisher(a, cfg), TeamMaps(b, request_interval=0.0)


def _kind(data: bytes) -> Kind:
    return Endpoint("zulu", KEY).open(data).kind


def _map(team: TeamMaps) -> OccupancyGrid:
    state = team.get("alpha")
    assert state is not None and state.map is not None
    return state.map


def _exact(a: OccupancyGrid, b: OccupancyGrid) -> bool:
    return a.shape == b.shape and bool((a.data == b.data).all()) and \
        tuple(a.origin) == tuple(b.origin) and a.resolution == b.resolution


def test_grown_map_travels_as_deltas_of_changed_tiles(make_map: Callable[..., OccupancyGrid],
                                                      grow_map: Grow) -> None:
    pub, team = _pair()
    grid = make_map(1)
    for t in range(6):
        msgs = pub.publish(grid, float(t))
        assert len(msgs) == 1
        assert _kind(msgs[0]) == (Kind.KEYFRAME if t == 0 else Kind.DELTA)
        assert team.receive(msgs[0], float(t)) == []
        assert _exact(_map(team), grid)
        if t:
            body = Endpoint("zulu", KEY).open(msgs[0]).body
            assert isinstance(body, Delta)
            n = body.mask.size
            assert 0 < int(body.mask.sum()) <= 12 + n // 3
        grid = grow_map(grid, 3 + t, 2 * (t % 2), t)
    assert team.accepted == {"keyframe": 1, "delta": 5}
    assert not team.rejected


def test_whole_cell_shift_keeps_tile_contents(make_map: Callable[..., OccupancyGrid]) -> None:
    pub, team = _pair()
    grid = make_map(2)
    team.receive(pub.publish(grid, 0.0)[0], 0.0)
    o = grid.origin
    pad = np.full((grid.height + 16, grid.width + 16), -1, np.int8)
    pad[16:, 16:] = grid.data
    grown = OccupancyGrid(pad, grid.resolution, Pose2(o.x - 16 * 0.05, o.y - 16 * 0.05, 0.0))
    msg = pub.publish(grown, 1.0)[0]
    body = Endpoint("zulu", KEY).open(msg).body
    assert isinstance(body, Delta) and int(body.mask.sum()) == 0
    team.receive(msg, 1.0)
    assert _exact(_map(team), grown)


@pytest.mark.parametrize("change", ["fraction", "resolution", "rotation"])
def test_incompatible_geometry_falls_back_to_a_keyframe(
        make_map: Callable[..., OccupancyGrid], change: str) -> None:
    pub, team = _pair()
    grid = make_map(3)
    team.receive(pub.publish(grid, 0.0)[0], 0.0)
    o = grid.origin
    moved = {
        "fraction": OccupancyGrid(grid.data, 0.05, Pose2(o.x + 0.4 * 0.05, o.y, 0.0)),
        "resolution": OccupancyGrid(grid.data, 0.1, o),
        "rotation": OccupancyGrid(grid.data, 0.05, Pose2(o.x, o.y, 0.01)),
    }[change]
    msg = pub.publish(moved, 1.0)[0]
    assert _kind(msg) == Kind.KEYFRAME
    team.receive(msg, 1.0)
    assert _exact(_map(team), moved)


def test_dropped_delta_is_repaired_by_exactly_the_missing_tiles(
        make_map: Callable[..., OccupancyGrid], grow_map: Grow) -> None:
    pub, team = _pair()
    g0 = make_map(4)
    team.receive(pub.publish(g0, 0.0)[0], 0.0)
    g1 = grow_map(g0, 4, 0, 1)
    pub.publish(g1, 1.0)
    g2 = grow_map(g1, 0, 3, 2)
    out = team.receive(pub.publish(g2, 2.0)[0], 2.0)
    assert team.rejected["gap"] == 1
    assert _exact(_map(team), g0)
    assert len(out) == 1
    req = Endpoint("zulu", KEY).open(out[0])
    assert isinstance(req.body, Request) and req.body.mode == RequestMode.SINCE
    assert req.body.have == 1
    replies = team.receive(out[0], 2.1)
    assert replies == []
    replies = pub.handle(req, 2.1)
    assert len(replies) == 1
    rep = Endpoint("zulu", KEY).open(replies[0])
    assert rep.reply and isinstance(rep.body, Delta) and rep.body.base == 1
    keyframe_size = len(pub.handle(_request(RequestMode.KEYFRAME, 0), 2.2)[0])
    assert len(replies[0]) < keyframe_size
    team.receive(replies[0], 2.2)
    assert _exact(_map(team), g2)


def _request(mode: RequestMode, have: int, epoch: int = 10) -> Message:
    return Message("bravo", 20, 99, 0, 0.0, Request("alpha", epoch, mode, have, bytes(8)))


def test_receiver_restart_recovers_with_a_keyframe(make_map: Callable[..., OccupancyGrid],
                                                   grow_map: Grow) -> None:
    a = Endpoint("alpha", KEY, epoch=10)
    pub = MapPublisher(a, CFG)
    first = TeamMaps(Endpoint("bravo", KEY, epoch=20), request_interval=0.0)
    grid = make_map(5)
    first.receive(pub.publish(grid, 0.0)[0], 0.0)
    restarted = TeamMaps(Endpoint("bravo", KEY, epoch=21), pub, request_interval=0.0)
    grid = grow_map(grid, 2, 2, 3)
    out = restarted.receive(pub.publish(grid, 1.0)[0], 1.0)
    assert restarted.rejected == {"gap": 1}
    blank = restarted.get("alpha")
    assert blank is not None and blank.map is None and not blank.synced
    req = Endpoint("zulu", KEY).open(out[0]).body
    assert isinstance(req, Request) and req.mode == RequestMode.KEYFRAME
    sender_team = TeamMaps(a, pub)
    replies = sender_team.receive(out[0], 1.1)
    assert [_kind(r) for r in replies] == [Kind.KEYFRAME]
    restarted.receive(replies[0], 1.2)
    assert _exact(_map(restarted), grid)


def test_sender_restart_is_a_new_epoch_and_the_last_map_is_kept(
        make_map: Callable[..., OccupancyGrid], grow_map: Grow) -> None:
    pub, team = _pair()
    old = make_map(6)
    team.receive(pub.publish(old, 0.0)[0], 0.0)
    team.receive(pub.publish(grow_map(old, 1, 1, 1), 1.0)[0], 1.0)
    kept = _map(team)
    pub2 = MapPublisher(Endpoint("alpha", KEY, epoch=11), CFG)
    new = make_map(7)
    pub2.publish(new, 2.0)
    delta = pub2.publish(grow_map(new, 2, 0, 2), 3.0)[0]
    out = team.receive(delta, 3.0)
    assert team.rejected["gap"] == 1
    assert _exact(_map(team), kept)
    req = Endpoint("zulu", KEY).open(out[0])
    # The map held is named by version and hash; the new run never had it: a keyframe.
    assert isinstance(req.body, Request) and req.body.mode == RequestMode.SINCE
    assert req.body.target_epoch == 11 and req.body.have == 2
    (reply,) = pub2.handle(req, 3.1)
    assert _kind(reply) == Kind.KEYFRAME
    team.receive(reply, 3.1)
    assert _exact(_map(team), grow_map(new, 2, 0, 2))
    state = team.get("alpha")
    assert state is not None and state.epoch == 11
    late_old = pub.publish(old, 4.0)[0]
    team.receive(late_old, 4.0)
    assert team.rejected["stale_epoch"] == 1


def test_partition_resync_asks_only_for_tiles_whose_hash_differs(
        make_map: Callable[..., OccupancyGrid]) -> None:
    cfg = StreamConfig(tile=16, codecs=("zstd-3",), keyframe_codecs=("zstd-3",),
                       keyframe_interval=0.0, history=1, digest_interval=5.0)
    pub, team = _pair(cfg)
    big = make_map(8, height=256, width=256)
    data = big.data.copy()
    rng = np.random.default_rng(0)
    data[rng.integers(0, 256, 3000), rng.integers(0, 256, 3000)] = 0
    big = big.with_data(data.copy())
    team.receive(pub.publish(big, 0.0, now=0.0)[0], 0.0)
    for t in range(1, 4):
        data[10 * t:10 * t + 5, 200:210] = 100
        pub.publish(big.with_data(data.copy()), float(t), now=float(t))
    latest = big.with_data(data.copy())
    assert pub.tick(5.0) == []
    digest = pub.tick(9.0)
    assert [_kind(d) for d in digest] == [Kind.DIGEST]
    out = team.receive(digest[0], 9.0)
    req = Endpoint("zulu", KEY).open(out[0]).body
    assert isinstance(req, Request) and req.mode == RequestMode.TILES
    assert {(i, j) for i, j in req.tiles.tolist()} == {(i, j) for i in (0, 1, 2)
                                                      for j in (12, 13)}
    reply = pub.handle(Endpoint("zulu", KEY).open(out[0]), 9.1)
    keyframe = pub.handle(_request(RequestMode.KEYFRAME, 0), 9.2)[0]
    team.receive(reply[0], 9.3)
    assert _exact(_map(team), latest)
    assert len(out[0]) == (23 + 16) + (6 + 1 + 1 + 1 + 8 + 1 + 1) + 6 * 2  # header+tag, body
    assert len(reply[0]) < len(keyframe) / 5


def test_late_joiner_gets_the_latest_map_whole(make_map: Callable[..., OccupancyGrid],
                                               grow_map: Grow) -> None:
    pub, _ = _pair(StreamConfig(tile=16, codecs=("zstd-3",), keyframe_codecs=("zstd-3",),
                                digest_interval=1.0))
    grid = make_map(9)
    for t in range(4):
        pub.publish(grid, float(t), now=float(t))
        grid = grow_map(grid, 1, 0, t)
    latest = pub.current
    assert latest is not None
    joiner = TeamMaps(Endpoint("charlie", KEY, epoch=1), request_interval=0.0)
    out = joiner.receive(pub.tick(10.0)[0], 10.0)
    req = Endpoint("zulu", KEY).open(out[0])
    assert isinstance(req.body, Request) and req.body.mode == RequestMode.KEYFRAME
    reply = pub.handle(req, 10.1)
    assert [_kind(r) for r in reply] == [Kind.KEYFRAME]
    joiner.receive(reply[0], 10.2)
    assert _exact(_map(joiner), latest)


def test_periodic_keyframes_and_poses(make_map: Callable[..., OccupancyGrid],
                                      grow_map: Grow) -> None:
    cfg = StreamConfig(tile=16, codecs=("zstd-3",), keyframe_codecs=("zstd-3",),
                       keyframe_every=2, keyframe_interval=0.0)
    pub, team = _pair(cfg)
    grid = make_map(10)
    kinds = []
    for t in range(7):
        msg = pub.publish(grid, float(t), Pose2(t, 0.0, 0.0))[0]
        kinds.append(_kind(msg))
        team.receive(msg, float(t))
        grid = grow_map(grid, 1, 1, t)
    assert kinds == [Kind.KEYFRAME, Kind.DELTA, Kind.DELTA] * 2 + [Kind.KEYFRAME]
    team.receive(pub.pose_message(Pose2(9.0, 1.0, 0.5), 7.5), 7.5)
    state = team.get("alpha")
    assert state is not None and state.pose is not None
    assert np.allclose(tuple(state.pose), (9.0, 1.0, 0.5), atol=1e-4)  # compact pose


def test_duplicate_reply_is_stale_and_harmless(make_map: Callable[..., OccupancyGrid]) -> None:
    pub, team = _pair()
    grid = make_map(11)
    team.receive(pub.publish(grid, 0.0)[0], 0.0)
    again = pub.handle(_request(RequestMode.KEYFRAME, 1), 0.5)[0]
    team.receive(again, 0.5)
    assert team.rejected == {"stale": 1}
    assert _exact(_map(team), grid)


@pytest.mark.parametrize("try_absolute", [False, True])
def test_xor_and_absolute_deltas_both_rebuild(make_map: Callable[..., OccupancyGrid],
                                              grow_map: Grow, try_absolute: bool) -> None:
    cfg = StreamConfig(tile=16, codecs=("zstd-3",), keyframe_codecs=("zstd-3",),
                       keyframe_interval=0.0, digest_interval=0.0, try_absolute=try_absolute)
    pub, team = _pair(cfg)
    g0 = make_map(12)
    team.receive(pub.publish(g0, 0.0)[0], 0.0)
    g1 = grow_map(g0, 5, 5, 1)
    data = pub.publish(g1, 1.0)[0]
    msg = Endpoint("zulu", KEY).open(data)
    assert isinstance(msg.body, Delta)
    assert try_absolute or msg.body.mode == DeltaMode.XOR
    team.receive(data, 1.0)
    assert _exact(_map(team), g1)
    tiles_req = Request("alpha", 10, RequestMode.TILES, 1, bytes(8), 2,
                        np.array([[0, 0], [1, 1]], np.int32))
    rep = pub.handle(Message("bravo", 20, 5, 0, 1.5, tiles_req), 1.5)[0]
    body = Endpoint("zulu", KEY).open(rep).body
    assert isinstance(body, Delta) and body.mode == DeltaMode.ABSOLUTE


def test_stream_config_is_validated() -> None:
    with pytest.raises(ConfigError):
        StreamConfig(tile=2)
    with pytest.raises(ConfigError):
        StreamConfig(codecs=("no-such-codec",))
    with pytest.raises(ConfigError):
        StreamConfig(hash_bytes=9)


def test_keyframe_body_carries_the_pose(make_map: Callable[..., OccupancyGrid]) -> None:
    pub, _ = _pair()
    msg = Endpoint("zulu", KEY).open(pub.publish(make_map(13), 0.0, Pose2(0.5, 0.25, 1.0))[0])
    assert isinstance(msg.body, Keyframe) and msg.body.pose == Pose2(0.5, 0.25, 1.0)


def test_repeated_requests_are_answered_once_per_interval(
        make_map: Callable[..., OccupancyGrid]) -> None:
    pub, _ = _pair()
    pub.publish(make_map(14), 0.0)
    req = _request(RequestMode.KEYFRAME, 0)
    assert len(pub.handle(req, 1.0)) == 1
    assert pub.handle(req, 1.2) == []
    assert len(pub.handle(req, 1.6)) == 1


def test_stream_config_from_config() -> None:
    cfg = StreamConfig.from_config({"tile": 16, "codecs": ["zstd-3", "lz4"],
                                    "digest_interval": 5})
    assert (cfg.tile, cfg.codecs, cfg.keyframe_codecs, cfg.digest_interval) == (
        16, ("zstd-3", "lz4"), ("zstd-3", "lz4"), 5.0)
    with pytest.raises(ConfigError, match="stream: unknown option"):
        StreamConfig.from_config({"tiles": 16})
    with pytest.raises(ConfigError, match="tile must be int"):
        StreamConfig.from_config({"tile": "big"})
    with pytest.raises(ConfigError, match="unknown"):
        StreamConfig.from_config({"codecs": ["nope"]})


def test_own_messages_are_ignored_not_rejected(make_map: Callable[..., OccupancyGrid]) -> None:
    a = Endpoint("alpha", KEY, epoch=10)
    pub = MapPublisher(a, CFG)
    team = TeamMaps(a, pub)
    assert team.receive(pub.publish(make_map(15), 0.0)[0], 0.0) == []
    assert team.ignored == {"own": 1} and not team.rejected and team.get("alpha") is None


def test_keyframe_interval_forces_keyframes(make_map: Callable[..., OccupancyGrid],
                                            grow_map: Grow) -> None:
    cfg = StreamConfig(tile=16, codecs=("zstd-3",), keyframe_interval=10.0)
    pub, team = _pair(cfg)
    grid = make_map(16)
    kinds = []
    for t in (0.0, 4.0, 9.0, 10.0, 15.0, 21.0):
        data = pub.publish(grid, t)[0]
        kinds.append(_kind(data))
        team.receive(data, t)
        assert _exact(_map(team), grid)
        grid = grow_map(grid, 1, 0, int(t))
    assert kinds == [Kind.KEYFRAME, Kind.DELTA, Kind.DELTA, Kind.KEYFRAME, Kind.DELTA,
                     Kind.KEYFRAME]


def test_summary_digest_repairs_a_lost_delta_with_the_delta_itself(
        make_map: Callable[..., OccupancyGrid], grow_map: Grow) -> None:
    """A summary digest (no tile hashes) costs tens of bytes; a receiver one version
    behind asks for the changes since its version and gets exactly the lost delta."""
    pub, team = _pair()
    grid = make_map(4)
    team.receive(pub.publish(grid, 0.0, now=0.0)[0], 0.0)
    grown = grow_map(grid, 1, 1, 3)
    pub.publish(grown, 1.0, now=1.0)  # lost
    summary = pub.digest(2.0, summary=True)
    full = pub.digest(2.0)
    assert len(summary) < len(full)
    body = Endpoint("zulu", KEY).open(summary).body
    assert getattr(body, "hash_bytes", None) == 0
    out = team.receive(summary, 2.0)
    req = Endpoint("zulu", KEY).open(out[0]).body
    assert isinstance(req, Request) and req.mode == RequestMode.SINCE and req.have == 1
    reply = pub.handle(Endpoint("zulu", KEY).open(out[0]), 2.1)
    assert _kind(reply[0]) == Kind.DELTA
    team.receive(reply[0], 2.2)
    assert _exact(_map(team), grown)
    assert team.receive(pub.digest(3.0, summary=True), 3.0) == []  # in sync: silence


def test_an_unanswered_repair_request_is_asked_again_with_a_doubling_gap(
        make_map: Callable[..., OccupancyGrid], grow_map: Grow) -> None:
    """The request (or its answer) lost too: the receiver asks again, 2, 4, 8 ... s later,
    the same request, until the answer arrives; then it is silent."""
    pub = MapPublisher(Endpoint("alpha", KEY, epoch=10), CFG)
    team = TeamMaps(Endpoint("bravo", KEY, epoch=20), request_interval=1.0)
    grid = make_map(4)
    team.receive(pub.publish(grid, 0.0, now=0.0)[0], 0.0)
    grown = grow_map(grid, 1, 1, 3)
    pub.publish(grown, 1.0, now=1.0)  # lost
    first = team.receive(pub.digest(2.0, summary=True), 10.0)   # its request: lost
    assert len(first) == 1
    tries = [t for t in np.arange(10.0, 100.0, 0.5) if team.retry(float(t))]
    assert tries[:4] == [12.0, 16.0, 24.0, 40.0]        # gaps 2, 4, 8, 16 (the cap)
    assert len(tries) == team.receivers["alpha"].retries  # then it gives up
    again = team.receive(pub.digest(101.0, summary=True), 101.0)
    req = Endpoint("zulu", KEY).open(again[0])
    assert isinstance(req.body, Request) and req.body.mode == RequestMode.SINCE
    retried = team.retry(103.0)
    assert len(retried) == 1
    body = Endpoint("zulu", KEY).open(retried[0]).body
    assert isinstance(body, Request)
    assert (body.target, body.mode, body.have) == (req.body.target, req.body.mode, req.body.have)
    team.receive(pub.handle(req, 103.1)[0], 103.2)   # answered
    assert _exact(_map(team), grown)
    assert team.retry(200.0) == []
