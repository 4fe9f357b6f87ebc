"""Every robot's trajectory, kept for the footprint filter of the complete map it writes.

:class:`Trail` keeps one robot's positions in its **own** map frame, as they arrived
(our source's poses; a teammate's pose messages and the poses its map messages carry),
thinned by distance (a point is kept when the robot moved more than ``spacing`` from the
last one kept; the footprint disc is ``2 * spacing`` wide, so the sampled polyline still
sweeps it) and bounded: when ``limit`` points are held, the spacing doubles and the
whole trail is thinned again, so memory stays flat on a long mission while the trail
still covers all of it (coarser, never cut short).

:func:`render_footprints` is the rendering step: each placed robot's trail composed
with its transform into the complete map, its own map, and
:func:`mrgs.complete.footprint.clear_footprints`. It returns a new result; the maps the merge
tree holds and the complete map it rendered are never changed.
"""

from __future__ import annotations

import math
import threading
from dataclasses import replace

import numpy as np

from mrgs.complete.footprint import FootprintResult, Teammate, clear_footprints
from mrgs.errors import ConfigError
from mrgs.geometry import FloatArray, Pose2
from mrgs.node.fusion_worker import FusionResult

__all__ = ["Trail", "Trails", "render_footprints"]


class Trail:
    """One robot's thinned, bounded trajectory (see the module docstring).

    Args:
        spacing: Smallest distance between two kept points, metres (> 0).
        limit: Most points held (>= 2).
    """

    def __init__(self, spacing: float, limit: int = 4000) -> None:
        if not (math.isfinite(spacing) and spacing > 0):
            raise ConfigError(f"trail spacing must be finite and > 0, got {spacing!r}")
        if limit < 2:
            raise ConfigError(f"trail limit must be >= 2, got {limit}")
        self.spacing = spacing
        self.limit = limit
        self._xy: list[tuple[float, float]] = []

    def __len__(self) -> int:
        return len(self._xy)

    def add(self, x: float, y: float) -> bool:
        """A new position; returns whether it was kept (non-finite ones never are)."""
        if not (math.isfinite(x) and math.isfinite(y)):
            return False
        if self._xy:
            lx, ly = self._xy[-1]
            if math.hypot(x - lx, y - ly) <= self.spacing:
                return False
        self._xy.append((x, y))
        if len(self._xy) > self.limit:
            self._thin()
        return True

    def _thin(self) -> None:
        """Double the spacing until the trail fits in half its limit (newest point kept)."""
        while len(self._xy) > self.limit // 2:
            self.spacing *= 2.0
            kept = [self._xy[0]]
            for x, y in self._xy[1:-1]:
                lx, ly = kept[-1]
                if math.hypot(x - lx, y - ly) > self.spacing:
                    kept.append((x, y))
            kept.append(self._xy[-1])
            self._xy = kept

    def points(self) -> FloatArray:
        """The kept positions, ``(N, 2)``, oldest first (a copy)."""
        return np.array(self._xy, dtype=np.float64).reshape(-1, 2)


class Trails:
    """Every robot's :class:`Trail` (thread-safe: the node loop adds, fusion reads).

    Args:
        radius: Footprint radius, metres; the trails' spacing is half of it
            (0: nothing is recorded).
        limit: Most points per robot.
        max_robots: Robots tracked (teammates beyond it are not; verified senders only).
    """

    def __init__(self, radius: float, limit: int = 4000, max_robots: int = 64) -> None:
        if not (math.isfinite(radius) and radius >= 0):
            raise ConfigError(f"footprint radius must be finite and >= 0, got {radius!r}")
        self.radius = radius
        self.limit = limit
        self.max_robots = max_robots
        self._trails: dict[str, Trail] = {}
        self._lock = threading.Lock()

    @property
    def enabled(self) -> bool:
        """Whether trails are recorded (a positive radius)."""
        return self.radius > 0

    def add(self, robot: str, pose: Pose2) -> None:
        """``robot`` was at ``pose`` in its own map frame."""
        if not self.enabled:
            return
        with self._lock:
            trail = self._trails.get(robot)
            if trail is None:
                if len(self._trails) >= self.max_robots:
                    return
                trail = self._trails[robot] = Trail(self.radius / 2.0, self.limit)
            trail.add(pose.x, pose.y)

    def points(self, robot: str) -> FloatArray:
        """``robot``'s trail in its own map frame, ``(N, 2)`` (empty when unknown)."""
        with self._lock:
            trail = self._trails.get(robot)
            return np.zeros((0, 2)) if trail is None else trail.points()

    def sizes(self) -> dict[str, int]:
        """Points held per robot."""
        with self._lock:
            return {r: len(t) for r, t in self._trails.items()}


def render_footprints(res: FusionResult, trails: Trails
                      ) -> tuple[FusionResult, FootprintResult | None]:
    """``res`` with every placed robot's footprint cleared from its complete map.

    Returns:
        The rendered result (``res`` itself when the filter is off or no placed robot
        has a trail) and the filter's counts (``None`` then).

    Raises:
        GeometryError: A malformed trajectory (cannot happen for trails).
    """
    if not trails.enabled:
        return res, None
    c = res.complete
    mates: dict[str, Teammate] = {}
    for robot, t in c.transforms.items():
        own, xy = res.grids.get(robot), trails.points(robot)
        if own is not None and len(xy):
            mates[robot] = Teammate(t.apply(xy), own, t)
    if not mates:
        return res, None
    fp = clear_footprints(c.grid, mates, trails.radius)
    return replace(res, complete=replace(c, grid=fp.grid)), fp
