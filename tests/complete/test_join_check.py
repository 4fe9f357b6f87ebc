"""A join of two components by one member pair, checked against the other member pairs."""

from __future__ import annotations

import math
from dataclasses import dataclass

import pytest

from mrgs.complete.join_check import contradiction, corroborated
from mrgs.complete.tree import MergeTree
from mrgs.complete.types import Component, Join, Leaf
from mrgs.geometry import Pose2
from mrgs.grid import OccupancyGrid

from .test_tree import (  # noqa: F401
    RES,
    FakeAlignment,
    Oracle,
    always_ok,
    leaves_only,
    make_team,
    world,
)


def _leaves(maps: dict[str, OccupancyGrid]) -> dict[str, Leaf]:
    return {r: Leaf(g, 1) for r, g in maps.items()}


def _component(members: list[str], truth: dict[str, Pose2],
               maps: dict[str, OccupancyGrid]) -> Component:
    ref = members[0]
    return Component(f"{ref}/map", {r: truth[ref].inverse() @ truth[r] for r in members},
                     maps[ref])


def _flip(g: OccupancyGrid, frame: Pose2 | None = None) -> Pose2:
    """180° about the centre of ``g`` (placed in some frame by ``frame``)."""
    half = Pose2(g.width * g.resolution / 2, g.height * g.resolution / 2)
    c = (frame if frame is not None else Pose2()) @ g.origin @ half
    return Pose2(c.x, c.y) @ Pose2(0.0, 0.0, math.pi) @ Pose2(-c.x, -c.y)


def test_the_right_join_passes_and_a_flipped_one_is_contradicted(
        world: OccupancyGrid) -> None:  # noqa: F811
    maps, truth = make_team(world, 4)
    leaves = _leaves(maps)
    a, b = _component(["r0", "r1"], truth, maps), _component(["r2", "r3"], truth, maps)
    right = truth["r0"].inverse() @ truth["r2"]
    assert contradiction(leaves, a, b, right, ("r0", "r2")) == ""
    # The pair (r1, r3) "aligned" 180° off about r3's map centre: the other pairs see it.
    wrong = right @ _flip(maps["r3"], b.members["r3"])
    why = contradiction(leaves, a, b, wrong, ("r1", "r3"))
    assert why.startswith("join by r1-r3 contradicted by the other members"), why


def test_a_lone_pair_has_nothing_to_contradict_it(world: OccupancyGrid) -> None:  # noqa: F811
    maps, truth = make_team(world, 2)
    leaves = _leaves(maps)
    a, b = _component(["r0"], truth, maps), _component(["r1"], truth, maps)
    wrong = truth["r0"].inverse() @ truth["r1"] @ _flip(maps["r1"])
    assert contradiction(leaves, a, b, wrong, ("r0", "r1")) == ""


def test_the_tree_skips_a_member_pair_whose_join_is_contradicted(
        world: OccupancyGrid) -> None:  # noqa: F811
    maps, truth = make_team(world, 4)
    oracle = Oracle(truth)

    def twin_of_r0_r2(x: OccupancyGrid, y: OccupancyGrid) -> FakeAlignment:
        got = oracle(x, y)
        names = {x.frame_id.split("/")[0], y.frame_id.split("/")[0]}
        if names == {"r0", "r2"}:  # the largest member pair is tried first: a wrong twin
            return FakeAlignment(got.transform @ _flip(y), True, 0.97, 0.6, "")
        return got

    tree = MergeTree(leaves_only(maps, twin_of_r0_r2), always_ok)
    tree.update_many(maps)
    result = tree.complete("r0")
    if result.unplaced:
        pytest.fail(f"unplaced {result.unplaced}")
    checks = [d for d in tree.decisions if d.source == "join-check"]
    assert checks and not any(d.accepted for d in checks)
    for robot, t in result.transforms.items():
        dt, dr = t.distance(truth["r0"].inverse() @ truth[robot])
        assert dt < 1e-6 and dr < 1e-6, robot


@dataclass(frozen=True)
class MarginAlignment(FakeAlignment):
    margin: float = 1.0


def _r2_r3_off(world: OccupancyGrid, wrong: float, right: float  # noqa: F811
               ) -> tuple[MergeTree, dict[str, Pose2]]:
    """A team of four whose pair r2-r3 aligns 3 m off with margin ``wrong`` and every
    other pair right with margin ``right``; mosaics never verify (member pairs decide)."""
    maps, truth = make_team(world, 4)
    oracle = Oracle(truth)

    def aligner(x: OccupancyGrid, y: OccupancyGrid) -> MarginAlignment:
        got = oracle(x, y)
        if {x.frame_id.split("/")[0], y.frame_id.split("/")[0]} == {"r2", "r3"}:
            return MarginAlignment(got.transform @ Pose2(3.0, 0.0, 0.0), True, 0.97, 0.6,
                                   "", wrong)
        return MarginAlignment(got.transform, True, 0.99, 0.5, "", right)

    tree = MergeTree(leaves_only(maps, aligner), always_ok)
    tree.update_many(maps)
    return tree, truth


def test_a_weak_join_contradicted_by_stronger_pairs_is_split(
        world: OccupancyGrid) -> None:  # noqa: F811
    """r2 and r3 meet alone first and are joined 3 m off with margin 0.55 (no third map
    can contradict it there); at the root every pair with r0 and r1 is right with margin
    1.0 and refused because it contradicts the wrong member. The weak join is split,
    each robot is placed by the strong pairs, and none is wrong."""
    tree, truth = _r2_r3_off(world, 0.55, 1.0)
    result = tree.complete("r0")
    assert result.unplaced == ()
    assert [d.source for d in tree.decisions].count("split") == 1
    for robot, t in result.transforms.items():
        dt, dr = t.distance(truth["r0"].inverse() @ truth[robot])
        assert dt < 1e-6 and dr < 1e-6, robot


def test_a_strong_join_is_not_split_by_weaker_evidence(
        world: OccupancyGrid) -> None:  # noqa: F811
    """The same team, but the wrong join comes with margin 1.0 and the right pairs 0.5:
    the join check refuses them and the first join stands (r2, r3 apart from r0, r1)."""
    tree, _ = _r2_r3_off(world, 1.0, 0.5)
    assert "split" not in [d.source for d in tree.decisions]
    assert sorted(sorted(c.members) for c in tree.components) == [["r0", "r1"], ["r2", "r3"]]


def test_a_join_that_a_cycle_confirms_is_not_split_by_one_refused_pair(
        world: OccupancyGrid) -> None:  # noqa: F811
    """r3 joins {r0, r1, r2} right with margin 0.5, and each of its three pairs across
    that join agrees on the robots' own maps (cycles confirm it). r4 maps r0's area
    again; its pairs come 3 m off with margin 0.9 (with r3: rejected), and the other
    members refuse them. The refused pair outscores the join's margin, but one
    contradicted pair is weaker evidence than a cycle of verified ones: nothing is
    split, and r4 stays apart (Seattle split 8 ways had this shape)."""
    maps, truth = make_team(world, 4)
    frame = Pose2(5.0, -7.0, 1.0)
    maps["r4"] = OccupancyGrid(maps["r0"].data, RES,
                               frame.inverse() @ truth["r0"] @ maps["r0"].origin, "r4/map")
    truth["r4"] = frame
    oracle = Oracle(truth)

    def aligner(x: OccupancyGrid, y: OccupancyGrid) -> MarginAlignment:
        got = oracle(x, y)
        names = {x.frame_id.split("/")[0], y.frame_id.split("/")[0]}
        if "r4" in names:
            off = Pose2(3.0, 0.0, 0.0)
            t = got.transform @ off if y.frame_id.startswith("r4") else off @ got.transform
            return MarginAlignment(t, "r3" not in names, 0.9, 0.5, "", 0.9)
        return MarginAlignment(got.transform, True, 0.99, 0.5, "",
                               0.5 if "r3" in names else 1.0)

    tree = MergeTree(leaves_only(maps, aligner), always_ok)
    tree.update_many(maps)
    sources = [d.source for d in tree.decisions]
    assert "join-check" in sources, "the wrong pairs must be refused for this test to bite"
    assert "split" not in sources
    assert sorted(sorted(c.members) for c in tree.components) == [
        ["r0", "r1", "r2", "r3"], ["r4"]]
    top = max(tree.components, key=lambda c: c.size)
    assert top.join is not None
    assert corroborated(_leaves(maps), top.members, top.join)


def test_a_join_no_second_pair_confirms_is_not_corroborated(
        world: OccupancyGrid) -> None:  # noqa: F811
    """Two lone robots joined by their own pair: nothing else can confirm it."""
    maps, truth = make_team(world, 2)
    a, b = _component(["r0"], truth, maps), _component(["r1"], truth, maps)
    members = {"r0": Pose2(), "r1": truth["r0"].inverse() @ truth["r1"]}
    assert not corroborated(_leaves(maps), members, Join(0.5, (a.part, b.part)))


def _ambiguous_across(world: OccupancyGrid, n: int, twin: bool  # noqa: F811
                      ) -> tuple[MergeTree, dict[str, Pose2], dict[str, OccupancyGrid]]:
    """A team whose pairs across {r0, r1} and {r2, r3} are rejected as ambiguous
    (margin 0.2), at the truth or (``twin``) 180° off about the second map's centre;
    the pairs within each side are right (margin 1.0); mosaics never verify."""
    maps, truth = make_team(world, n)
    oracle = Oracle(truth)
    left = {"r0", "r1"}

    def aligner(x: OccupancyGrid, y: OccupancyGrid) -> MarginAlignment:
        got = oracle(x, y)
        fx, fy = x.frame_id.split("/")[0], y.frame_id.split("/")[0]
        if (fx in left) == (fy in left):
            return MarginAlignment(got.transform, True, 0.99, 0.5, "", 1.0)
        t = got.transform @ _flip(y) if twin else got.transform
        return MarginAlignment(t, False, 0.98, 0.5, "ambiguous: margin 0.200", 0.2)

    tree = MergeTree(leaves_only(maps, aligner), always_ok)
    tree.update_many(maps)
    return tree, truth, maps


def test_an_ambiguous_join_that_a_cycle_confirms_places_the_team(
        world: OccupancyGrid) -> None:  # noqa: F811
    """Every pair across the two sides is right but ambiguous on its own. Under the
    join it proposes, the other cross pairs agree on the robots' own maps (a closed
    cycle), so the finished root takes it: one component, every robot right."""
    tree, truth, _ = _ambiguous_across(world, 4, twin=False)
    result = tree.complete("r0")
    assert result.unplaced == ()
    assert "cycle-confirmed" in [d.source for d in tree.decisions]
    for robot, t in result.transforms.items():
        dt, dr = t.distance(truth["r0"].inverse() @ truth[robot])
        assert dt < 1e-6 and dr < 1e-6, robot


def test_an_ambiguous_twin_is_not_confirmed(world: OccupancyGrid) -> None:  # noqa: F811
    """The same team, the ambiguous pairs all 180° off: the other pairs contradict
    each such join, and the two sides stay apart."""
    tree, _, _ = _ambiguous_across(world, 4, twin=True)
    assert "cycle-confirmed" not in [d.source for d in tree.decisions]
    assert sorted(sorted(c.members) for c in tree.components) == [["r0", "r1"], ["r2", "r3"]]


def test_an_ambiguous_lone_pair_is_not_confirmed(world: OccupancyGrid) -> None:  # noqa: F811
    """Two robots and one ambiguous pair: no second pair can close a cycle."""
    maps, truth = make_team(world, 2)
    oracle = Oracle(truth)

    def aligner(x: OccupancyGrid, y: OccupancyGrid) -> MarginAlignment:
        return MarginAlignment(oracle(x, y).transform, False, 0.98, 0.5, "ambiguous", 0.2)

    tree = MergeTree(aligner, always_ok)
    tree.update_many(maps)
    assert len(tree.components) == 2



def test_a_refused_placement_is_refused_again_when_more_members_would_dilute_it(
        world: OccupancyGrid) -> None:  # noqa: F811
    """r0-r2 aligns 180° off and r1 refuses that join. {r0, r1} then takes in r3, and
    the mosaic of the three places r2 at the same twin: r3's map does not see it, so the
    summed other pairs would pass it, but r0, r1 and r2 are placed exactly as in the
    refused join, which is the same contradiction. r2 stays apart."""
    maps, truth = make_team(world, 4)
    oracle = Oracle(truth)
    leaves = {id(g) for g in maps.values()}

    mosaics_with_r2: list[int] = []

    def aligner(x: OccupancyGrid, y: OccupancyGrid) -> FakeAlignment:
        names = frozenset(g.frame_id.split("/")[0] for g in (x, y))
        got = oracle(x, y)
        twin = FakeAlignment(got.transform @ _flip(y), True, 0.97, 0.6, "")
        if id(y) == id(maps["r2"]) and id(x) not in leaves:
            mosaics_with_r2.append(id(x))  # {r0, r1} rejects it; {r0, r1, r3}: the twin
            return twin if len(set(mosaics_with_r2)) > 1 else FakeAlignment(
                Pose2(), False, 0.5, 0.1, "no overlap")
        if names == {"r0", "r2"} and id(y) == id(maps["r2"]):
            return twin
        if id(x) in leaves and id(y) in leaves and names != {"r0", "r1"}:
            return FakeAlignment(Pose2(), False, 0.5, 0.1, "no overlap")
        if "r2" in names:
            return FakeAlignment(Pose2(), False, 0.5, 0.1, "no overlap")
        return got

    tree = MergeTree(aligner, always_ok)
    tree.update_many(maps)
    sources = [(d.source, d.reason) for d in tree.decisions]
    assert any(s == "join-check" and "contradicted" in r for s, r in sources), sources
    assert any(s == "join-check" and r.startswith("repeats") for s, r in sources), sources
    assert sorted(sorted(c.members) for c in tree.components) == [["r0", "r1", "r3"], ["r2"]]
