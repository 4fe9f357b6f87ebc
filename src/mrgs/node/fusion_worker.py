"""The fusion thread: owns the merge tree, so that the network loop never waits on fusion.

Updates are coalesced: if a robot sends three maps while a fusion runs, only the newest
is merged next ("latest map wins", as for keyframes on the wire).
"""

from __future__ import annotations

import logging
import threading
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from functools import partial
from typing import Protocol

from mrgs.complete.tree import CompleteMap, FusionDecision, MergeTree
from mrgs.grid import OccupancyGrid

__all__ = ["FusionResult", "FusionWorker"]

log = logging.getLogger(__name__)

#: A build waits for more teammates' results after the first came, for as long as the
#: last build took, at most this many seconds (a 64-robot team on one machine got
#: thousands of results, and built again for each).
SETTLE_MAX = 1.0


@dataclass(frozen=True)
class FusionResult:
    """One new complete map, with what it includes."""

    complete: CompleteMap
    included: dict[str, int]          # robot -> map version in this complete map
    fusions: int                      # alignments this round needed
    decisions: list[FusionDecision]   # decisions made this round
    time: float                       # wall clock when it was ready
    grids: dict[str, OccupancyGrid]   # every robot's map the tree holds


class Rounds(Protocol):
    """What the worker needs of shared alignments (:mod:`mrgs.node.alignments`)."""

    on_change: Callable[[], None] | None
    counts: Counter[str]

    def begin_round(self) -> None: ...
    def end_round(self) -> bool: ...
    def waiting_robots(self) -> frozenset[str]: ...
    def next_deadline(self) -> float | None: ...
    def speculate(self, interrupted: Callable[[], bool]) -> int: ...
    def take_resync(self) -> bool: ...

    @property
    def resync(self) -> bool: ...

    @property
    def deadline(self) -> float: ...


class FusionWorker:
    """Runs :class:`MergeTree` updates on a background thread.

    Args:
        tree: The merge tree (used only from the worker thread once started).
        reference: The robot whose frame is the complete map's; ``None`` = lowest id.
        on_result: Called on the worker thread with every new :class:`FusionResult`.
        refresh_after: Quiet seconds before a refresh with full alignments.
        rounds: Shared alignments: a build whose pairs wait for teammates is built again
            when one of their alignments arrives or a deadline passes; meanwhile the
            pairs this robot owns that the build left blocked are searched.
    """

    def __init__(self, tree: MergeTree, reference: str | None,
                 on_result: Callable[[FusionResult], None], refresh_after: float = 3.0,
                 rounds: Rounds | None = None) -> None:
        self._tree = tree
        self._reference = reference
        self._on_result = on_result
        self._refresh_after = refresh_after
        self._pending: dict[str, tuple[OccupancyGrid, int] | None] = {}
        self._cond = threading.Condition()
        self._stop = False
        self._busy = False
        self._rounds = rounds
        self._waiting = False   # the last build left pairs waiting for teammates
        self._pure = False      # the last build was a refresh
        self._poked = False
        self._poked_at = 0.0    # when the first result since the last build came
        self._last_wall = 0.0   # seconds the last build took
        self._shown = False     # a complete map has been handed on
        if rounds is not None:
            rounds.on_change = self.poke
        self._thread = threading.Thread(target=self._run, name="mrgs-fusion", daemon=True)

    def start(self) -> None:
        """Start the worker thread."""
        self._thread.start()

    def submit(self, robot: str, grid: OccupancyGrid, version: int) -> None:
        """Queue a robot's new map (replacing any queued older one)."""
        with self._cond:
            self._pending[robot] = (grid, version)
            self._cond.notify()

    def poke(self) -> None:
        """Something a waiting build needs arrived: build again soon (any thread)."""
        with self._cond:
            if not self._poked:
                self._poked, self._poked_at = True, time.monotonic()
            self._cond.notify()

    def remove(self, robot: str) -> None:
        """Queue the removal of a robot's map."""
        with self._cond:
            self._pending[robot] = None
            self._cond.notify()

    def alignment_counts(self) -> dict[str, int]:
        """Global searches, trackings and shared alignments counted (``{}``: none kept)."""
        return {} if self._rounds is None else dict(self._rounds.counts)

    @property
    def fusions_total(self) -> int:
        """Alignments computed so far."""
        return self._tree.fusions_total

    @property
    def trackings_total(self) -> int:
        """Known transforms tracked (refined and verified) so far."""
        return self._tree.trackings_total

    def idle(self) -> bool:
        """True when nothing is queued or running."""
        with self._cond:
            return not self._pending and not self._busy

    def waiting(self) -> bool:
        """True when the last build left pairs waiting for a teammate's search."""
        with self._cond:
            return self._waiting

    def wait_idle(self, timeout: float) -> bool:
        """Wait until :meth:`idle`; False on timeout."""
        deadline = time.monotonic() + timeout
        with self._cond:
            while self._pending or self._busy:
                left = deadline - time.monotonic()
                if left <= 0:
                    return False
                self._cond.wait(left)
            return True

    def stop(self, timeout: float = 10.0) -> None:
        """Stop the thread (after the fusion in progress)."""
        with self._cond:
            self._stop = True
            self._cond.notify_all()
        if self._thread.is_alive():
            self._thread.join(timeout)

    def _idle_task(self) -> tuple[str | None, float | None]:
        """What to do while no map is queued, and after how many seconds (lock held)."""
        if self._waiting and self._rounds is not None:
            if self._poked:   # results come in bursts: one build for those of a moment
                settle = min(SETTLE_MAX, self._last_wall)
                return "retry", max(0.0, self._poked_at + settle - time.monotonic())
            due = self._rounds.next_deadline()
            if due is None:  # the pair's result came between rounds: never wait forever
                return "retry", self._rounds.deadline
            left = max(0.0, due - time.monotonic())
            if left > 0.0:   # look again then: the due time moves (a busy owner's results)
                return "recheck", min(left, self._rounds.deadline)
            return "retry", 0.0
        resync = self._rounds is not None and self._rounds.resync
        if (self._tree.tracked or resync) and self._refresh_after > 0:
            return "refresh", self._refresh_after
        return None, None

    def _run(self) -> None:
        while True:
            with self._cond:
                task: str | None = None
                while not self._pending and not self._stop:
                    task, timeout = self._idle_task()
                    if task is not None and timeout == 0.0:
                        break
                    if not self._cond.wait(timeout) and task not in (None, "recheck"):
                        break  # quiet for long enough: run the task
                    task = None
                if self._stop:
                    return
                batch, self._pending = self._pending, {}
                self._poked = False
                self._busy = True
            try:
                if batch:
                    self._round(partial(self._apply, batch), pure=False)
                elif task == "retry":
                    self._round(self._retry, self._pure)
                elif task == "refresh":
                    self._round(self._refresh, pure=True)
            except Exception:
                log.exception("fusion round failed; keeping the last complete map")
            finally:
                with self._cond:
                    self._busy = False
                    self._cond.notify_all()

    def _round(self, build: Callable[[], int], pure: bool) -> None:
        """One build of the tree, telling the shared alignments where it begins and ends.

        A pure round (a refresh) that leaves pairs waiting for teammates is not shown:
        its components wait apart, so the last complete map stays until it completes.
        """
        self._pure = pure
        before = self._tree.decision_count
        start = time.monotonic()
        if self._rounds is not None:
            self._rounds.begin_round()
        try:
            fusions = build()
        finally:
            waiting = self._rounds is not None and self._rounds.end_round()
            with self._cond:
                self._waiting = waiting
                self._last_wall = time.monotonic() - start
        if not (pure and waiting and self._shown):
            self._emit(fusions, before)
        if waiting and self._rounds is not None:   # owned pairs the build left blocked
            self._rounds.speculate(self._interrupted)

    def _interrupted(self) -> bool:
        """A map, a teammate's result or a stop came: speculative searches wait."""
        with self._cond:
            return bool(self._pending) or self._poked or self._stop

    def _refresh(self) -> int:
        """The stream has been quiet: recompute with full alignments (order independent),
        every pair asked anew if an owner's result replaced one used here."""
        return self._tree.refresh(self._rounds is not None and self._rounds.take_resync())

    def _retry(self) -> int:
        """A teammate's alignment came (or a deadline passed): build again, same mode."""
        robots = frozenset() if self._rounds is None else self._rounds.waiting_robots()
        return self._tree.retry(robots, self._pure)

    def _apply(self, batch: dict[str, tuple[OccupancyGrid, int] | None]) -> int:
        fusions = 0
        for robot in sorted(r for r, item in batch.items() if item is None):
            fusions += self._tree.remove(robot)
        maps = {r: item for r, item in sorted(batch.items()) if item is not None}
        if maps:   # one build for the whole batch: shared nodes are fused once
            fusions += self._tree.update_many({r: g for r, (g, _) in maps.items()},
                                              {r: v for r, (_, v) in maps.items()})
        return fusions

    def _emit(self, fusions: int, before: int) -> None:
        robots = self._tree.robots
        if not robots:
            return
        ref = self._reference if self._reference in robots else robots[0]
        complete = self._tree.complete(ref)
        included = {r: v for r in complete.transforms
                    if (v := self._tree.version(r)) is not None}
        new = self._tree.decisions_since(before)
        self._shown = True
        grids = {r: g for r in robots if (g := self._tree.grid(r)) is not None}
        self._on_result(FusionResult(complete, included, fusions, new, time.time(), grids))
