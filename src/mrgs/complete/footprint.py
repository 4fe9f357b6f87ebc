"""Teammates filtered out of the complete map: the cells their bodies swept are cleared.

Robots that meet see each other, and a teammate's body becomes a permanent obstacle in
the other's map: occupied cells win when maps are merged. The seed leaves this as future
work (§6.1). Every robot knows each teammate's trajectory in the complete map's frame
(its poses in its own map frame, composed with the transform the merge tree found), so
the complete map can clear what the teammate's body left behind.

A cell of the complete map is cleared for robot ``r`` when all of these hold:

1. it is occupied (``>= 65``) in the complete map;
2. it lies within ``radius`` of ``r``'s trajectory (the disc its body swept: a cell the
   robot's centre passed this close to was free at that moment);
3. ``r``'s **own** map, placed in the complete frame, has no occupied cell within
   ``own_margin`` cells of it. A robot's laser never sees its own body, so a body shows
   only in the *others'* maps; a wall near the trajectory (closer than ``radius``, e.g.
   a corridor the robot brushes past, or a trajectory a few centimetres off after
   alignment) was seen by the robot itself and so is protected by rule 3. The margin
   absorbs the resampling and alignment error between the own map and the complete map.

A cleared cell is set free (the robot stood there). Rendering only: the input maps are
never changed, and the result says how many cells each robot cleared.

The one case this cannot tell apart is an obstacle within ``radius`` of ``r``'s path
that ``r``'s own laser never saw (it passed it only in the laser's blind spot); keep
``radius`` at the body's half-diagonal, not more.

Public API::

    out = clear_footprints(complete, {"r2": Teammate(poses, r2_map, T_c_r2)}, radius=0.3)
    out.grid, out.cleared            # the rendered map; robot -> cells cleared
    swept = swept_mask(complete, poses[:, :2], 0.3)
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import NamedTuple

import cv2
import numpy as np
import numpy.typing as npt
from scipy.ndimage import distance_transform_edt

from mrgs.complete.mosaic import warp_into
from mrgs.errors import ConfigError, GeometryError
from mrgs.geometry import FloatArray, Pose2
from mrgs.grid import FREE, OccupancyGrid

__all__ = ["DEFAULT_RADIUS", "FootprintResult", "Teammate", "clear_footprints", "swept_mask"]

BoolArray = npt.NDArray[np.bool_]

#: Half the diagonal of a Pioneer 3-DX body (0.455 x 0.381 m; the arena's Stage model
#: uses 0.44 x 0.38 m): 0.30 m.
DEFAULT_RADIUS = 0.30
_OCC = 65


class Teammate(NamedTuple):
    """One robot's trajectory and own map, both placed in the complete map's frame.

    Attributes:
        trajectory: ``(N, 2)`` or ``(N, 3)`` poses of the robot's centre in the complete
            map's frame, in time order.
        own: The robot's own map (in its own map frame).
        transform: The robot's map frame -> the complete map's frame.
    """

    trajectory: FloatArray
    own: OccupancyGrid
    transform: Pose2


class FootprintResult(NamedTuple):
    """The complete map with teammates' footprints cleared, and the counts.

    Attributes:
        grid: The filtered copy of the complete map.
        cleared: Robot -> cells it cleared.
        protected: Robot -> occupied cells within its radius that its own map's walls
            kept (rule 3 of the module docstring).
    """

    grid: OccupancyGrid
    cleared: dict[str, int]
    protected: dict[str, int]

    @property
    def total(self) -> int:
        """Cells cleared in all."""
        return sum(self.cleared.values())


def _densify(xy: FloatArray, step: float) -> FloatArray:
    """The polyline through ``xy`` sampled at most ``step`` apart (vertices kept)."""
    if len(xy) < 2:
        return xy
    seg = np.diff(xy, axis=0)
    n = np.maximum(1, np.ceil(np.hypot(seg[:, 0], seg[:, 1]) / step)).astype(np.int64)
    start = np.repeat(xy[:-1], n, axis=0)
    t = (np.arange(int(n.sum())) - np.repeat(np.cumsum(n) - n, n)) / np.repeat(n, n)
    out: FloatArray = np.vstack((start + t[:, None] * np.repeat(seg, n, axis=0), xy[-1:]))
    return out


def swept_mask(grid: OccupancyGrid, xy: npt.ArrayLike, radius: float) -> BoolArray:
    """Cells of ``grid`` whose centre lies within ``radius`` of the polyline ``xy``.

    The polyline is sampled every half cell; a cell is in the mask when its centre is
    within ``radius`` of the centre of a cell holding a sample.

    Args:
        grid: The grid whose cells are tested (any origin pose).
        xy: ``(N, 2)`` points in the grid's world frame, in order.
        radius: Disc radius in metres (>= 0).

    Raises:
        GeometryError: ``xy`` is not ``(N, 2)`` or holds NaN / infinite values.
        ConfigError: ``radius`` is negative or not finite.
    """
    pts = np.asarray(xy, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 2:
        raise GeometryError(f"trajectory must be (N, 2) points, got shape {pts.shape}")
    if not np.isfinite(pts).all():
        raise GeometryError("trajectory holds NaN or infinite points")
    if not (math.isfinite(radius) and radius >= 0):
        raise ConfigError(f"footprint radius must be finite and >= 0, got {radius}")
    h, w = grid.shape
    res = grid.resolution
    if len(pts) == 0 or h == 0 or w == 0:
        return np.zeros((h, w), np.bool_)
    pad = math.ceil(radius / res) + 1
    local = grid.origin.inverse().apply(_densify(pts, 0.5 * res)) / res
    cells = np.floor(local).astype(np.int64) + pad
    keep = ((cells >= 0) & (cells < [w + 2 * pad, h + 2 * pad])).all(axis=1)
    seed = np.ones((h + 2 * pad, w + 2 * pad), np.bool_)
    seed[cells[keep, 1], cells[keep, 0]] = False
    if seed.all():
        return np.zeros((h, w), np.bool_)
    # distance from each cell's centre to the centre of the nearest cell holding a
    # trajectory point, in metres (within half a cell diagonal of the true distance)
    dist = distance_transform_edt(seed) * res
    inside: BoolArray = dist[pad:pad + h, pad:pad + w] <= radius
    return inside


def _own_occupied(complete: OccupancyGrid, mate: Teammate, margin: int) -> BoolArray:
    own = warp_into(mate.own, mate.transform, complete.origin, complete.resolution,
                    complete.shape)
    occ: BoolArray = own >= _OCC
    if margin > 0 and occ.any():
        kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * margin + 1, 2 * margin + 1))
        occ = cv2.dilate(occ.astype(np.uint8), kernel).astype(np.bool_)
    return occ


def clear_footprints(complete: OccupancyGrid, teammates: Mapping[str, Teammate],
                     radius: float = DEFAULT_RADIUS, own_margin: int = 1) -> FootprintResult:
    """Clear the cells each robot's body swept (see the module docstring for the rules).

    Args:
        complete: The rendered complete map (not changed).
        teammates: Robot id -> its trajectory and own map in the complete frame.
        radius: Footprint radius in metres (the body's half-diagonal).
        own_margin: Cells around the robot's own occupied cells that stay protected.

    Returns:
        The filtered copy of ``complete`` and, per robot, the cells it cleared (a cell
        cleared by two robots counts for the first, in id order) and those its own
        walls protected.

    Raises:
        ConfigError: A negative radius or margin.
        GeometryError: A malformed trajectory.
    """
    if own_margin < 0:
        raise ConfigError(f"own_margin must be >= 0, got {own_margin}")
    data = complete.data.copy()
    cleared: dict[str, int] = {}
    protected: dict[str, int] = {}
    for robot in sorted(teammates):
        mate = teammates[robot]
        traj = np.asarray(mate.trajectory, dtype=np.float64)
        if traj.ndim != 2 or traj.shape[1] not in (2, 3):
            raise GeometryError(f"{robot}: trajectory must be (N, 2) or (N, 3), got "
                                f"{traj.shape}")
        swept = swept_mask(complete, traj[:, :2], radius)
        candidates = swept & (data >= _OCC)
        clear = candidates & ~_own_occupied(complete, mate, own_margin) \
            if candidates.any() else candidates
        data[clear] = FREE
        cleared[robot] = int(np.count_nonzero(clear))
        protected[robot] = int(np.count_nonzero(candidates)) - cleared[robot]
    return FootprintResult(complete.with_data(data), cleared, protected)
