"""Files a robot writes: the complete map and the local maps it holds, and its state.

``<out>/complete.yaml`` (+ ``.pgm``, ``.png``) and ``<out>/maps/<robot>.yaml`` for every
robot's map the merge tree holds, rewritten only when its version changed, at most
every ``interval`` seconds (the latest result wins) (:class:`MapWriter`); the maps a
restart reads back go to the state folder (:class:`~mrgs.node.store.StateStore`).
:class:`NodeFiles` does both for the node loop; a failed write is logged, never raised.
(``status.json`` is the status reporter's: :mod:`mrgs.node.report`.)
"""

from __future__ import annotations

import logging
import threading
import time
from pathlib import Path
from typing import TYPE_CHECKING

from mrgs.errors import MrgsError
from mrgs.node.book import StatusBook
from mrgs.node.fusion_worker import FusionResult
from mrgs.node.store import StateStore

if TYPE_CHECKING:
    from mrgs.node.stream import MapStream

__all__ = ["MapWriter", "NodeFiles"]

log = logging.getLogger(__name__)


class MapWriter:
    """Rate-limited writer of fusion results.

    Args:
        out: The robot's output folder.
        interval: Minimum seconds between two writes.
    """

    def __init__(self, out: Path, interval: float) -> None:
        self.out = out
        self.interval = interval
        self._lock = threading.Lock()
        self._pending: FusionResult | None = None
        self._last = -float("inf")
        self._written: dict[str, int] = {}

    def offer(self, res: FusionResult) -> None:
        """A new result to write (any thread; replaces one not yet written)."""
        with self._lock:
            self._pending = res

    def write(self, force: bool = False) -> str | None:
        """Write the pending result if due; returns the complete map's YAML path."""
        now = time.monotonic()
        with self._lock:
            res = self._pending
            if res is None or (not force and now - self._last < self.interval):
                return None
            self._pending = None
        from mrgs.io.mapfile import save_map
        from mrgs.io.render import save_png

        self._last = now
        (self.out / "maps").mkdir(parents=True, exist_ok=True)
        for robot, grid in res.grids.items():
            version = res.included.get(robot)
            if version is not None and self._written.get(robot) != version:
                save_map(grid, self.out / "maps" / f"{robot}.yaml")
                self._written[robot] = version
        path = str(save_map(res.complete.grid, self.out / "complete.yaml"))
        try:
            save_png(res.complete.grid, self.out / "complete.png")
        except MrgsError as exc:
            log.warning("complete map PNG not written: %s", exc)
        return path


class NodeFiles:
    """The node loop's file outputs: maps to ``out``, state to ``state_dir``.

    Args:
        out: The output folder (``None``: no map files).
        interval: Minimum seconds between two map writes.
        state_dir: The state folder (``None``: no state kept).
        book: Where the complete map's path is recorded once written.
    """

    def __init__(self, out: Path | None, interval: float, state_dir: Path | None,
                 book: StatusBook) -> None:
        self.out = out
        self.book = book
        self.writer = None if out is None else MapWriter(out, interval)
        self.store = None if state_dir is None else StateStore(state_dir)

    def write_maps(self, force: bool = False) -> None:
        """Write the latest fusion result if due (``force``: now)."""
        if self.writer is None:
            return
        try:
            path = self.writer.write(force)
        except (OSError, MrgsError) as exc:
            log.warning("maps not written to %s: %s", self.out, exc)
            return
        if path is not None:
            self.book.set_complete_path(path)

    def save_state(self, stream: MapStream) -> None:
        """Persist the maps ``stream`` holds (the unchanged ones skipped)."""
        if self.store is None:
            return
        try:
            stream.save(self.store)
        except OSError as exc:
            log.warning("state not saved to %s: %s", self.store.folder, exc)
