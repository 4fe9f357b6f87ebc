"""Hardened wire: epochs that survive a clock set back, XOR range checks, resumed streams,
nothing unverified in the team's state, one status check."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from mrgs.errors import WireError
from mrgs.grid import OccupancyGrid
from mrgs.status import RobotStatus
from mrgs.wire import (
    Delta,
    DeltaMode,
    Endpoint,
    Kind,
    MapPublisher,
    Message,
    StatusBody,
    StreamConfig,
    TeamMaps,
    encode_message,
    new_epoch,
)
from mrgs.wire.delta import diff_tiles, encode_tiles
from mrgs.wire.team import read_status

KEY = b"test-team-key-0123456789"
CFG = StreamConfig(tile=16, codecs=("zstd-3",), keyframe_codecs=("zstd-3",),
                   keyframe_interval=0.0, digest_interval=0.0)
Grow = Callable[[OccupancyGrid, int, int, int], OccupancyGrid]


def _kind(data: bytes) -> Kind:
    return Endpoint("zulu", KEY).open(data).kind


# ---------------------------------------------------------------------- epochs


def test_epoch_grows_across_restarts_with_the_clock_set_back(tmp_path: Path) -> None:
    """A restart whose clock went back years still gets a larger epoch (state folder)."""
    state = tmp_path / "state"
    first = new_epoch(state, clock=lambda: 1.8e9)
    back = new_epoch(state, clock=lambda: 0.0)          # no RTC: 1970
    back_again = new_epoch(state, clock=lambda: 1.0e9)  # still before the first run
    assert first < back < back_again
    # Receivers accept the restarted robot's messages (a lower epoch is rejected for good).
    team = TeamMaps(Endpoint("bravo", KEY, epoch=1))
    for epoch in (first, back, back_again):
        team.receive(Endpoint("alpha", KEY, epoch=epoch).seal(1, 0.0, StatusBody(b"{}")))
    assert team.rejected.get("stale_epoch", 0) == 0


def test_epochs_without_a_state_folder_follow_the_clock_and_differ() -> None:
    a = new_epoch(None, clock=lambda: 100.0)
    b = new_epoch(None, clock=lambda: 100.0)
    assert a >> 24 == b >> 24 == 100
    assert new_epoch(None, clock=lambda: 101.0) > max(a, b)


def test_a_corrupt_epoch_file_falls_back_to_the_clock(tmp_path: Path) -> None:
    (tmp_path / "epoch").write_text("not a number")
    assert new_epoch(tmp_path, clock=lambda: 5.0) >> 24 == 5
    assert (tmp_path / "epoch").read_text().strip() == "5"


# ---------------------------------------------------------------------- XOR range


def test_a_signed_xor_delta_out_of_the_cell_range_is_rejected(
        make_map: Callable[..., OccupancyGrid]) -> None:
    """A key holder XORs cells to 127: rejected as bad_cells, the map held stays."""
    alpha = Endpoint("alpha", KEY, epoch=10)
    pub, team = MapPublisher(alpha, CFG), TeamMaps(Endpoint("bravo", KEY, epoch=20))
    grid = make_map(3)
    team.receive(pub.publish(grid, 0.0)[0], 0.0)
    held = pub.held()
    assert held is not None
    bad = np.array(grid.data)
    bad[5:9, 5:9] = 127                      # out of -1..100
    mask, new, old = diff_tiles(held.info, held.cells, held.info, bad)
    xor = np.bitwise_xor(new, old)
    name, payload = encode_tiles(xor, CFG.tile, ("zstd-3",))
    from mrgs.wire import map_hash

    delta = Delta(1, DeltaMode.XOR, None, map_hash(held.info, bad), name, payload, mask, xor)
    team.receive(alpha.seal(2, 1.0, delta), 1.0)
    assert team.rejected["bad_cells"] == 1
    state = team.get("alpha")
    assert state is not None and state.version == 1 and state.map is not None
    assert np.array_equal(state.map.data, grid.data)


# ---------------------------------------------------------------------- resume


def _resumed(pub: MapPublisher, epoch: int) -> MapPublisher:
    held = pub.held()
    assert held is not None and held.intact()
    again = MapPublisher(Endpoint("alpha", KEY, epoch=epoch), CFG)
    again.resume(held)
    return again


def test_a_resumed_publisher_sends_only_the_change_and_a_digest_confirms_the_map(
        make_map: Callable[..., OccupancyGrid], grow_map: Grow) -> None:
    pub = MapPublisher(Endpoint("alpha", KEY, epoch=10), CFG)
    team = TeamMaps(Endpoint("bravo", KEY, epoch=20), request_interval=0.0)
    grid = make_map(4)
    team.receive(pub.publish(grid, 0.0)[0], 0.0)
    again = _resumed(pub, epoch=11)
    (digest,) = again.tick(1.0)             # first tick after a resume: a digest
    assert _kind(digest) == Kind.DIGEST
    assert team.receive(digest, 1.0) == []  # the map held is confirmed, nothing asked
    state = team.get("alpha")
    assert state is not None and state.synced and state.epoch == 11 and state.version == 1
    grown = grow_map(grid, 2, 1, 5)
    (msg,) = again.publish(grown, 2.0)
    assert _kind(msg) == Kind.DELTA
    assert team.receive(msg, 2.0) == []
    state = team.get("alpha")
    assert state is not None and state.map is not None and state.version == 2
    assert np.array_equal(state.map.data, grown.data)


def test_a_receiver_holding_the_old_epoch_asks_by_hash_and_gets_a_delta(
        make_map: Callable[..., OccupancyGrid], grow_map: Grow) -> None:
    """The digest was lost: the delta of the new epoch applies on the map held."""
    pub = MapPublisher(Endpoint("alpha", KEY, epoch=10), CFG)
    team = TeamMaps(Endpoint("bravo", KEY, epoch=20), request_interval=0.0)
    grid = make_map(5)
    team.receive(pub.publish(grid, 0.0)[0], 0.0)
    team.receive(pub.publish(grow_map(grid, 1, 0, 1), 1.0)[0], 1.0)
    again = _resumed(pub, epoch=11)
    g2 = grow_map(grow_map(grid, 1, 0, 1), 0, 2, 2)
    again.publish(g2, 2.0)                   # lost
    g3 = grow_map(g2, 1, 1, 3)
    (late,) = again.publish(g3, 3.0)
    (req,) = team.receive(late, 3.0)         # a gap: asks since version 2, by hash
    (reply,) = again.handle(Endpoint("zulu", KEY).open(req), 3.1)
    assert _kind(reply) == Kind.DELTA
    team.receive(reply, 3.1)
    state = team.get("alpha")
    assert state is not None and state.map is not None and state.epoch == 11
    assert np.array_equal(state.map.data, g3.data)


def test_restored_teammate_map_keeps_syncing_by_deltas(
        make_map: Callable[..., OccupancyGrid], grow_map: Grow) -> None:
    """A restarted receiver restores the map it verified before; deltas apply at once."""
    pub = MapPublisher(Endpoint("alpha", KEY, epoch=10), CFG)
    first = TeamMaps(Endpoint("bravo", KEY, epoch=20))
    grid = make_map(6)
    first.receive(pub.publish(grid, 0.0)[0], 0.0)
    rx = first.receivers["alpha"]
    held = rx.held()
    assert held is not None and held.intact()
    restarted = TeamMaps(Endpoint("bravo", KEY, epoch=21))
    restarted.restore(held)
    grown = grow_map(grid, 1, 1, 7)
    (msg,) = pub.publish(grown, 1.0)
    assert _kind(msg) == Kind.DELTA and restarted.receive(msg, 1.0) == []
    state = restarted.get("alpha")
    assert state is not None and state.map is not None
    assert np.array_equal(state.map.data, grown.data)


# ---------------------------------------------------------------------- admission


def test_nothing_unsigned_creates_a_receiver_a_guard_window_or_a_reason(
        make_map: Callable[..., OccupancyGrid]) -> None:
    team = TeamMaps(Endpoint("bravo", KEY, epoch=20))
    forger = MapPublisher(Endpoint("ghost", b"another-key-0123456789"), CFG)
    grid = make_map(1)
    for i in range(300):
        team.receive(forger.publish(grid, float(i))[0])
        team.receive(bytes([i % 256]) * (i + 1))
    assert team.receivers == {}
    assert team.get("ghost") is None
    assert team._guard._w == {}
    assert len(team.rejected) <= team.rejected.max_reasons
    assert team.rejected.total() == 600


def test_rejection_reasons_are_a_bounded_table() -> None:
    team = TeamMaps(Endpoint("bravo", KEY))
    for i in range(1000):
        team.rejected.count(f"reason{i}")
    assert len(team.rejected) == team.rejected.max_reasons
    assert team.rejected.total() == 1000


# ---------------------------------------------------------------------- status


def _status_message(signer: str, about: str) -> Message:
    me = Endpoint(signer, KEY)
    body = StatusBody(RobotStatus(robot=about, mode="mapper").to_wire())
    return Endpoint("zulu", KEY).open(encode_message(
        Message(signer, me.epoch, 1, 0, 0.0, body), KEY))


def test_a_status_must_be_signed_by_the_robot_it_describes() -> None:
    assert read_status(_status_message("r1", "r1")).mode == "mapper"
    with pytest.raises(WireError) as info:
        read_status(_status_message("r1", "r2"))
    assert info.value.reason == "status_robot_mismatch"


def test_a_map_sealed_before_hundreds_of_poses_is_still_taken(
        make_map: Callable[..., OccupancyGrid]) -> None:
    """Maps wait in a sender lane while later-sealed poses and statuses go out first."""
    from mrgs.geometry import Pose2

    alpha = Endpoint("alpha", KEY, epoch=10)
    pub, team = MapPublisher(alpha, CFG), TeamMaps(Endpoint("bravo", KEY, epoch=20))
    (keyframe,) = pub.publish(make_map(2), 0.0)
    for i in range(500):
        team.receive(pub.pose_message(Pose2(0.0, 0.0, 0.0), float(i)))
    team.receive(keyframe)
    assert team.rejected.get("replay", 0) == 0
    state = team.get("alpha")
    assert state is not None and state.version == 1 and state.map is not None
