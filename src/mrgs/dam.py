"""The map dam: decides whether and when a new local map enters the team's stream.

It takes every map the SLAM outputs, with the robot's pose (map to base_link),
crops it to its known cells (keeping every one; the seed's crop lost the last
row and column), drops maps with no known cell, and publishes on change: at
least ``min_changed_cells`` cells must differ from the last published map (at
the same world cells, so a grown map is compared fairly) and at least
``min_interval`` seconds must have passed. A map held back is kept as pending
and goes out at the next :meth:`MapDam.tick` that allows it, so the latest map
always gets through. The seed's dam published every map (at most 1 Hz);
:meth:`DamPolicy.every_map` reproduces that.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from mrgs.errors import ConfigError
from mrgs.geometry import Pose2
from mrgs.grid import OccupancyGrid
from mrgs.lattice import Placement, cell_shift, changed_cells
from mrgs.wire.options import from_mapping

__all__ = ["DamOutput", "DamPolicy", "MapDam"]


@dataclass(frozen=True)
class DamPolicy:
    """When the dam lets a map through.

    Attributes:
        min_interval: Seconds between two published maps.
        min_changed_cells: Cells that must differ from the last published map.
        publish_unchanged: Publish maps identical to the last one too.
        crop_margin: Unknown cells kept around the known bounding box.
    """

    min_interval: float = 5.0
    min_changed_cells: int = 50
    publish_unchanged: bool = False
    crop_margin: int = 0

    def __post_init__(self) -> None:
        if not math.isfinite(self.min_interval) or self.min_interval < 0:
            raise ConfigError(f"dam min_interval must be finite and >= 0, got "
                              f"{self.min_interval!r}")
        if self.min_changed_cells < 0 or self.crop_margin < 0:
            raise ConfigError("dam min_changed_cells and crop_margin must be >= 0")

    @classmethod
    def every_map(cls) -> DamPolicy:
        """Publish every non-empty map, as the seed did."""
        return cls(min_interval=0.0, min_changed_cells=0, publish_unchanged=True)

    @classmethod
    def from_config(cls, section: Mapping[str, Any]) -> DamPolicy:
        """Build a policy from a config mapping (e.g. the ``dam:`` section of a YAML file).

        Raises:
            ConfigError: Unknown key or a value of the wrong type or range.
        """
        return from_mapping(cls, section, "dam")


@dataclass(frozen=True)
class DamOutput:
    """A map the dam let through.

    Attributes:
        grid: The cropped map.
        pose: The robot's pose (map to base_link) at the map's stamp, if known.
        stamp: The map's stamp in seconds.
        changed_cells: Cells that differ from the previous published map (all of
            them for the first map or when the maps cannot be compared; -1 when the
            policy publishes every map and so does not count them).
    """

    grid: OccupancyGrid
    pose: Pose2 | None
    stamp: float
    changed_cells: int


class MapDam:
    """Crops, compares and gates the local maps (see the module docstring)."""

    def __init__(self, policy: DamPolicy | None = None) -> None:
        self.policy = policy or DamPolicy()
        self.counts: Counter[str] = Counter()
        self._last: DamOutput | None = None
        self._last_place: Placement | None = None
        self._pending: DamOutput | None = None

    @property
    def last(self) -> DamOutput | None:
        """The last published map."""
        return self._last

    @property
    def holding(self) -> bool:
        """Whether a map with changes is held back (it goes out at a tick or the flush)."""
        p = self._pending
        return p is not None and (self._last is None or p.changed_cells != 0
                                  or self.policy.publish_unchanged)

    def resume(self, grid: OccupancyGrid, pose: Pose2 | None) -> None:
        """Start from a map published by an earlier run (a restart): the next map is
        compared with it, and no interval holds it back (its stamps start anew)."""
        self._pending = None
        self._last = DamOutput(grid, pose, -math.inf, 0)
        self._last_place = Placement(0, 0, grid.height, grid.width, 1)

    def offer(self, grid: OccupancyGrid, pose: Pose2 | None, stamp: float) -> DamOutput | None:
        """A new map from the SLAM; returns it (cropped) if it is to be published now."""
        self.counts["received"] += 1
        cropped = grid.crop(self.policy.crop_margin)
        if cropped.data.size == 0 or not cropped.known_mask().any():
            self.counts["empty"] += 1
            return None
        if self._pending is not None:
            self.counts["superseded"] += 1
        self._pending = DamOutput(cropped, pose, stamp, self._changed(cropped))
        return self.tick(stamp)

    def tick(self, now: float) -> DamOutput | None:
        """Publish the pending map if the policy allows it at ``now``."""
        p, pol = self._pending, self.policy
        if p is None:
            return None
        if self._last is not None:
            if p.changed_cells == 0 and not pol.publish_unchanged:
                self._pending = None
                self.counts["unchanged"] += 1
                return None
            if 0 <= p.changed_cells < pol.min_changed_cells or now - self._last.stamp < \
                    pol.min_interval:
                return None
        return self._publish(p)

    def flush(self) -> DamOutput | None:
        """Publish the pending map now if it holds any change (end of a stream)."""
        p = self._pending
        if p is None or (self._last is not None and p.changed_cells == 0
                         and not self.policy.publish_unchanged):
            return None
        return self._publish(p)

    def _publish(self, p: DamOutput) -> DamOutput:
        self._pending = None
        self._last = p
        self._last_place = Placement(0, 0, p.grid.height, p.grid.width, 1)
        self.counts["published"] += 1
        return p

    def _changed(self, grid: OccupancyGrid) -> int:
        last, place = self._last, self._last_place
        if last is None or place is None:
            return int(grid.data.size)
        if self.policy.publish_unchanged and self.policy.min_changed_cells == 0:
            return -1
        shift = cell_shift(last.grid.origin, last.grid.resolution, grid.origin, grid.resolution)
        if shift is None:
            return int(grid.data.size)
        new_place = Placement(shift[0], shift[1], grid.height, grid.width, 1)
        return changed_cells(last.grid.data, place, grid.data, new_place)
