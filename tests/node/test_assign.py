"""Dividing global searches across the team (:mod:`mrgs.node.assign`)."""

from __future__ import annotations

from collections import Counter

import pytest
from hypothesis import given
from hypothesis import strategies as st

from mrgs.node.assign import Membership, owner, pair_key

IDS = st.from_regex(r"[A-Za-z0-9._:\-]{1,12}", fullmatch=True)


@given(st.lists(IDS, min_size=1, max_size=6), st.lists(IDS, min_size=1, max_size=6),
       st.sets(IDS, min_size=1, max_size=16), st.randoms())
def test_owner_is_deterministic_and_a_member(a: list[str], b: list[str], members: set[str],
                                              rnd: object) -> None:
    key = pair_key(sorted(a), sorted(b))
    order = sorted(members)
    shuffled = list(order)
    rnd.shuffle(shuffled)  # type: ignore[attr-defined]
    assert owner(key, order) == owner(key, shuffled) in members


def test_searches_are_balanced_across_members() -> None:
    robots = [f"robot{i}" for i in range(1, 9)]
    pairs = [pair_key([f"r{i}"], [f"r{j}"]) for i in range(60) for j in range(60) if i != j]
    load = Counter(owner(k, robots) for k in pairs)
    mean = len(pairs) / len(robots)
    assert set(load) == set(robots)
    assert all(0.85 * mean <= n <= 1.15 * mean for n in load.values()), load


def test_only_a_leaving_members_pairs_move() -> None:
    robots = [f"robot{i}" for i in range(1, 9)]
    pairs = [pair_key([f"r{i}"], [f"r{j}"]) for i in range(30) for j in range(30) if i != j]
    before = {k: owner(k, robots) for k in pairs}
    after = {k: owner(k, [r for r in robots if r != "robot3"]) for k in pairs}
    moved = {k for k in pairs if before[k] != after[k]}
    assert moved == {k for k in pairs if before[k] == "robot3"}
    assert len(moved) > 0


def test_pair_key_depends_on_the_sides_and_their_order() -> None:
    assert pair_key(["a"], ["b", "c"]) != pair_key(["a", "b"], ["c"])
    assert pair_key(["a"], ["b"]) != pair_key(["b"], ["a"])
    with pytest.raises(ValueError):
        owner(pair_key(["a"], ["b"]), [])


def test_membership_is_me_plus_teammates_heard_until_they_leave() -> None:
    m = Membership("robot2", max_members=2)
    assert m.members() == ("robot2",)
    assert m.heard("robot1") and not m.heard("robot1") and not m.heard("robot2")
    assert m.heard("robot3") and not m.heard("robot4")  # bounded: the table is full
    assert m.members() == ("robot1", "robot2", "robot3")
    key = pair_key(["robot1"], ["robot3"])
    first = m.owner(key)
    assert m.left(first) or first == "robot2"
    assert not m.left("robot9")
    assert "robot2" in m and "robot4" not in m
    if first != "robot2":
        assert m.owner(key) != first
