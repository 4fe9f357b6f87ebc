"""The map views of the dashboard: a robot's own map, and the complete map as it sees it.

The complete map "as seen by robot R" is rendered from the local maps the dashboard holds
and R's reported transforms (``status.complete.transforms``, robot map -> complete map)
by the one renderer (:func:`mrgs.complete.mosaic.render_mosaic`, incrementally through
:class:`~mrgs.dashboard.compose.LayerComposer`), and cached by R and the maps used. When
some placed robot's local map is missing, R's own complete map (if a source supplied one)
is used instead.
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, NamedTuple

from mrgs.dashboard.compose import LayerComposer
from mrgs.dashboard.records import RobotRecord, pose_of
from mrgs.errors import ConfigError, MrgsError
from mrgs.geometry import Pose2
from mrgs.grid import OccupancyGrid

__all__ = ["MapMarker", "MapView", "MapViews", "ViewKey"]

#: ``("complete", R)``: the complete map as seen by R; ``("local", R)``: R's own map.
ViewKey = tuple[str, str]

_Item = tuple[str, int, OccupancyGrid, Pose2]


@dataclass(frozen=True)
class MapMarker:
    """A robot drawn on a map view: pose in the view's world frame."""

    robot: str
    pose: Pose2


@dataclass(frozen=True)
class MapView:
    """A map to show and the robots on it.

    Attributes:
        key: The view.
        grid: The map.
        markers: Robots placed on it.
        versions: ``(robot, map version)`` of every map it was drawn from.
        missing: Placed robots whose local map this dashboard does not hold.
        source: ``"mosaic"`` (rendered here), ``"complete"`` (the robot's own file) or
            ``"local"``.
    """

    key: ViewKey
    grid: OccupancyGrid
    markers: tuple[MapMarker, ...]
    versions: tuple[tuple[str, int], ...]
    missing: tuple[str, ...] = ()
    source: str = "mosaic"


class _Plan(NamedTuple):
    """What a complete view is drawn from, and the cache key of that."""

    key: tuple[Any, ...]
    items: list[_Item]
    versions: tuple[tuple[str, int], ...]
    missing: tuple[str, ...]


class MapViews:
    """Draws and caches the views of the robots in ``robots`` (read under ``lock``).

    Args:
        robots: The dashboard's robot records (shared, not copied).
        lock: The lock guarding ``robots``; rendering happens outside it.
        cache_size: Rendered complete maps kept.
    """

    def __init__(self, robots: Mapping[str, RobotRecord], lock: threading.Condition,
                 cache_size: int) -> None:
        self._robots = robots
        self._lock = lock
        self._cache: OrderedDict[tuple[Any, ...], MapView] = OrderedDict()
        self._cache_size = cache_size
        self._composer = LayerComposer()
        self._compose_lock = threading.Lock()

    def keys(self) -> list[ViewKey]:
        """The views that can be drawn now: complete views first, then local ones."""
        with self._lock:
            robots = sorted(self._robots.items())
            out: list[ViewKey] = [
                ("complete", name) for name, r in robots
                if r.complete is not None
                or (r.status is not None and r.status.complete is not None)]
            return out + [("local", name) for name, r in robots if r.local is not None]

    def view(self, key: ViewKey) -> MapView | None:
        """The map of view ``key`` with robot markers, or ``None`` if it cannot be drawn.

        Raises:
            ConfigError: ``key`` is not a ``("complete" | "local", robot)`` pair.
        """
        kind, robot = key
        if kind not in ("complete", "local"):
            raise ConfigError(f"unknown map view {kind!r}: expected 'complete' or 'local'")
        with self._lock:
            r = self._robots.get(robot)
            if r is None:
                return None
            if kind == "local":
                return _local_view(robot, r)
            plan = self._plan(robot, r)
            if plan is None:
                return None
            markers = self._markers(r)
            cached = self._cache.get(plan.key)
            if cached is not None:
                self._cache.move_to_end(plan.key)
                return MapView(key, cached.grid, markers, cached.versions, cached.missing,
                               cached.source)
            fallback = (r.complete, r.complete_version)
        view = self._draw(key, plan, markers, fallback)
        if view is not None:
            with self._lock:
                self._cache[plan.key] = view
                while len(self._cache) > self._cache_size:
                    self._cache.popitem(last=False)
        return view

    def _draw(self, key: ViewKey, plan: _Plan, markers: tuple[MapMarker, ...],
              fallback: tuple[OccupancyGrid | None, int | None]) -> MapView | None:
        """Render a complete view (outside the state lock), or use the robot's own map."""
        grid, version = fallback
        if grid is not None and version is not None and (plan.missing or not plan.items):
            return MapView(key, grid, markers, ((key[1], version),), plan.missing, "complete")
        if not plan.items:
            return None
        try:
            with self._compose_lock:
                mosaic = self._composer.render(plan.items, frame_id=f"{key[1]}/complete")
        except MrgsError:
            return None
        return MapView(key, mosaic, markers, plan.versions, plan.missing, "mosaic")

    def _plan(self, robot: str, r: RobotRecord) -> _Plan | None:
        transforms = _transforms(r)
        if not transforms and r.complete is None:
            return None
        items: list[_Item] = []
        versions: list[tuple[str, int]] = []
        missing: list[str] = []
        for other in sorted(transforms):
            o = self._robots.get(other)
            if o is None or o.local is None or o.local_version is None:
                missing.append(other)
                continue
            items.append((other, o.local_rev, o.local, transforms[other]))
            versions.append((other, o.local_version))
        key = ("complete", robot, tuple((n, v) for n, v, _, _ in items), tuple(sorted(
            (k, tuple(v)) for k, v in transforms.items())), tuple(missing), r.complete_version)
        return _Plan(key, items, tuple(versions), tuple(missing))

    def _markers(self, r: RobotRecord) -> tuple[MapMarker, ...]:
        """Every robot R places or reports, at its own pose carried into R's frame."""
        transforms = _transforms(r)
        reported = r.status.complete.poses if r.status and r.status.complete else {}
        out = []
        for other in sorted(set(transforms) | set(reported)):
            o = self._robots.get(other)
            own = pose_of(o.status.pose) if o is not None and o.status is not None else None
            t = transforms.get(other)
            pose = t @ own if t is not None and own is not None else pose_of(reported.get(other))
            if pose is not None:
                out.append(MapMarker(other, pose))
        return tuple(out)


def _local_view(robot: str, r: RobotRecord) -> MapView | None:
    if r.local is None or r.local_version is None:
        return None
    pose = pose_of(r.status.pose) if r.status is not None else None
    markers = () if pose is None else (MapMarker(robot, pose),)
    return MapView(("local", robot), r.local, markers, ((robot, r.local_version),), (),
                   "local")


def _transforms(r: RobotRecord) -> dict[str, Pose2]:
    """R's reported transforms (robot map -> R's complete map) that parse."""
    st = r.status
    if st is None or st.complete is None:
        return {}
    poses = {other: pose_of(d) for other, d in st.complete.transforms.items()}
    return {other: p for other, p in poses.items() if p is not None}
