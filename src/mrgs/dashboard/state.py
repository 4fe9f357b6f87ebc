"""What the dashboard knows about a team, fed through plain methods from any source.

:class:`DashboardState` does not care where its data comes from: a folder of
``status.json`` files, a transport subscription, or a test. Every method is
thread-safe. Each change bumps :attr:`DashboardState.revision` and wakes
:meth:`DashboardState.wait_changed`, so a web server can push updates as they happen.

The parts: per-robot and per-link records (:mod:`~mrgs.dashboard.records`), the map
views and their cache (:mod:`~mrgs.dashboard.views`), and the JSON rows of a snapshot
(:mod:`~mrgs.dashboard.rows`).

Bandwidth is derived from counters, never from single messages: every robot's
``bytes_sent``/``bytes_received`` and every link's byte count are kept as time series
(:class:`~mrgs.dashboard.series.CounterSeries`) and rates are their slopes over a
window. A link ``src -> dst`` is counted by :meth:`DashboardState.record_link` (an
observer that sees the traffic) and by ``dst``'s report of the bytes it received from
``src`` (``status.peers[src].bytes_received``); the larger of the two counts wins, so
the two sources never add up twice.
"""

from __future__ import annotations

import threading
import time
from collections import OrderedDict
from typing import Any

from mrgs.dashboard.records import LinkRecord, RobotRecord
from mrgs.dashboard.rows import fusion_row, link_row, plot_rows, robot_row
from mrgs.dashboard.traffic import traffic_view
from mrgs.dashboard.views import MapMarker, MapView, MapViews, ViewKey
from mrgs.errors import ConfigError
from mrgs.grid import OccupancyGrid
from mrgs.status import FusionRecord, RobotStatus

__all__ = ["DashboardState", "MapMarker", "MapView", "ViewKey"]

_FUSION_KEEP = 200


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
        self._robots: dict[str, RobotRecord] = {}
        self._links: dict[tuple[str, str], LinkRecord] = {}
        self._fusion: OrderedDict[tuple[Any, ...], dict[str, Any]] = OrderedDict()
        self._views = MapViews(self._robots, self._cond, cache_size)
        self._revision = 0
        self._map_revision = 0

    # -- feeding ---------------------------------------------------------------------

    def _robot(self, robot: str) -> RobotRecord:
        r = self._robots.get(robot)
        if r is None:
            r = self._robots[robot] = RobotRecord()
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
            _take_counters(r, status, t)
            self._take_peers(status, t)
            self._take_fusion(status)
            self._changed(maps=True)

    def _take_peers(self, status: RobotStatus, t: float) -> None:
        """The bytes ``status.robot`` reports receiving from each peer, per link."""
        for peer, p in status.peers.items():
            if peer == status.robot:
                continue
            link = self._links.setdefault((peer, status.robot), LinkRecord())
            link.reported.add(t, p.bytes_received)
            if p.last_seen:
                link.last = max(link.last or 0.0, p.last_seen)

    def _take_fusion(self, status: RobotStatus) -> None:
        """New fusion decisions of ``status.robot`` (the latest :data:`_FUSION_KEEP` kept)."""
        for f in status.fusion:
            k = _fusion_key(status.robot, f)
            if k not in self._fusion:
                self._fusion[k] = fusion_row(status.robot, f)
        while len(self._fusion) > _FUSION_KEEP:
            self._fusion.popitem(last=False)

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
            link = self._links.setdefault((src, dst), LinkRecord())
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
        return self._views.keys()

    def map_view(self, key: ViewKey) -> MapView | None:
        """The map of view ``key`` with robot markers, or ``None`` if it cannot be drawn.

        Raises:
            ConfigError: ``key`` is not a ``("complete" | "local", robot)`` pair.
        """
        return self._views.view(key)

    def snapshot(self, history: int = 120) -> dict[str, Any]:
        """Everything the page shows except map images, JSON-ready.

        Args:
            history: Points of each time plot.
        """
        now = self._clock()
        with self._cond:
            robots = sorted(self._robots.items())
            rejected: dict[str, int] = {}
            for _, r in robots:
                for reason, n in (r.status.rejected if r.status is not None else {}).items():
                    rejected[reason] = rejected.get(reason, 0) + int(n)
            comp = {k: sum(int(getattr(r, k).last) for _, r in robots)
                    for k in ("raw", "seed", "wire")}
            teams = sorted({r.status.team for _, r in robots
                            if r.status is not None and r.status.team})
            return {
                "team": self.team or ", ".join(teams),
                "time": now,
                "revision": self._revision,
                "map_revision": self._map_revision,
                "robots": [robot_row(n, r, now) for n, r in robots],
                "links": [link_row(k, v, self._robots, now)
                          for k, v in sorted(self._links.items())],
                "rejected": rejected,
                "compression": {"raw": comp["raw"], "seed": comp["seed"], "sent": comp["wire"]},
                "plots": {n: plot_rows(r, history) for n, r in robots},
                "fusion": sorted(self._fusion.values(), key=lambda f: -float(f["time"])),
                "views": [list(v) for v in self.views()],
                "traffic": traffic_view(r.status for _, r in sorted(self._robots.items())
                                        if r.status is not None),
            }


def _take_counters(r: RobotRecord, status: RobotStatus, t: float) -> None:
    """A status's byte counters (and the history it carries) into the robot's series."""
    for h in status.history:
        r.sent.add(h.t, h.bytes_sent)
        r.received.add(h.t, h.bytes_received)
    r.sent.add(t, status.bytes_sent)
    r.received.add(t, status.bytes_received)
    c = status.compression
    r.raw.add(t, c.raw_bytes)
    r.seed.add(t, c.seed_bytes)
    r.wire.add(t, c.sent_bytes)
