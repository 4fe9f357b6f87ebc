"""Wall-thickness normalisation of a pair of maps before alignment and verification.

Two robots' maps of one building rarely draw walls equally thick: another SLAM's
hit kernel, a coarser resolution resampled with occupied winning, or a blurrier
sensor adds a cell or two on each side. Both the search (Hough spectrum,
correlation, features) and the tolerant wall evidence then see the extra cells of
the thicker map as walls on the other map's free space.

The wall *depth* of a map is measured by a chessboard distance transform from its
free cells, read on its walls (:func:`mrgs.fusion.verify.walls`): on the ridge of a
wall (cells whose distance to free space is a local maximum) the distance is the
number of cell layers between the free space and the wall's centre line (1 for walls
one or two cells thick, 2 for three or four, ...; an outer wall with unknown space
behind it counts its whole thickness, since it grows on its free side only). When
one map's mean ridge depth exceeds the other's by ``k >= 1`` whole layers (less 0.05
of estimation noise), the thicker map's walls are peeled by ``k`` layers from their
surface: the peeled cells become free (what a thinner mapper would have drawn: they
lie between the wall's core and the free space it faces), while the ridge itself is
always kept, so no wall vanishes and a wall that is locally thinner than the mean
keeps its centre line. The thicker map's specks (stray returns), grown into blobs by
the same extra layers, would no longer be set aside as noise; blobs that fit in a
speck grown by ``k`` become uncertain cells. Maps of equal thickness are returned
unchanged.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
import numpy.typing as npt

from mrgs.fusion.verify import FREE as FREE_MAX
from mrgs.fusion.verify import walls
from mrgs.grid import FREE, OccupancyGrid

__all__ = ["UNCERTAIN", "half_width", "match_thickness", "peel"]

#: Fewest ridge cells for a thickness estimate (fewer: the map is treated as thin).
_MIN_RIDGE = 30
_BOX = np.ones((3, 3), np.uint8)
#: Depth (cells) past which a wall cell counts as this deep (walls deep in unknown space).
_MAX_DEPTH = 5.0
#: Estimation noise of the mean ridge depth forgiven when counting whole layers.
_SLACK = 0.05
#: Value of a cell that is known but neither free nor occupied (between the thresholds).
UNCERTAIN = 50


def _depth(data: npt.NDArray[np.int8], wall: npt.NDArray[np.bool_]) -> npt.NDArray[np.float32]:
    """Chessboard distance of each wall cell to the nearest free cell, at most
    :data:`_MAX_DEPTH` (0 off walls).

    Measured from free space only: a wall with unknown space behind it (an outer
    wall) grows on its free side alone, and its thickness is what the free side sees.
    """
    free = (data >= 0) & (data <= FREE_MAX)
    dist = cv2.distanceTransform((~free).view(np.uint8), cv2.DIST_C, 3)
    out = np.minimum(np.asarray(dist, np.float32), _MAX_DEPTH)
    out[~wall] = 0.0
    return out


def _ridge(depth: npt.NDArray[np.float32]) -> npt.NDArray[np.bool_]:
    """Wall cells whose depth is a local maximum of their 3x3 neighbourhood."""
    out: npt.NDArray[np.bool_] = (depth > 0) & (depth >= cv2.dilate(depth, _BOX))
    return out


def half_width(grid: OccupancyGrid) -> float:
    """Mean ridge depth of the map's walls (cell layers from surface to centre line).

    1 for walls one or two cells thick everywhere; 0 for a map with too few walls to
    tell.
    """
    if grid.data.size == 0:  # OpenCV's transforms need cells
        return 0.0
    wall = walls(grid.data)
    if not wall.any():
        return 0.0
    depth = _depth(grid.data, wall)
    ridge = depth[_ridge(depth)]
    if ridge.size < _MIN_RIDGE:
        return 0.0
    return float(ridge.mean())


def _grown_specks(wall: npt.NDArray[np.bool_], layers: int) -> npt.NDArray[np.bool_]:
    """Wall components that fit in a square of ``2 * layers + 2`` cells: the specks
    of a map (under :data:`mrgs.fusion.verify.MIN_SPECK` cells, at most 2 x 2) grown
    by the extra layers."""
    _, labels, stats, _ = cv2.connectedComponentsWithStats(wall.view(np.uint8), connectivity=8)
    side = 2 * layers + 2
    small = ((stats[:, cv2.CC_STAT_WIDTH] <= side) & (stats[:, cv2.CC_STAT_HEIGHT] <= side))
    small[0] = False
    out: npt.NDArray[np.bool_] = small[np.asarray(labels, dtype=np.intp)]
    return out


def peel(grid: OccupancyGrid, layers: int) -> OccupancyGrid:
    """``grid`` with its walls peeled by ``layers`` cell layers (ridges kept).

    Peeled cells become free. Wall blobs no larger than a speck grown by ``layers``
    (:func:`_grown_specks`) become *uncertain* (:data:`UNCERTAIN`: known, neither
    free nor occupied), as the map's own specks are set aside by verification;
    unknown cells are untouched.
    """
    if layers <= 0 or grid.data.size == 0:
        return grid
    wall = walls(grid.data)
    depth = _depth(grid.data, wall)
    specks = _grown_specks(wall, layers)
    drop = wall & (depth <= layers) & ~_ridge(depth) & ~specks
    if not drop.any() and not specks.any():
        return grid
    out = grid.data.copy()
    out[drop] = FREE
    out[specks] = UNCERTAIN
    return grid.with_data(out)


def match_thickness(a: OccupancyGrid, b: OccupancyGrid) -> tuple[OccupancyGrid, OccupancyGrid]:
    """``(a, b)`` with the thicker-walled map peeled to the other's wall half-width.

    Both grids must have the same resolution (the caller resamples first).
    """
    wa, wb = half_width(a), half_width(b)
    if wa == 0.0 or wb == 0.0:
        return a, b
    layers = math.floor(abs(wa - wb) + _SLACK)
    if layers == 0:
        return a, b
    if wa > wb:
        return peel(a, layers), b
    return a, peel(b, layers)
