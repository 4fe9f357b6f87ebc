"""Shared alignments between merge trees (:mod:`mrgs.node.alignments`), with the real
global search and tracking on crops of a real map (Intel, outer run)."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from mrgs.complete.tree import MergeTree
from mrgs.fusion import align
from mrgs.fusion.track import track
from mrgs.geometry import Pose2
from mrgs.grid import CellBounds, OccupancyGrid
from mrgs.io.mapfile import load_image_map
from mrgs.node.alignments import AlignmentExchange, grids_hash
from mrgs.node.assign import pair_key
from mrgs.wire.alignment import Member, SharedAlignment
from mrgs.wire.compact import quantize

RES = 0.05


@pytest.fixture(scope="module")
def crops() -> tuple[dict[str, OccupancyGrid], dict[str, Pose2]]:
    """Two overlapping crops of the Intel map, each in its own frame, and the truth."""
    from mrgs.datasets import shared_data_dir

    root = shared_data_dir()
    path = None if root is None else root / "mrgs_multirobot/final_maps_pgm/intel_outer.pgm"
    if path is None or not Path(path).exists():
        pytest.skip("shared real data not found: set MRGS_DATA or provide ../shared/data")
    world = load_image_map(path, RES, Pose2(-11.2, -24.0, 0.0))
    h, w = world.shape
    maps, truth = {}, {}
    for robot, (c0, frame) in {"r0": (0, Pose2(3.0, -2.0, 0.4)),
                               "r1": (w // 3, Pose2(-5.0, 7.0, -1.1))}.items():
        crop = world.window(CellBounds(0, h, c0, c0 + 2 * w // 3))
        maps[robot] = OccupancyGrid(crop.data, RES, frame.inverse() @ crop.origin,
                                    f"{robot}/map")
        truth[robot] = frame
    return maps, truth


class Team:
    """Exchanges wired to each other as the node wires them to the transport."""

    def __init__(self, robots: list[str], clock: Callable[[], float] = lambda: 0.0) -> None:
        self.sent: list[tuple[str, SharedAlignment]] = []
        self.ex: dict[str, AlignmentExchange] = {}
        self.trees: dict[str, MergeTree] = {}
        self.rejected: dict[str, list[str]] = {r: [] for r in robots}
        for r in robots:
            ex = AlignmentExchange(r, align, track, publish=self._publisher(r),
                                   reject=self._rejects(r), deadline=5.0, clock=clock)
            self.ex[r] = ex
            self.trees[r] = MergeTree(ex, track_growth=1.25, tracker=ex.tracker())
        for r in robots:
            for q in robots:
                self.ex[r].membership.heard(q)
        self.deliver = True

    def _publisher(self, me: str) -> Callable[[SharedAlignment], None]:
        def publish(body: SharedAlignment) -> None:
            self.sent.append((me, body))
            if self.deliver:
                for r, ex in self.ex.items():
                    if r != me:
                        ex.received(me, body)
        return publish

    def _rejects(self, me: str) -> Callable[[str], None]:
        return self.rejected[me].append

    def build(self, robot: str, maps: dict[str, OccupancyGrid]) -> bool:
        """One round of ``robot``'s tree over ``maps``; True if a pair waits."""
        ex = self.ex[robot]
        ex.begin_round()
        for r, g in sorted(maps.items()):
            self.trees[robot].update(r, g, 1)
        return ex.end_round()


def owner_and_other(team: Team) -> tuple[str, str]:
    first = team.ex["r0"].membership.owner(pair_key(["r0"], ["r1"]))
    return first, "r1" if first == "r0" else "r0"


def assert_truth(tree: MergeTree, truth: dict[str, Pose2]) -> None:
    c = tree.complete("r0")
    want = truth["r0"].inverse() @ truth["r1"]
    shift, turn = c.transforms["r1"].distance(want)
    assert shift < 0.1 and turn < math.radians(1.0)


def test_a_teammate_tracks_the_owners_search_and_gets_its_exact_transform(
        crops: tuple[dict[str, OccupancyGrid], dict[str, Pose2]]) -> None:
    maps, truth = crops
    team = Team(["r0", "r1"])
    own, other = owner_and_other(team)
    assert not team.build(own, maps)
    assert team.ex[own].counts["global"] == 1 and len(team.sent) == 1
    assert not team.build(other, maps)
    assert team.ex[other].counts["global"] == 0
    assert team.ex[other].counts["shared_accepted"] == 1
    assert team.ex[other].counts["tracked"] >= 1
    a, b = (team.trees[r].complete("r0") for r in (own, other))
    assert a.transforms == b.transforms          # the same transform, bit for bit
    assert np.array_equal(a.grid.data, b.grid.data)
    assert_truth(team.trees[other], truth)
    # the quiet-time refresh gives the same result on both, without a new search
    for r in (own, other):
        team.ex[r].begin_round()
        team.trees[r].refresh()
        assert not team.ex[r].end_round()
    assert team.ex[own].counts["global"] + team.ex[other].counts["global"] == 1
    assert team.trees[own].complete("r0").transforms == team.trees[other].complete(
        "r0").transforms


def test_a_wrong_shared_alignment_is_rejected_and_searched_here(
        crops: tuple[dict[str, OccupancyGrid], dict[str, Pose2]]) -> None:
    maps, truth = crops
    team = Team(["r0", "r1"])
    own, other = owner_and_other(team)
    assert not team.build(own, maps)
    _, good = team.sent[0]
    wrong = replace(good, transform=good.transform @ Pose2(2.0, -1.5, 0.6))
    team.ex[other].received(own, wrong)   # signed by a teammate, but wrong
    assert not team.build(other, maps)
    assert team.rejected[other] == ["alignment_unverified"]
    assert team.ex[other].counts["global"] == 1   # it searched itself
    assert team.ex[other].counts["shared_accepted"] == 0
    assert_truth(team.trees[other], truth)


def test_a_pair_waits_for_its_silent_owner_then_is_searched_here(
        crops: tuple[dict[str, OccupancyGrid], dict[str, Pose2]]) -> None:
    maps, truth = crops
    now = [100.0]
    team = Team(["r0", "r1"], clock=lambda: now[0])
    _, other = owner_and_other(team)
    pokes: list[int] = []
    team.ex[other].on_change = lambda: pokes.append(1)
    assert team.build(other, maps)               # waits: the owner has not searched yet
    assert team.trees[other].complete("r0").unplaced == ("r1",)
    assert team.ex[other].counts["global"] == 0
    assert team.ex[other].next_deadline() == 105.0
    now[0] = 106.0                               # the owner stayed silent
    team.ex[other].begin_round()
    team.trees[other].retry(team.ex[other].waiting_robots())
    assert not team.ex[other].end_round()
    assert team.ex[other].counts["fallback"] == 1 and team.ex[other].counts["global"] == 1
    assert_truth(team.trees[other], truth)
    assert pokes == []


def test_a_busy_owner_is_waited_for_and_a_silent_one_is_not(
        crops: tuple[dict[str, OccupancyGrid], dict[str, Pose2]]) -> None:
    """With slow builds here the patience is long, but it is spent only while the owner
    keeps sending results: once it has sent none for a build's time, the pair is due."""
    maps, _ = crops
    now = [100.0]
    team = Team(["r0", "r1"], clock=lambda: now[0])
    own, other = owner_and_other(team)
    ex = team.ex[other]
    ex.begin_round()
    now[0] += 10.0                               # a 10 s build here: patience 30 s
    ex.end_round()
    assert ex.patience() == pytest.approx(30.0)
    assert team.build(other, maps)               # waits for the owner since 110
    assert ex.next_deadline() == pytest.approx(110.0 + 10.0)   # owner silent: one build
    body = SharedAlignment(b"\x01" * 8, (Member("r7", 1, 1),), (Member("r8", 1, 1),),
                           Pose2(), False, 0.0, 0.0, 0.0)
    now[0] = 118.0
    ex.received(own, body)                       # the owner is busy with other searches
    assert ex.next_deadline() == pytest.approx(118.0 + 10.0)
    now[0] = 133.0
    ex.received(own, body)
    assert ex.next_deadline() == pytest.approx(110.0 + 30.0)   # at most the patience


def test_a_pair_waiting_is_built_again_when_the_owners_result_comes(
        crops: tuple[dict[str, OccupancyGrid], dict[str, Pose2]]) -> None:
    maps, truth = crops
    team = Team(["r0", "r1"])
    own, other = owner_and_other(team)
    pokes: list[int] = []
    team.ex[other].on_change = lambda: pokes.append(1)
    assert team.build(other, maps)
    assert not team.build(own, maps)             # the owner searches and publishes
    assert pokes == [1]
    team.ex[other].begin_round()
    team.trees[other].retry(team.ex[other].waiting_robots())
    assert not team.ex[other].end_round()
    assert team.ex[other].counts["global"] == 0
    assert team.ex[other].counts["shared_accepted"] == 1
    assert_truth(team.trees[other], truth)


def test_when_the_owner_leaves_its_pairs_are_searched_by_the_others(
        crops: tuple[dict[str, OccupancyGrid], dict[str, Pose2]]) -> None:
    maps, truth = crops
    team = Team(["r0", "r1"])
    own, other = owner_and_other(team)
    assert team.build(other, maps)
    team.ex[other].left(own)
    team.ex[other].begin_round()
    team.trees[other].retry(team.ex[other].waiting_robots())
    assert not team.ex[other].end_round()
    assert team.ex[other].counts["global"] == 1 and team.ex[other].counts["fallback"] == 0
    assert_truth(team.trees[other], truth)


def test_grids_hash_is_the_grids_identity(
        crops: tuple[dict[str, OccupancyGrid], dict[str, Pose2]]) -> None:
    maps, _ = crops
    a, b = maps["r0"], maps["r1"]
    assert grids_hash(a, b) == grids_hash(OccupancyGrid(a.data.copy(), a.resolution,
                                                        a.origin), b)
    assert grids_hash(a, b) != grids_hash(b, a)
    moved = OccupancyGrid(a.data, a.resolution, a.origin @ Pose2(0.05, 0.0, 0.0))
    assert grids_hash(a, b) != grids_hash(moved, b)
    cells = a.data.copy()
    cells[0, 0] = 100 if cells[0, 0] != 100 else 0
    assert grids_hash(a, b) != grids_hash(OccupancyGrid(cells, a.resolution, a.origin), b)


def test_a_refresh_tracks_the_held_transform_before_a_global_search(
        crops: tuple[dict[str, OccupancyGrid], dict[str, Pose2]]) -> None:
    """New map versions, tracked live; the quiet-time refresh: the owner tracks the
    transform its tree holds and publishes it, the teammate verifies it, and both hold
    the same transform, bit for bit, without a second global search."""
    maps, truth = crops
    team = Team(["r0", "r1"])
    own, other = owner_and_other(team)
    for r in (own, other):
        assert not team.build(r, maps)
    assert sum(team.ex[r].counts["global"] for r in (own, other)) == 1
    for r in (own, other):            # version 2 of both maps: tracked, not searched
        team.ex[r].begin_round()
        team.trees[r].update_many(maps, {"r0": 2, "r1": 2})
        assert not team.ex[r].end_round()
    sent = len(team.sent)
    for r in (own, other):
        team.ex[r].begin_round()
        team.trees[r].refresh()
        assert not team.ex[r].end_round()
    assert team.ex[own].counts["refresh_tracked"] == 1
    assert len(team.sent) == sent + 1 and team.sent[-1][0] == own
    assert team.ex[other].counts["shared_accepted"] == 2
    assert sum(team.ex[r].counts["global"] for r in (own, other)) == 1
    a, b = (team.trees[r].complete("r0") for r in (own, other))
    assert a.transforms == b.transforms
    assert_truth(team.trees[own], truth)


def test_a_rebuild_reuses_the_tracking_of_a_teammates_transform(
        crops: tuple[dict[str, OccupancyGrid], dict[str, Pose2]]) -> None:
    """A teammate's alignment of other versions, tracked here once: a rebuild of the
    same grids does not track it again."""
    maps, truth = crops
    team = Team(["r0", "r1"])
    own, other = owner_and_other(team)
    assert not team.build(own, maps)          # the owner's search of version 1
    ex = team.ex[other]
    ex.begin_round()                          # version 2 here
    team.trees[other].update_many(maps, {"r0": 2, "r1": 2})
    assert not ex.end_round()
    before = team.trees[other].complete("r0").transforms
    ex.begin_round()                          # built again (as when a result comes)
    team.trees[other].retry(["r0", "r1"])
    assert not ex.end_round()
    assert team.trees[other].complete("r0").transforms == before
    assert ex.counts["shared_tracked"] == 1 and ex.counts["tracked"] == 1
    assert ex.counts["global"] == 0
    assert_truth(team.trees[other], truth)


def grown(g: OccupancyGrid, cells: int) -> OccupancyGrid:
    """``g`` with a border of free cells: the same world, more known cells."""
    res = g.resolution
    return OccupancyGrid(np.pad(g.data, cells, constant_values=0), res,
                         g.origin @ Pose2(-cells * res, -cells * res, 0.0), g.frame_id)


def test_a_live_pair_tracks_its_held_transform_rather_than_wait_for_the_owner(
        crops: tuple[dict[str, OccupancyGrid], dict[str, Pose2]]) -> None:
    maps, truth = crops
    now = [100.0]
    team = Team(["r0", "r1"], clock=lambda: now[0])
    team.deliver = False                      # the owner's results never come here
    _, other = owner_and_other(team)
    ex, tree = team.ex[other], team.trees[other]
    assert team.build(other, maps)            # waits for the owner, which stays silent
    now[0] = 106.0
    ex.begin_round()
    tree.retry(ex.waiting_robots())
    assert not ex.end_round()
    assert ex.counts["fallback"] == 1 and tree.complete("r0").unplaced == ()
    big = {r: grown(g, 60) for r, g in maps.items()}   # grown by more than 25 %
    ex.begin_round()
    tree.update_many(big, {"r0": 2, "r1": 2})
    assert not ex.end_round(), "a verified held transform: nothing waits"
    assert ex.counts["held_tracked"] == 1 and ex.counts["global"] == 1
    assert tree.tracked, "a refresh will replace it"
    assert_truth(tree, truth)


@pytest.fixture(scope="module")
def three(crops: tuple[dict[str, OccupancyGrid], dict[str, Pose2]]
          ) -> dict[str, OccupancyGrid]:
    """r0 and r1: the two halves of one crop (no overlap); r2: its middle (overlaps both)."""
    maps, _ = crops
    g = maps["r0"]
    h, w = g.shape
    return {"r0": g.window(CellBounds(0, h, 0, w // 2)),
            "r1": g.window(CellBounds(0, h, w // 2, w)),
            "r2": g.window(CellBounds(0, h, w // 4, 3 * w // 4))}


def test_pairs_blocked_behind_a_waiting_pair_are_searched_by_their_owner_meanwhile(
        three: dict[str, OccupancyGrid]) -> None:
    """r2's build waits for r0's search of (r0, r1), which blocks the top pairs (r0, r2)
    and (r1, r2); r2 owns both and searches them after the round instead of one round
    trip at a time. Its next build uses them without searching again, and the three
    trees end with the same complete map."""
    team = Team(["r0", "r1", "r2"])
    ex = team.ex["r2"]
    assert ex.membership.owner(pair_key(["r0"], ["r1"])) == "r0"
    assert {ex.membership.owner(pair_key([r], ["r2"])) for r in ("r0", "r1")} == {"r2"}
    assert team.build("r2", three)              # waits for r0's search of (r0, r1)
    assert ex.counts["global"] == 0
    assert ex.speculate(lambda: False) == 2     # the blocked pairs it owns
    assert ex.counts["speculative"] == 2 and ex.counts["published"] == 2
    assert ex.speculate(lambda: False) == 0     # nothing twice
    settle(team, {"r2"} | {r for r in ("r0", "r1") if team.build(r, three)}, pure=False)
    assert ex.counts["own_reused"] >= 1
    waiting = set()
    for r in ("r0", "r1", "r2"):                # the quiet-time refresh
        team.ex[r].begin_round()
        team.trees[r].refresh()
        if team.ex[r].end_round():
            waiting.add(r)
    settle(team, waiting, pure=True)
    results = [team.trees[r].complete("r0") for r in ("r0", "r1", "r2")]
    assert all(c.unplaced == () for c in results)
    assert results[0].transforms == results[1].transforms == results[2].transforms
    searches = sum(team.ex[r].counts["global"] for r in ("r0", "r1", "r2"))
    assert searches == len({body.grids for _, body in team.sent}), "each pair once"


def settle(team: Team, waiting: set[str], pure: bool) -> None:
    """Speculate, then build again (as the fusion worker does), until nothing waits."""
    for _ in range(5):
        for r in sorted(waiting):
            team.ex[r].speculate(lambda: False)
        again = set()
        for r in sorted(waiting):
            team.ex[r].begin_round()
            team.trees[r].retry(team.ex[r].waiting_robots(), pure)
            if team.ex[r].end_round():
                again.add(r)
        waiting = again
    assert not waiting


def test_speculation_stops_when_interrupted(three: dict[str, OccupancyGrid]) -> None:
    team = Team(["r0", "r1", "r2"])
    ex = team.ex["r2"]
    assert team.build("r2", three)
    assert ex.speculate(lambda: True) == 0      # a teammate's result came: build first
    assert ex.counts["global"] == 0


def test_patience_grows_with_the_builds_here() -> None:
    """Builds that take long here (a loaded machine) make the owner's wait longer."""
    now = [0.0]
    ex = AlignmentExchange("r0", align, track, deadline=5.0, clock=lambda: now[0])
    assert ex.patience() == 5.0
    ex.begin_round()
    now[0] += 1.0
    ex.end_round()
    assert ex.patience() == 5.0                 # a 1 s build: the deadline holds
    ex.begin_round()
    now[0] += 4.0
    ex.end_round()
    assert ex.patience() == pytest.approx(12.0)  # 3 x the longest recent build
    now[0] += 61.0                               # no build since: time alone does
    assert ex.patience() == pytest.approx(12.0)  # not shorten it (owners may be busy)
    ex.begin_round()                             # a fast build a minute later: the
    now[0] += 0.5                                # load has passed
    ex.end_round()
    assert ex.patience() == 5.0


def test_a_robots_pair_hashes_are_the_grids_hash_and_follow_the_cells(
        crops: tuple[dict[str, OccupancyGrid], dict[str, Pose2]]) -> None:
    """Remembered for read-only grids (as held and rendered); a writeable grid is hashed
    every time, so a change of its cells changes the hash."""
    from mrgs.node.alignments import _PairHashes

    maps, _ = crops
    a, b = maps["r0"], maps["r1"]
    hashes = _PairHashes()
    fa, b = (OccupancyGrid(g.data.copy(), g.resolution, g.origin) for g in (a, b))
    fa.data.setflags(write=False)
    b.data.setflags(write=False)
    assert hashes(fa, b) == grids_hash(fa, b) == hashes(fa, b)
    cells = a.data.copy()
    wa = OccupancyGrid(cells, a.resolution, a.origin)
    before = hashes(wa, b)
    cells[0, 0] = 100 if cells[0, 0] != 100 else 0
    assert hashes(wa, b) != before


def test_a_duplicated_search_gives_way_to_the_owners_result(
        crops: tuple[dict[str, OccupancyGrid], dict[str, Pose2]]) -> None:
    """A robot searched a pair its owner was slow on (a fallback), and the owner's result
    differs (its refresh tracked another held transform, say): the robot asks for a
    resync, and its refresh, every pair asked anew, gives the owner's transform bit for
    bit. A third robot's differing result neither replaces the owner's nor resyncs."""
    maps, truth = crops
    now = [100.0]
    team = Team(["r0", "r1", "r2"], clock=lambda: now[0])
    team.deliver = False
    own = team.ex["r0"].membership.owner(pair_key(["r0"], ["r1"]))
    other, third = (r for r in ("r0", "r1", "r2") if r != own)
    ex, tree = team.ex[other], team.trees[other]
    assert team.build(other, maps)            # waits for the silent owner...
    now[0] = 106.0
    ex.begin_round()
    tree.retry(ex.waiting_robots())           # ...and searches it itself
    assert not ex.end_round() and ex.counts["fallback"] == 1
    _, mine = team.sent[-1]
    theirs = replace(mine, transform=quantize(mine.transform @ Pose2(0.04, -0.03, 0.003)))
    stranger = replace(mine, transform=quantize(mine.transform @ Pose2(-0.05, 0.0, 0.0)))
    ex.received(third, stranger)              # not the owner: no resync
    assert not ex.resync
    ex.received(own, theirs)                  # the owner's result, a few cm away
    assert ex.resync and ex.counts["resync"] == 1
    ex.received(third, stranger)              # does not replace the owner's
    assert ex.take_resync() and not ex.resync
    ex.begin_round()
    tree.refresh(forget=True)
    assert not ex.end_round()
    assert tree.complete("r0").transforms["r1"] == theirs.transform
    assert_truth(tree, truth)
    assert not ex.resync                      # the owner's result is now the one used
