"""Teammates' poses to ROS 2 ``/tf`` at the pose rate, each stamped with its own time.

The complete map and the alignments (``/tf_static``) change only when a fusion does;
the robots move all the time. :class:`PeriodicTf` publishes ``<robot>/map ->
<robot>/base_link`` every ``1 / rate`` seconds for each robot whose pose is newer than
the one last published (tf2 rejects a repeated stamp on an edge as ``TF_REPEATED_DATA``),
with the stamp the pose was true at, so RViz and tf2 interpolate real motion.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable, Mapping

from mrgs.errors import MrgsError
from mrgs.io.rosmsg import StampedTransform
from mrgs.node.poses import StampedPose
from mrgs.ros2.publisher import Ros2MapPublisher

__all__ = ["PeriodicTf"]

log = logging.getLogger(__name__)


class PeriodicTf:
    """Publishes fresh poses from ``poses()`` on a thread (or call :meth:`tick`).

    Args:
        publisher: The ROS 2 publisher.
        poses: Robot id to its latest pose in its own map frame, with its stamp.
        rate: Publications per second.
        base_frame: The robot frame.
    """

    def __init__(self, publisher: Ros2MapPublisher,
                 poses: Callable[[], Mapping[str, StampedPose]], rate: float = 2.0,
                 base_frame: str = "base_link") -> None:
        self.publisher = publisher
        self.poses = poses
        self.period = 1.0 / rate if rate > 0 else 0.5
        self.base_frame = base_frame
        self._stamps: dict[str, float] = {}
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def tick(self) -> list[StampedTransform]:
        """Publish every pose newer than the last published one of its robot."""
        fresh = {r: p for r, p in self.poses().items()
                 if p.stamp > self._stamps.get(r, float("-inf"))}
        if not fresh:
            return []
        sent = self.publisher.publish_poses(
            {r: p.pose for r, p in fresh.items()}, base_frame=self.base_frame,
            stamps={r: p.stamp for r, p in fresh.items()})
        self._stamps.update({r: p.stamp for r, p in fresh.items()})
        return sent

    def _run(self) -> None:
        while not self._stop.wait(self.period):
            try:
                self.tick()
            except MrgsError as exc:
                log.warning("tf not published: %s", exc)

    def start(self) -> PeriodicTf:
        """Start the publishing thread."""
        if self._thread is None:
            self._thread = threading.Thread(target=self._run, name="mrgs-ros2-tf", daemon=True)
            self._thread.start()
        return self

    def close(self) -> None:
        """Stop the thread; idempotent."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(5.0)
            self._thread = None
