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

    def refresh(self) -> int:
        self.calls.append("refresh")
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


def test_a_refresh_that_waits_keeps_the_last_complete_map_until_it_completes() -> None:
    tree = FakeTree()
    results: queue.Queue[FusionResult] = queue.Queue()
    worker = FusionWorker(tree, None, results.put, refresh_after=0.01,  # type: ignore[arg-type]
                          rounds=FakeRounds(tree))
    worker.start()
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
    results: queue.Queue[FusionResult] = queue.Queue()
    rounds = AlwaysWaits(tree)
    worker = FusionWorker(tree, None, results.put, refresh_after=100.0,  # type: ignore[arg-type]
                          rounds=rounds)
    worker.start()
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
