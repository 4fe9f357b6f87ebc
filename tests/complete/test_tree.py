"""Merge-tree structure, transform composition, robustness and order independence.

These tests drive the tree with a ground-truth aligner over crops of a real map, so that
the tree's own logic is checked exactly; ``tests/test_tree_real.py`` runs it with the real
map-fusion methods on real robot maps.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mrgs.complete.tree import MergeTree, fusion_bound
from mrgs.errors import FusionError
from mrgs.geometry import Pose2
from mrgs.grid import CellBounds, OccupancyGrid
from mrgs.io.mapfile import load_image_map

RES = 0.05


@dataclass(frozen=True)
class FakeAlignment:
    transform: Pose2
    accepted: bool
    acceptance: float
    overlap: float
    reason: str


@pytest.fixture(scope="module")
def world(request: pytest.FixtureRequest) -> OccupancyGrid:
    from mrgs.datasets import shared_data_dir

    root = shared_data_dir()
    path = None if root is None else root / "mrgs_multirobot/final_maps_pgm/intel_outer.pgm"
    if path is None or not Path(path).exists():
        pytest.skip("shared real data not found: set MRGS_DATA or provide ../shared/data")
    return load_image_map(path, RES, Pose2(-11.2, -24.0, 0.0))


def make_team(world: OccupancyGrid, n: int, seed: int = 0
              ) -> tuple[dict[str, OccupancyGrid], dict[str, Pose2]]:
    """n overlapping crops of the world map, each in its own random frame.

    Returns the robots' maps and, for each, the truth: robot frame -> world frame.
    """
    rng = np.random.default_rng(seed)
    h, w = world.shape
    maps: dict[str, OccupancyGrid] = {}
    truth: dict[str, Pose2] = {}
    cols = max(1, math.ceil(math.sqrt(n)))
    for i in range(n):
        r0 = int((i // cols) * h / (cols + 1))
        c0 = int((i % cols) * w / (cols + 1))
        crop = world.window(CellBounds(r0, r0 + int(2 * h / (cols + 1)), c0,
                                       c0 + int(2 * w / (cols + 1))))
        frame = Pose2(float(rng.uniform(-20, 20)), float(rng.uniform(-20, 20)),
                      float(rng.uniform(-math.pi, math.pi)))  # robot frame -> world frame
        robot = f"r{i}"
        maps[robot] = OccupancyGrid(crop.data, RES, frame.inverse() @ crop.origin,
                                    f"{robot}/map")
        truth[robot] = frame
    return maps, truth


class Oracle:
    """Aligns component grids by ground truth; rejects every pair involving ``bad``."""

    def __init__(self, truth: dict[str, Pose2], bad: frozenset[str] = frozenset(),
                 error: Pose2 | None = None) -> None:
        self.truth = truth
        self.bad = bad
        self.error = error
        self.calls = 0

    def __call__(self, a: OccupancyGrid, b: OccupancyGrid) -> FakeAlignment:
        self.calls += 1
        fa, fb = a.frame_id.split("/")[0], b.frame_id.split("/")[0]
        if fa in self.bad or fb in self.bad:
            return FakeAlignment(Pose2(), False, 0.3, 0.0, "no overlap")
        t = self.truth[fa].inverse() @ self.truth[fb]
        if self.error is not None:
            t = t @ self.error
        return FakeAlignment(t, True, 0.99, 0.5, "")


def leaves_only(maps: dict[str, OccupancyGrid],
                inner: Callable[[OccupancyGrid, OccupancyGrid], FakeAlignment],
                ) -> Callable[[OccupancyGrid, OccupancyGrid], FakeAlignment]:
    """An aligner that rejects every pair of mosaics (as if they disagreed) and asks
    ``inner`` about the robots' own maps."""
    leaves = {id(g) for g in maps.values()}

    def align(a: OccupancyGrid, b: OccupancyGrid) -> FakeAlignment:
        if id(a) not in leaves or id(b) not in leaves:
            return FakeAlignment(Pose2(), False, 0.95, 0.5, "acceptance 0.950 < 0.96")
        return inner(a, b)
    return align


def recording_tracker(accept: bool,
                      ) -> tuple[list[Pose2], Callable[[OccupancyGrid, OccupancyGrid, Pose2],
                                                        FakeAlignment]]:
    """A tracker that keeps each prior it is asked about and accepts it unchanged (or
    rejects it)."""
    calls: list[Pose2] = []

    def tracker(a: OccupancyGrid, b: OccupancyGrid, prior: Pose2) -> FakeAlignment:
        calls.append(prior)
        if accept:
            return FakeAlignment(prior, True, 0.97, 0.5, "")
        return FakeAlignment(prior, False, 0.5, 0.1, "acceptance 0.500 < 0.96")
    return calls, tracker


def always_ok(a: OccupancyGrid, b: OccupancyGrid, t: Pose2) -> tuple[float, float]:
    return (0.99, 0.5)


def assert_transforms_match(tree: MergeTree, truth: dict[str, Pose2], ref: str,
                            tol: float = 1e-6) -> None:
    result = tree.complete(ref)
    for robot, t in result.transforms.items():
        expected = truth[ref].inverse() @ truth[robot]
        dt, dr = t.distance(expected)
        assert dt < tol and dr < tol, (robot, t, expected)


@pytest.mark.parametrize("n", [3, 4, 6, 8])
def test_transforms_compose_through_the_tree(world: OccupancyGrid, n: int) -> None:
    maps, truth = make_team(world, n)
    tree = MergeTree(Oracle(truth), always_ok)
    tree.update_many(maps)
    for ref in (min(maps), max(maps)):
        assert_transforms_match(tree, truth, ref)
    assert tree.complete().unplaced == ()


def test_complete_map_rendered_from_originals(world: OccupancyGrid) -> None:
    maps, truth = make_team(world, 4)
    tree = MergeTree(Oracle(truth), always_ok)
    tree.update_many(maps)
    result = tree.complete("r0")
    # every wall cell of every robot is drawn: a wall of the complete map lies within half
    # a cell diagonal of its centre (the cell it falls in, or the one whose centre falls in it)
    out = result.grid
    reach = out.resolution * np.sqrt(0.5) * (1 + 1e-6)
    for robot, grid in maps.items():
        rows, cols = np.nonzero(grid.data == 100)
        pts = result.transforms[robot].apply(grid.cell_centers(rows, cols))
        cells = out.world_to_cell(pts)
        drawn = np.zeros(len(pts), bool)
        for dr in (-1, 0, 1):
            for dc in (-1, 0, 1):
                r, c = cells[:, 0] + dr, cells[:, 1] + dc
                near = np.linalg.norm(out.cell_centers(r, c) - pts, axis=1) <= reach
                drawn |= near & (out.data[r, c] == 100)
        assert drawn.all()


@pytest.mark.parametrize("n", [2, 3, 4, 5, 6, 7, 8, 12])
def test_fusions_per_update_bounded(world: OccupancyGrid, n: int) -> None:
    maps, truth = make_team(world, n, seed=n)
    tree = MergeTree(Oracle(truth), always_ok)
    tree.update_many(maps)
    assert tree.fusions_last_update == n - 1
    ids = sorted(maps)
    for robot in ids:
        tree.update(robot, maps[robot])
        # exactly one fusion per ancestor of the updated leaf: only what depends on it
        assert tree.fusions_last_update == _depth(ids, robot)
        assert tree.fusions_last_update < fusion_bound(n)
    assert tree.version("r0") == 1
    assert_transforms_match(tree, truth, "r0")


def _depth(ids: list[str], robot: str) -> int:
    """Depth of ``robot``'s leaf in the tree that splits sorted ids at (len + 1) // 2."""
    depth = 0
    while len(ids) > 1:
        mid = (len(ids) + 1) // 2
        ids = ids[:mid] if robot in ids[:mid] else ids[mid:]
        depth += 1
    return depth


def test_joining_robot_grows_tree_sideways(world: OccupancyGrid) -> None:
    maps, truth = make_team(world, 5)
    tree = MergeTree(Oracle(truth), always_ok)
    for i in range(4):
        tree.update(f"r{i}", maps[f"r{i}"])
    tree.update("r4", maps["r4"])
    assert tree.fusions_last_update <= fusion_bound(5)
    assert_transforms_match(tree, truth, "r0")


def test_rejected_robot_is_unplaced_and_contained(world: OccupancyGrid) -> None:
    maps, truth = make_team(world, 4)
    clean = MergeTree(Oracle(truth), always_ok)
    clean.update_many({r: g for r, g in maps.items() if r != "r2"})
    noise = np.random.default_rng(5).choice(np.array([-1, 0, 100], np.int8), (200, 200))
    maps["r2"] = OccupancyGrid(noise, RES, Pose2(), "r2/map")
    tree = MergeTree(Oracle(truth, bad=frozenset({"r2"})), always_ok)
    tree.update_many(maps)
    result = tree.complete("r0")
    assert result.unplaced == ("r2",)
    assert ("r2",) in result.components
    expected = clean.complete("r0")
    assert np.array_equal(result.grid.data, expected.grid.data)
    assert result.grid.origin == expected.grid.origin
    rejected = [d for d in tree.decisions if not d.accepted]
    assert rejected and all("r2" in d.left + d.right for d in rejected)


def test_last_good_transform_is_kept_and_can_be_replaced(world: OccupancyGrid) -> None:
    maps, truth = make_team(world, 2)
    oracle = Oracle(truth)
    tree = MergeTree(oracle, always_ok)
    tree.update_many(maps)
    oracle.bad = frozenset({"r1"})
    tree.update("r1", maps["r1"])
    result = tree.complete("r0")
    assert result.unplaced == ()
    assert tree.decisions[-1].source == "kept-last-good"
    assert_transforms_match(tree, truth, "r0")

    def failing(a: OccupancyGrid, b: OccupancyGrid, t: Pose2) -> tuple[float, float]:
        return (0.5, 0.1)

    strict = MergeTree(oracle, failing)
    oracle.bad = frozenset()
    strict.update_many(maps)
    oracle.bad = frozenset({"r1"})
    strict.update("r1", maps["r1"])
    assert strict.complete("r0").unplaced == ("r1",)
    oracle.bad = frozenset()
    strict.update("r1", maps["r1"])  # later evidence places it again
    assert strict.complete("r0").unplaced == ()


def test_wrong_accepted_alignment_is_replaced_by_later_evidence(world: OccupancyGrid) -> None:
    maps, truth = make_team(world, 3)
    oracle = Oracle(truth, error=Pose2(1.0, 0.0, 0.3))
    tree = MergeTree(oracle, always_ok)
    tree.update_many(maps)
    oracle.error = None
    for robot in sorted(maps):
        tree.update(robot, maps[robot])
    assert_transforms_match(tree, truth, "r1")


@settings(max_examples=12, deadline=None)
@given(st.permutations([f"r{i}" for i in range(5)]))
def test_order_independence(world: OccupancyGrid, order: list[str]) -> None:
    maps, truth = make_team(world, 5, seed=3)
    oracle = Oracle(truth, bad=frozenset({"r3"}))
    reference = MergeTree(oracle, always_ok)
    reference.update_many(maps)
    expected = reference.complete("r1")
    tree = MergeTree(oracle, always_ok)
    for robot in order:
        tree.update(robot, maps[robot], version=0)
    got = tree.complete("r1")
    assert got.unplaced == expected.unplaced
    assert np.array_equal(got.grid.data, expected.grid.data)
    for robot, t in expected.transforms.items():
        dt, dr = got.transforms[robot].distance(t)
        assert dt < 1e-9 and dr < 1e-9


def test_empty_tree_and_unknown_reference(world: OccupancyGrid) -> None:
    tree = MergeTree(Oracle({}), always_ok)
    with pytest.raises(FusionError, match="no maps"):
        tree.complete()
    maps, truth = make_team(world, 1)
    tree = MergeTree(Oracle(truth), always_ok)
    assert tree.update("r0", maps["r0"]) == 0
    with pytest.raises(FusionError, match="reference robot 'zz'"):
        tree.complete("zz")
    assert tree.complete().transforms == {"r0": Pose2()}


def test_remove_robot(world: OccupancyGrid) -> None:
    maps, truth = make_team(world, 3)
    tree = MergeTree(Oracle(truth), always_ok)
    tree.update_many(maps)
    tree.remove("r1")
    assert tree.robots == ("r0", "r2")
    assert set(tree.complete().transforms) == {"r0", "r2"}


def test_tracking_reverifies_instead_of_realigning(world: OccupancyGrid) -> None:
    maps, truth = make_team(world, 4)
    oracle = Oracle(truth)
    tree = MergeTree(oracle, always_ok, track_growth=1.25)
    tree.update_many(maps)
    calls = oracle.calls
    tree.update("r1", maps["r1"])  # same size: the earlier transforms still verify
    assert oracle.calls == calls
    assert tree.fusions_last_update == 0
    assert {d.source for d in tree.decisions_since(tree.decision_count - 2)} == {"tracked"}
    assert_transforms_match(tree, truth, "r0")
    grown = maps["r2"].with_data(np.pad(maps["r2"].data, 40, constant_values=0))
    tree.update("r2", grown)  # grown by more than 25%: aligned afresh
    assert oracle.calls > calls


def test_tracking_falls_back_to_alignment_when_score_fails(world: OccupancyGrid) -> None:
    maps, truth = make_team(world, 2)
    oracle = Oracle(truth)

    def failing(a: OccupancyGrid, b: OccupancyGrid, t: Pose2) -> tuple[float, float]:
        return (0.5, 0.1)

    tree = MergeTree(oracle, failing, track_growth=1.25)
    tree.update_many(maps)
    calls = oracle.calls
    tree.update("r1", maps["r1"])
    assert oracle.calls == calls + 1


def test_refresh_realigns_everything_once(world: OccupancyGrid) -> None:
    maps, truth = make_team(world, 3)
    oracle = Oracle(truth)
    tree = MergeTree(oracle, always_ok, track_growth=1.25)
    tree.update_many(maps)
    tree.update("r1", maps["r1"])
    assert tree.tracked
    calls = oracle.calls
    assert tree.refresh() == 2
    assert oracle.calls == calls + 2
    assert not tree.tracked
    assert_transforms_match(tree, truth, "r0")


def test_members_are_aligned_when_mosaics_disagree(world: OccupancyGrid) -> None:
    maps, truth = make_team(world, 4)
    tree = MergeTree(leaves_only(maps, Oracle(truth)), always_ok)
    tree.update_many(maps)
    assert tree.complete("r0").unplaced == ()
    assert any(d.source == "align-members" and d.accepted for d in tree.decisions)
    assert_transforms_match(tree, truth, "r0")


def test_member_pairs_are_tracked_when_the_mosaic_no_longer_verifies(
        world: OccupancyGrid) -> None:
    """A mosaic that fails tracking costs one ICP on the members, not a global search."""
    maps, truth = make_team(world, 4)
    oracle = Oracle(truth)
    leaves = {id(g) for g in maps.values()}

    def leaves_only(a: OccupancyGrid, b: OccupancyGrid, prior: Pose2) -> FakeAlignment:
        ok = id(a) in leaves and id(b) in leaves
        return FakeAlignment(prior, ok, 0.97 if ok else 0.95, 0.5,
                             "" if ok else "acceptance 0.950 < 0.96")

    tree = MergeTree(oracle, always_ok, track_growth=1.25, tracker=leaves_only)
    tree.update_many(maps)
    assert tree.trackings_total == 0 and tree.fusions_total == oracle.calls
    calls = oracle.calls
    tree.update("r3", maps["r3"])
    assert oracle.calls == calls, "no global alignment for an unchanged team"
    assert tree.fusions_last_update == 0
    tracked = tree.decisions_since(tree.decision_count - 4)
    # every tracker call is counted: failed mosaics (not logged) and member pairs
    assert tree.trackings_total >= sum(d.source.startswith("tracked") for d in tracked) > 0
    assert any(d.source == "tracked-members" and d.accepted
               for d in tree.decisions_since(tree.decision_count - 4))
    assert_transforms_match(tree, truth, "r0")


def test_a_failed_pair_is_retried_only_when_its_maps_have_grown(world: OccupancyGrid) -> None:
    maps, truth = make_team(world, 4)
    oracle = Oracle(truth, bad=frozenset({"r3"}))
    tree = MergeTree(oracle, always_ok, track_growth=1.25)
    tree.update_many(maps)
    assert tree.complete("r0").unplaced == ("r3",)
    calls = oracle.calls
    tree.update("r1", maps["r1"])  # unchanged evidence: nothing is retried
    tree.update("r3", maps["r3"])
    assert oracle.calls == calls
    assert tree.fusions_last_update == 0
    assert tree.tracked, "a skipped retry makes the result history-dependent"
    grown = maps["r3"].with_data(np.pad(maps["r3"].data, 40, constant_values=0))
    oracle.bad = frozenset()
    tree.update("r3", grown)  # new evidence: retried, and now placed
    assert oracle.calls > calls
    assert tree.complete("r0").unplaced == ()
    calls = oracle.calls
    oracle.bad = frozenset({"r2"})
    tree.refresh()  # a refresh retries everything, whatever the growth
    assert oracle.calls > calls


def test_a_global_alignment_is_computed_once_per_pair_of_grids(world: OccupancyGrid) -> None:
    maps, truth = make_team(world, 4)
    oracle = Oracle(truth)
    tree = MergeTree(oracle, always_ok)
    tree.update_many(maps)
    before = tree.complete("r0").transforms
    calls = oracle.calls
    assert tree.refresh() == 0, "the same grids: every alignment is reused"
    assert oracle.calls == calls
    assert tree.complete("r0").transforms == before
    tree.update("r2", maps["r2"])  # a new version of r2: only pairs with r2 are realigned
    assert 0 < oracle.calls - calls <= 2


def test_tracking_reuses_evidence_from_the_current_versions(world: OccupancyGrid) -> None:
    """An update of an unrelated robot does not send a tracked pair back to a global search."""
    maps, truth = make_team(world, 4)
    oracle = Oracle(truth, bad=frozenset({"r1"}))
    tree = MergeTree(oracle, always_ok, track_growth=1.25,
                     tracker=lambda a, b, t: FakeAlignment(t, True, 0.97, 0.5, ""))
    tree.update_many(maps)
    tree.update("r0", maps["r0"])  # r0's new version is tracked, not aligned
    calls = oracle.calls
    tree.update("r1", maps["r1"])  # the root join is redone: r0's pairs track again
    assert oracle.calls == calls
    assert tree.fusions_last_update == 0
    assert_transforms_match(tree, truth, "r0")


def test_a_rebuild_of_the_same_versions_does_not_track_again(world: OccupancyGrid) -> None:
    """A round built again (a teammate's alignment came) reuses the trackings of the
    same grids: the same transforms, no new tracker call."""
    maps, truth = make_team(world, 4)
    oracle = Oracle(truth)
    calls, tracker = recording_tracker(accept=True)
    tree = MergeTree(oracle, always_ok, track_growth=1.25, tracker=tracker)
    tree.update_many(maps)
    tree.update("r0", maps["r0"])      # a new version of r0: its path is tracked
    tracked = len(calls)
    assert tracked > 0 and tree.trackings_total == tracked
    before = tree.complete("r0").transforms
    tree.retry(["r0", "r1", "r2", "r3"])   # every node rebuilt over the same versions
    assert len(calls) == tracked, "the same grids were tracked again"
    assert tree.trackings_total == tracked
    assert tree.complete("r0").transforms == before
    tree.update("r0", maps["r0"])      # a newer version: tracked anew
    assert len(calls) > tracked
    assert_transforms_match(tree, truth, "r0")


def test_a_failed_tracking_is_reused_only_from_the_same_prior(world: OccupancyGrid) -> None:
    maps, truth = make_team(world, 2)
    oracle = Oracle(truth)
    calls, failing = recording_tracker(accept=False)
    tree = MergeTree(oracle, always_ok, track_growth=1.25, tracker=failing)
    tree.update_many(maps)
    tree.update("r1", maps["r1"])   # tracking fails, the global search places r1
    n = len(calls)
    assert n > 0 and tree.complete("r0").unplaced == ()
    tree.retry(["r1"])               # same grids, same prior: not tracked again
    assert len(calls) == n
    assert_transforms_match(tree, truth, "r0")


def test_a_left_component_apart_is_tried_against_what_the_left_took_in(
        world: OccupancyGrid) -> None:
    """r0 and r1 do not align on their own maps, but r1 aligns with the mosaic of r0,
    r2 and r3: the component r1, left apart below, is tried against it and placed."""
    maps, truth = make_team(world, 4)
    oracle = Oracle(truth)

    def aligner(a: OccupancyGrid, b: OccupancyGrid) -> FakeAlignment:
        if {id(a), id(b)} == {id(maps["r0"]), id(maps["r1"])}:
            return FakeAlignment(Pose2(), False, 0.5, 0.1, "no overlap")
        return oracle(a, b)

    tree = MergeTree(aligner, always_ok)
    tree.update_many(maps)
    result = tree.complete("r0")
    assert result.unplaced == ()
    assert_transforms_match(tree, truth, "r0")


def test_two_left_components_that_each_took_in_a_right_one_are_tried_together(
        world: OccupancyGrid) -> None:
    """Only r0-r2 and r1-r3 align on the robots' own maps, and of all mosaics only
    {r0, r2} with {r1, r3}. Both took in a right component at the root, and they are
    still tried against each other there: one component, every robot placed."""
    maps, truth = make_team(world, 4)
    oracle = Oracle(truth)
    leaves = {id(g) for g in maps.values()}
    pairs = {frozenset(p) for p in (("r0", "r2"), ("r1", "r3"))}

    def aligner(a: OccupancyGrid, b: OccupancyGrid) -> FakeAlignment:
        names = frozenset(g.frame_id.split("/")[0] for g in (a, b))
        if (id(a) in leaves or id(b) in leaves) and names not in pairs:
            return FakeAlignment(Pose2(), False, 0.5, 0.1, "no overlap")
        return oracle(a, b)

    tree = MergeTree(aligner, always_ok)
    tree.update_many(maps)
    assert tree.complete("r0").unplaced == ()
    assert_transforms_match(tree, truth, "r0")
