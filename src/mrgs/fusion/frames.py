"""Frames of a grid and how transforms between them compose.

Three frames per grid:

* *world*: the frame ``origin`` is given in (``p_world = origin(p_local)``);
* *local*: metres from the corner of cell (0, 0), x along columns, y along rows;
* *pixel*: ``(col, row)`` with cell centres at integers, at a pooling ``factor``
  (``pixel = local / (factor * res) - 0.5``).

A transform that maps B into A in one pair of frames is converted to any other
pair by composing these 3x3 matrices, so resolution, size and origin (rotated or
not) of both grids are accounted for in one place. The pixel lattice
(:func:`pixel_to_local`) and nearest-cell resampling (:func:`warp_cells`) are the
renderer's (:mod:`mrgs.complete.mosaic`), re-exported here.
"""

from __future__ import annotations

import math

import numpy as np

from mrgs.complete.mosaic import pixel_to_local, warp_cells
from mrgs.geometry import FloatArray, Pose2
from mrgs.grid import OccupancyGrid

__all__ = [
    "local_to_world",
    "local_transform",
    "pixel_to_local",
    "pixel_transform",
    "pose_from_matrix",
    "warp_cells",
    "world_transform",
]


def local_to_world(grid: OccupancyGrid) -> FloatArray:
    """Matrix mapping the grid's local metres to its world frame (its origin pose)."""
    return grid.origin.matrix()


def pose_from_matrix(m: FloatArray) -> Pose2:
    """A :class:`Pose2` from a rigid 3x3 matrix (rotation re-orthogonalised by atan2)."""
    return Pose2(float(m[0, 2]), float(m[1, 2]), math.atan2(float(m[1, 0]), float(m[0, 0])))


def world_transform(a: OccupancyGrid, b: OccupancyGrid, local: FloatArray) -> Pose2:
    """World-frame transform (B world into A world) from one between local frames.

    ``T_world = O_A · T_local · O_B⁻¹``.
    """
    m = local_to_world(a) @ local @ np.linalg.inv(local_to_world(b))
    return pose_from_matrix(m)


def local_transform(a: OccupancyGrid, b: OccupancyGrid, world: Pose2) -> FloatArray:
    """Local-frame matrix (B local into A local) from a world-frame transform."""
    out: FloatArray = np.linalg.inv(local_to_world(a)) @ world.matrix() @ local_to_world(b)
    return out


def pixel_transform(a: OccupancyGrid, b: OccupancyGrid, world: Pose2) -> FloatArray:
    """Matrix mapping B's pixel coordinates (factor 1) into A's pixel coordinates."""
    out: FloatArray = (np.linalg.inv(pixel_to_local(a.resolution))
                       @ local_transform(a, b, world) @ pixel_to_local(b.resolution))
    return out
