"""What the dashboard holds per robot and per link, and how a reported pose is read."""

from __future__ import annotations

from dataclasses import dataclass, field

from mrgs.dashboard.series import CounterSeries
from mrgs.errors import GeometryError
from mrgs.geometry import Pose2
from mrgs.grid import OccupancyGrid
from mrgs.status import RobotStatus

__all__ = ["LinkRecord", "RobotRecord", "pose_of"]


@dataclass
class RobotRecord:
    """One robot: its latest status, liveliness, maps and byte counters over time."""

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
class LinkRecord:
    """One directed link: bytes seen by an observer and bytes the receiver reported."""

    observed: CounterSeries = field(default_factory=CounterSeries)
    reported: CounterSeries = field(default_factory=CounterSeries)
    last: float | None = None

    def best(self) -> CounterSeries:
        """The count that saw more (the two never add up)."""
        return self.observed if self.observed.last >= self.reported.last else self.reported


def pose_of(d: dict[str, float] | None) -> Pose2 | None:
    """A pose ``{"x", "y", "theta"}`` from a status, or ``None`` if absent or malformed."""
    if not d:
        return None
    try:
        return Pose2.checked(float(d["x"]), float(d["y"]), float(d["theta"]), what="pose")
    except (KeyError, TypeError, ValueError, GeometryError):
        return None
