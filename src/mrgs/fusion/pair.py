"""The two prepared maps of one alignment problem and their shared settings."""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from mrgs.fusion.frames import local_transform, pixel_to_local, world_transform
from mrgs.fusion.prepare import MapView
from mrgs.fusion.resample import resample
from mrgs.fusion.thickness import match_thickness
from mrgs.fusion.types import FusionConfig
from mrgs.geometry import FloatArray, Pose2
from mrgs.grid import OccupancyGrid

__all__ = ["Pair", "views"]


def views(a: OccupancyGrid, b: OccupancyGrid) -> tuple[MapView, MapView]:
    """The views of one alignment problem: both maps at the coarser resolution, the
    thicker-walled one peeled to the other's wall thickness
    (:func:`mrgs.fusion.thickness.match_thickness`), cropped to their known cells."""
    res = max(a.resolution, b.resolution)
    ga, gb = match_thickness(resample(a, res).crop(), resample(b, res).crop())
    return MapView(ga), MapView(gb)  # peeling keeps the known cells: still cropped


@dataclass(eq=False)
class Pair:
    """Maps A and B (cropped views, same resolution) and the configuration.

    Hypotheses are exchanged as world transforms (B world into A world); the
    methods work in the views' local or pixel frames and convert with
    :meth:`to_world` and :meth:`to_local`.
    """

    a: MapView
    b: MapView
    config: FusionConfig

    @cached_property
    def resolution(self) -> float:
        """Cell size in metres (shared by both views)."""
        return self.a.grid.resolution

    @cached_property
    def factor(self) -> int:
        """Pooling factor of the coarse search (larger side at most ``coarse_cells``)."""
        side = max(*self.a.grid.shape, *self.b.grid.shape)
        return max(1, math.ceil(side / self.config.coarse_cells))

    def to_world(self, local: FloatArray) -> Pose2:
        """World transform from a local one (B local metres into A local metres)."""
        return world_transform(self.a.grid, self.b.grid, local)

    def to_local(self, world: Pose2) -> FloatArray:
        """Local transform (B local metres into A local metres) from a world one."""
        return local_transform(self.a.grid, self.b.grid, world)

    def coarse_to_world(self, pixel: FloatArray) -> Pose2:
        """World transform from one between coarse pixels (at :attr:`factor`)."""
        s = pixel_to_local(self.resolution, self.factor)
        return self.to_world(s @ pixel @ np.linalg.inv(s))

    def pixel_to_world(self, pixel: FloatArray) -> Pose2:
        """World transform from one between full-resolution pixels."""
        s = pixel_to_local(self.resolution)
        return self.to_world(s @ pixel @ np.linalg.inv(s))

    @cached_property
    def b_corners(self) -> FloatArray:
        """``(4, 2)`` local corners of B's known bounding box."""
        h, w = self.b.grid.shape
        r = self.resolution
        return np.array([[0.0, 0.0], [w * r, 0.0], [0.0, h * r], [w * r, h * r]])

    def displacement(self, m1: FloatArray, m2: FloatArray) -> float:
        """Largest distance (m) a corner of B moves between two local transforms."""
        c = self.b_corners
        p1 = c @ m1[:2, :2].T + m1[:2, 2]
        p2 = c @ m2[:2, :2].T + m2[:2, 2]
        return float(np.hypot(*(p1 - p2).T).max())
