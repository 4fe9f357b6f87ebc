"""Catch-up queries to (re)joining teammates, a few at a time, off the node loop.

A liveliness join is not signed, so the name it carries is only a hint: it is queued
in a bounded, de-duplicated list (teammates already verified first), asked by a couple
of worker threads, and whatever comes back goes through the same signature check as
every other message. A flood of invented names costs a few timed-out queries, never a
thread per name.
"""

from __future__ import annotations

import logging
import threading
from collections import OrderedDict
from collections.abc import Callable

from mrgs.errors import MrgsError

__all__ = ["Puller"]

log = logging.getLogger(__name__)


class Puller:
    """Runs ``pull(robot)`` for wanted robots on ``workers`` threads.

    Args:
        pull: Asks one robot (blocking, bounded by its own timeout).
        known: Whether a robot is a verified teammate (asked first).
        workers: Worker threads.
        max_pending: Robots waiting at most (the oldest unknown name is forgotten).
    """

    def __init__(self, pull: Callable[[str], None], known: Callable[[str], bool],
                 workers: int = 2, max_pending: int = 64) -> None:
        self._pull = pull
        self._known = known
        self.max_pending = max_pending
        self._pending: OrderedDict[str, None] = OrderedDict()
        self._cond = threading.Condition()
        self._stop = False
        self._threads = [threading.Thread(target=self._run, name=f"mrgs-pull-{i}", daemon=True)
                         for i in range(workers)]
        for t in self._threads:
            t.start()

    def want(self, robot: str) -> None:
        """Queue a catch-up of ``robot`` (once, however often asked meanwhile)."""
        with self._cond:
            if robot in self._pending:
                return
            self._pending[robot] = None
            while len(self._pending) > self.max_pending:
                self._pending.popitem(last=False)
            self._cond.notify()

    def close(self) -> None:
        """Stop the workers (a query in flight ends with its timeout)."""
        with self._cond:
            self._stop = True
            self._pending.clear()
            self._cond.notify_all()

    def _take(self) -> str | None:
        with self._cond:
            self._cond.wait_for(lambda: self._pending or self._stop)
            if self._stop:
                return None
            robot = next((r for r in self._pending if self._known(r)), None)
            if robot is None:
                robot = next(iter(self._pending))
            del self._pending[robot]
            return robot

    def _run(self) -> None:
        while (robot := self._take()) is not None:
            try:
                self._pull(robot)
            except MrgsError as exc:
                log.info("pull from %s failed: %s", robot, exc)
