"""What the dashboard knows about a team, fed through plain methods from any source.

:class:`DashboardState` does not care where its data comes from: a folder of
``status.json`` files, a transport subscription, or a test. Every method is
thread-safe. Each change bumps :attr:`DashboardState.revision` and wakes
:meth:`DashboardState.wait_changed`, so a web server can push updates as they happen.

Bandwidth is derived from counters, never from single messages (and is 0 for a robot
that is lost, whose last counters stay shown): every robot's
``bytes_sent``/``bytes_received`` and every link's byte count are kept as time series
(:class:`~mrgs.dashboard.series.CounterSeries`) and rates are their slopes over a
window. A link ``src -> dst`` is counted by :meth:`DashboardState.record_link` (an
observer that sees the traffic) and by ``dst``'s report of the bytes it received from
``src`` (``status.peers[src].bytes_received``); the larger of the two counts wins, so
the two sources never add up twice.

The complete map "as seen by robot R" is rendered from the local maps held here and
R's reported transforms (``status.complete.transforms``, robot map -> complete map)
as :func:`mrgs.mosaic.render_mosaic` renders it (incrementally, through
:class:`~mrgs.dashboard.compose.LayerComposer`), and cached by R and the maps used. When
some placed robot's local map is missing, R's own complete map (if a source supplied
one with :meth:`DashboardState.update_complete_map`) is used instead.
"""

from __future__ import annotations

import math
import threading
import time
from collections import OrderedDict
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any

from mrgs.dashboard.compose import LayerComposer
from mrgs.dashboard.series import CounterSeries
from mrgs.dashboard.traffic import traffic_view
from mrgs.errors import ConfigError, GeometryError, MrgsError
from mrgs.geometry import Pose2
from mrgs.grid import OccupancyGrid
from mrgs.status import FusionRecord, RobotStatus

__all__ = ["DashboardState", "MapMarker", "MapView", "ViewKey"]

#: ``("complete", R)``: the complete map as seen by R; ``("local", R)``: R's own map.
ViewKey = tuple[str, str]

_FUSION_KEEP = 200
_RATE_WINDOW = 5.0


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


@dataclass
class _Robot:
    status: RobotStatus | None = None
    alive: bool | None = None
    alive_since: float | None = None
    last_seen: float | None = None
    local: OccupancyGrid | None = None
    local_version: int | None = None
    local_rev: int = 0
    complete: OccupancyGrid | None = None
    complete_version: int | None = None
    sent: CounterSeries = field(default_factory=CounterSeries)
    received: CounterSeries = field(default_factory=CounterSeries)
    raw: CounterSeries = field(default_factory=CounterSeries)
    seed: CounterSeries = field(default_factory=CounterSeries)
    wire: CounterSeries = field(default_factory=CounterSeries)


@dataclass
class _Link:
    observed: CounterSeries = field(default_factory=CounterSeries)
    reported: CounterSeries = field(default_factory=CounterSeries)
    last: float | None = None

    def best(self) -> CounterSeries:
        return self.observed if self.observed.last >= self.reported.last else self.reported


def _pose(d: dict[str, float] | None) -> Pose2 | None:
    if not d:
        return None
    try:
        return Pose2.checked(float(d["x"]), float(d["y"]), float(d["theta"]), what="pose")
    except (KeyError, TypeError, ValueError, GeometryError):
        return None


def _fusion_key(robot: str, f: FusionRecord) -> tuple[Any, ...]:
    return (robot, tuple(f.left), tuple(f.right), f.time, f.accepted, f.source)


class DashboardState:
    """Thread-safe model of one team as the dashboard shows it.

    Args:
        team: Team name, for display.
        clock: Wall-clock source (seconds); tests may pass their own.
        cache_size: Rendered complete maps kept.
    """

    def __init__(self, team: str = "", clock: Any = time.time, cache_size: int = 16) -> None:
        if cache_size < 1:
            raise ConfigError(f"cache_size must be at least 1, got {cache_size}")
        self.team = team
        self._clock = clock
        self._cond = threading.Condition(threading.RLock())
        self._robots: dict[str, _Robot] = {}
        self._links: dict[tuple[str, str], _Link] = {}
        self._fusion: OrderedDict[tuple[Any, ...], dict[str, Any]] = OrderedDict()
        self._cache: OrderedDict[tuple[Any, ...], MapView] = OrderedDict()
        self._cache_size = cache_size
        self._revision = 0
        self._map_revision = 0
        self._composer = LayerComposer()
        self._compose_lock = threading.Lock()

    # -- feeding ---------------------------------------------------------------------

    def _robot(self, robot: str) -> _Robot:
        r = self._robots.get(robot)
        if r is None:
            r = self._robots[robot] = _Robot()
        return r

    def _changed(self, maps: bool = False) -> None:
        self._revision += 1
        if maps:
            self._map_revision += 1
        self._cond.notify_all()

    def update_status(self, status: RobotStatus, received: float | None = None) -> None:
        """Take a robot's latest status (older ones than held are ignored).

        Args:
            status: The report; ``status.robot`` names the robot.
            received: When it arrived (default: now); sets the robot's "last seen".

        Raises:
            ConfigError: The status names no robot.
        """
        if not status.robot:
            raise ConfigError("robot status has an empty 'robot' field")
        now = self._clock() if received is None else received
        with self._cond:
            r = self._robot(status.robot)
            old = r.status
            if old is not None and status.epoch == old.epoch and status.time < old.time:
                return
            r.status = status
            r.last_seen = max(r.last_seen or now, now)
            t = status.time or now
            for h in status.history:
                r.sent.add(h.t, h.bytes_sent)
                r.received.add(h.t, h.bytes_received)
            r.sent.add(t, status.bytes_sent)
            r.received.add(t, status.bytes_received)
            c = status.compression
            r.raw.add(t, c.raw_bytes)
            r.seed.add(t, c.seed_bytes)
            r.wire.add(t, c.sent_bytes)
            for peer, p in status.peers.items():
                if peer == status.robot:
                    continue
                link = self._links.setdefault((peer, status.robot), _Link())
                link.reported.add(t, p.bytes_received)
                if p.last_seen:
                    link.last = max(link.last or 0.0, p.last_seen)
            for f in status.fusion:
                k = _fusion_key(status.robot, f)
                if k not in self._fusion:
                    self._fusion[k] = {"robot": status.robot, **_fusion_dict(f)}
            while len(self._fusion) > _FUSION_KEEP:
                self._fusion.popitem(last=False)
            self._changed(maps=True)

    def update_local_map(self, robot: str, grid: OccupancyGrid, version: int) -> None:
        """Hold ``robot``'s own map at ``version`` (an older version than held is ignored)."""
        with self._cond:
            r = self._robot(robot)
            if r.local_version is not None and version < r.local_version:
                return
            r.local, r.local_version = grid, int(version)
            r.local_rev += 1
            self._changed(maps=True)

    def update_complete_map(self, robot: str, grid: OccupancyGrid, version: int) -> None:
        """Hold the complete map ``robot`` wrote itself (used when local maps are missing)."""
        with self._cond:
            r = self._robot(robot)
            r.complete, r.complete_version = grid, int(version)
            self._changed(maps=True)

    def set_alive(self, robot: str, alive: bool, t: float | None = None) -> None:
        """Record ``robot``'s liveliness (its token appeared or vanished) at time ``t``."""
        now = self._clock() if t is None else t
        with self._cond:
            r = self._robot(robot)
            if r.alive == alive:
                return
            r.alive = alive
            r.alive_since = now
            if alive:
                r.last_seen = max(r.last_seen or now, now)
            self._changed()

    def record_link(self, src: str, dst: str, nbytes: int, t: float | None = None) -> None:
        """Count ``nbytes`` that went from ``src`` to ``dst`` at time ``t``."""
        if nbytes < 0:
            raise ConfigError(f"record_link: negative byte count {nbytes}")
        now = self._clock() if t is None else t
        with self._cond:
            link = self._links.setdefault((src, dst), _Link())
            link.observed.increment(now, nbytes)
            link.last = max(link.last or now, now)
            self._changed()

    # -- reading ---------------------------------------------------------------------

    @property
    def revision(self) -> int:
        """Grows with every change."""
        with self._cond:
            return self._revision

    def wait_changed(self, revision: int, timeout: float) -> int:
        """Wait until :attr:`revision` differs from ``revision`` or ``timeout`` passes."""
        with self._cond:
            self._cond.wait_for(lambda: self._revision != revision, timeout)
            return self._revision

    def robots(self) -> list[str]:
        """Every robot known, sorted."""
        with self._cond:
            return sorted(self._robots)

    def status(self, robot: str) -> RobotStatus | None:
        """The latest status of ``robot``."""
        with self._cond:
            r = self._robots.get(robot)
            return None if r is None else r.status

    def views(self) -> list[ViewKey]:
        """The map views that can be drawn now."""
        with self._cond:
            out: list[ViewKey] = []
            for name in sorted(self._robots):
                r = self._robots[name]
                st = r.status
                if r.complete is not None or (st is not None and st.complete is not None):
                    out.append(("complete", name))
            out += [("local", n) for n in sorted(self._robots) if self._robots[n].local is not None]
            return out

    def map_view(self, key: ViewKey) -> MapView | None:
        """The map of view ``key`` with robot markers, or ``None`` if it cannot be drawn.

        Raises:
            ConfigError: ``key`` is not a ``("complete" | "local", robot)`` pair.
        """
        kind, robot = key
        if kind not in ("complete", "local"):
            raise ConfigError(f"unknown map view {kind!r}: expected 'complete' or 'local'")
        with self._cond:
            r = self._robots.get(robot)
            if r is None:
                return None
            if kind == "local":
                return self._local_view(robot, r)
            plan = self._complete_plan(robot, r)
            if plan is None:
                return None
            cache_key, items, versions, missing = plan
            markers = self._markers(robot, r)
            cached = self._cache.get(cache_key)
            if cached is not None:
                self._cache.move_to_end(cache_key)
                return MapView(key, cached.grid, markers, cached.versions, cached.missing,
                               cached.source)
            fallback = (r.complete, r.complete_version)
        view: MapView | None = None
        if fallback[0] is not None and fallback[1] is not None and (missing or not items):
            view = MapView(key, fallback[0], markers, ((robot, fallback[1]),), missing,
                           "complete")
        elif items:
            try:
                with self._compose_lock:
                    grid = self._composer.render(items, frame_id=f"{robot}/complete")
            except MrgsError:
                return None
            view = MapView(key, grid, markers, versions, missing, "mosaic")
        if view is None:
            return None
        with self._cond:
            self._cache[cache_key] = view
            while len(self._cache) > self._cache_size:
                self._cache.popitem(last=False)
        return view

    def _local_view(self, robot: str, r: _Robot) -> MapView | None:
        if r.local is None or r.local_version is None:
            return None
        pose = _pose(r.status.pose) if r.status is not None else None
        markers = () if pose is None else (MapMarker(robot, pose),)
        return MapView(("local", robot), r.local, markers, ((robot, r.local_version),),
                       (), "local")

    def _transforms(self, r: _Robot) -> dict[str, Pose2]:
        st = r.status
        if st is None or st.complete is None:
            return {}
        out = {}
        for other, d in st.complete.transforms.items():
            p = _pose(d)
            if p is not None:
                out[other] = p
        return out

    def _complete_plan(self, robot: str, r: _Robot) -> tuple[
            tuple[Any, ...], list[tuple[str, int, OccupancyGrid, Pose2]],
            tuple[tuple[str, int], ...], tuple[str, ...]] | None:
        transforms = self._transforms(r)
        if not transforms and r.complete is None:
            return None
        items, versions, missing = [], [], []
        for other in sorted(transforms):
            o = self._robots.get(other)
            if o is None or o.local is None or o.local_version is None:
                missing.append(other)
                continue
            items.append((other, o.local_rev, o.local, transforms[other]))
            versions.append((other, o.local_version))
        key = ("complete", robot, tuple((n, v) for n, v, _, _ in items), tuple(sorted(
            (k, tuple(v)) for k, v in transforms.items())), tuple(missing), r.complete_version)
        return key, items, tuple(versions), tuple(missing)

    def _markers(self, robot: str, r: _Robot) -> tuple[MapMarker, ...]:
        transforms = self._transforms(r)
        reported = r.status.complete.poses if r.status and r.status.complete else {}
        out = []
        for other in sorted(set(transforms) | set(reported)):
            o = self._robots.get(other)
            own = _pose(o.status.pose) if o is not None and o.status is not None else None
            t = transforms.get(other)
            pose = t @ own if t is not None and own is not None else _pose(reported.get(other))
            if pose is not None:
                out.append(MapMarker(other, pose))
        return tuple(out)

    def snapshot(self, history: int = 120) -> dict[str, Any]:
        """Everything the page shows except map images, JSON-ready.

        Args:
            history: Points of each time plot.
        """
        now = self._clock()
        with self._cond:
            robots = [self._robot_row(n, r, now) for n, r in sorted(self._robots.items())]
            links = [self._link_row(k, v, now) for k, v in sorted(self._links.items())]
            rejected: dict[str, int] = {}
            for r in self._robots.values():
                if r.status is not None:
                    for reason, n in r.status.rejected.items():
                        rejected[reason] = rejected.get(reason, 0) + int(n)
            plots = {n: {
                "sent_rate": _pairs(r.sent.rates(_RATE_WINDOW, history)),
                "received_rate": _pairs(r.received.rates(_RATE_WINDOW, history)),
                "raw": _pairs(r.raw.points(history)),
                "seed": _pairs(r.seed.points(history)),
                "sent": _pairs(r.wire.points(history)),
            } for n, r in sorted(self._robots.items())}
            comp = {k: sum(int(getattr(r, k).last) for r in self._robots.values())
                    for k in ("raw", "seed", "wire")}
            teams = sorted({r.status.team for r in self._robots.values()
                            if r.status is not None and r.status.team})
            fusion = sorted(self._fusion.values(), key=lambda f: -float(f["time"]))
            return {
                "team": self.team or ", ".join(teams),
                "time": now,
                "revision": self._revision,
                "map_revision": self._map_revision,
                "robots": robots,
                "links": links,
                "rejected": rejected,
                "compression": {"raw": comp["raw"], "seed": comp["seed"], "sent": comp["wire"]},
                "plots": plots,
                "fusion": fusion,
                "views": [list(v) for v in self.views()],
                "traffic": traffic_view(r.status for _, r in sorted(self._robots.items())
                                        if r.status is not None),
            }

    def _robot_row(self, name: str, r: _Robot, now: float) -> dict[str, Any]:
        st = r.status
        c = st.compression if st is not None else None
        complete = st.complete if st is not None else None
        liveness = "unknown" if r.alive is None else "alive" if r.alive else "lost"
        return {
            "id": name,
            "mode": st.mode if st is not None else "",
            "liveness": liveness,
            "map_version": st.map_version if st is not None else r.local_version,
            "last_seen": r.last_seen,
            "age": None if r.last_seen is None else max(0.0, now - r.last_seen),
            "bytes_sent": int(r.sent.last),
            "bytes_received": int(r.received.last),
            "rate_sent": 0.0 if r.alive is False else r.sent.rate(_RATE_WINDOW, now),
            "rate_received": 0.0 if r.alive is False else r.received.rate(_RATE_WINDOW, now),
            "messages_sent": st.messages_sent if st is not None else 0,
            "messages_received": st.messages_received if st is not None else 0,
            "rejected": dict(st.rejected) if st is not None else {},
            "compression": None if c is None else {
                "raw": c.raw_bytes, "seed": c.seed_bytes, "sent": c.sent_bytes},
            "placed": list(complete.placed) if complete is not None else [],
            "unplaced": list(complete.unplaced) if complete is not None else [],
            "complete_version": complete.version if complete is not None else None,
            "fusions_total": st.fusions_total if st is not None else 0,
            "source_done": st.source_done if st is not None else False,
        }

    def _link_row(self, key: tuple[str, str], link: _Link, now: float) -> dict[str, Any]:
        src, dst = key
        best = link.best()
        heard = self._heard(src, dst, link, now)
        lost = any(self._robots.get(n, _Robot()).alive is False for n in key)
        return {"src": src, "dst": dst, "bytes": int(best.last),
                "rate": 0.0 if lost else best.rate(_RATE_WINDOW, now), "heard": heard,
                "last": link.last}

    def _heard(self, src: str, dst: str, link: _Link, now: float) -> bool:
        d = self._robots.get(dst)
        s = self._robots.get(src)
        if s is not None and s.alive is False:
            return False
        if d is not None and d.status is not None:
            p = d.status.peers.get(src)
            if p is not None:
                return bool(p.alive)
        return link.last is not None and now - link.last < 3 * _RATE_WINDOW


def _pairs(points: Iterable[tuple[float, float]]) -> list[list[float]]:
    return [[round(t, 3), v if math.isfinite(v) else 0.0] for t, v in points]


def _fusion_dict(f: FusionRecord) -> dict[str, Any]:
    return {"left": list(f.left), "right": list(f.right), "accepted": bool(f.accepted),
            "acceptance": float(f.acceptance), "overlap": float(f.overlap),
            "reason": f.reason, "source": f.source, "time": f.time}
