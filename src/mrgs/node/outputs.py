"""Files a robot writes to ``--out``: the complete map and the local maps it holds.

``<out>/complete.yaml`` (+ ``.pgm``, ``.png``) and ``<out>/maps/<robot>.yaml`` for every
robot's map the merge tree holds, rewritten only when its version changed, at most
every ``interval`` seconds (the latest result wins).
"""

from __future__ import annotations

import logging
import threading
import time
from pathlib import Path

from mrgs.errors import MrgsError
from mrgs.node.fusion_worker import FusionResult

__all__ = ["MapWriter"]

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
