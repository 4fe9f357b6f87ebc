"""The fusion thread (:mod:`mrgs.node.fusion_worker`): which builds it shows."""

from __future__ import annotations

import queue
import threading
import time
from collections import Counter
from collections.abc import Callable
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

from mrgs.geometry import Pose2
from mrgs.grid import OccupancyGrid
from mrgs.node.fusion_worker import FusionResult, FusionWorker


class FakeTree:
    """Records the builds; history-dependent until a refresh has run."""

    def __init__(self) -> None:
        self.calls: list[str] = []
        self.tracked = True
        self.decision_count = 0
        self.robots = ("r0",)
        self.grid_ = OccupancyGrid(np.zeros((4, 4), np.int8), 0.1, Pose2())

    def update_many(self, maps: Any, versions: Any) -> int:
        self.calls.append("update")
        return 1

    def refresh(self, forget: bool = False) -> int:
        self.calls.append("refresh forget" if forget else "refresh")
        self.tracked = False
        return 0

    def retry(self, robots: Any, pure: bool = False) -> int:
        self.calls.append(f"retry pure={pure}")
        return 0

    def complete(self, ref: str) -> Any:
        return SimpleNamespace(transforms={"r0": Pose2()}, built_after=list(self.calls))

    def version(self, robot: str) -> int:
        return 1

    def grid(self, robot: str) -> OccupancyGrid:
        return self.grid_

    def decisions_since(self, count: int) -> list[Any]:
        return []


class FakeRounds:
    """Shared alignments whose refresh waits once for a teammate, then completes."""

    def __init__(self, tree: FakeTree) -> None:
        self.tree = tree
        self.on_change: Callable[[], None] | None = None
        self.counts: Counter[str] = Counter()
        self.deadline = 8.0
        self.resync = False

    def take_resync(self) -> bool:
        was, self.resync = self.resync, False
        return was

    def begin_round(self) -> None:
        pass

    def end_round(self) -> bool:
        return self.tree.calls[-1] == "refresh"   # the refresh's first build waits

    def waiting_robots(self) -> frozenset[str]:
        return frozenset({"r0"})

    def next_deadline(self) -> float | None:
        return time.monotonic()   # the waiting pair is due at once

    def speculate(self, interrupted: Callable[[], bool]) -> int:
        return 0


def started(tree: FakeTree, rounds: FakeRounds, refresh_after: float
            ) -> tuple[FusionWorker, queue.Queue[FusionResult]]:
    """A running worker over the fakes, and the queue of its results."""
    results: queue.Queue[FusionResult] = queue.Queue()
    worker = FusionWorker(tree, None, results.put,  # type: ignore[arg-type]
                          refresh_after=refresh_after, rounds=rounds)
    worker.start()
    return worker, results


def test_a_refresh_that_waits_keeps_the_last_complete_map_until_it_completes() -> None:
    tree = FakeTree()
    worker, results = started(tree, FakeRounds(tree), 0.01)
    try:
        worker.submit("r0", tree.grid_, 1)
        first = results.get(timeout=30)
        second = results.get(timeout=30)
    finally:
        worker.stop()
    assert first.complete.built_after == ["update"]  # type: ignore[attr-defined]
    # the refresh's waiting build was not shown; its completion (a pure retry) was
    assert second.complete.built_after == [  # type: ignore[attr-defined]
        "update", "refresh", "retry pure=True"]
    assert results.empty()


class SlowTree(FakeTree):
    """A build takes a second (as on a loaded machine)."""

    def update_many(self, maps: Any, versions: Any) -> int:
        threading.Event().wait(1.0)   # a build that takes a second
        return super().update_many(maps, versions)


class AlwaysWaits(FakeRounds):
    """Every build waits for teammates; only their results (pokes) build again."""

    def end_round(self) -> bool:
        return True

    def next_deadline(self) -> float | None:
        return time.monotonic() + 3600.0


def test_results_that_come_together_make_one_build_again() -> None:
    """Three results within the second the last build took: one build, not three."""
    tree = SlowTree()
    rounds = AlwaysWaits(tree)
    worker, results = started(tree, rounds, 100.0)
    try:
        worker.submit("r0", tree.grid_, 1)
        results.get(timeout=30)                  # the build (1 s) that waits
        assert rounds.on_change is not None
        paced = threading.Event()
        for _ in range(3):                       # teammates' results, 50 ms apart
            rounds.on_change()
            paced.wait(0.05)
        results.get(timeout=30)
        with pytest.raises(queue.Empty):         # no further build comes
            results.get(timeout=1.5)
    finally:
        worker.stop()
    assert tree.calls == ["update", "retry pure=False"]


class Settled(FakeRounds):
    """Nothing waits; an owner's differing result may ask for a resync."""

    def end_round(self) -> bool:
        return False


def test_an_owners_differing_result_makes_a_refresh_that_asks_every_pair_again() -> None:
    """A tree that depends on no history still builds again, forgetting its memoised
    alignments, when an owner's result replaces one it used (a duplicated search)."""
    tree = FakeTree()
    tree.tracked = False
    rounds = Settled(tree)
    worker, results = started(tree, rounds, 0.01)
    try:
        worker.submit("r0", tree.grid_, 1)
        results.get(timeout=30)
        with pytest.raises(queue.Empty):         # settled: no refresh
            results.get(timeout=0.5)
        rounds.resync = True
        assert rounds.on_change is not None
        rounds.on_change()
        second = results.get(timeout=30)
        with pytest.raises(queue.Empty):         # once
            results.get(timeout=0.5)
    finally:
        worker.stop()
    assert second.complete.built_after == ["update", "refresh forget"]  # type: ignore[attr-defined]
