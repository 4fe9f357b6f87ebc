"""Agreement of a map with a ground-truth layout, after a registration of its own.

The layout is a map_server grid of the environment's walls (for the MRL arena, its 0.01 m
Stage model). The map is first registered to it by a dedicated search that does not use
:mod:`mrgs.fusion`, so the figure stays meaningful whatever the fusion does: the map's
wall points are scored against the layout's wall proximity field
``P(u) = exp(-d(u)^2 / 2 sigma^2)`` (``d``: distance to the nearest layout wall, by
Euclidean distance transform), every rotation in 1° steps with the best translation
for each found at once by FFT correlation (Carpin 2008's translation search, here on a
proximity field instead of an occupancy image), then rotations ±1.5° around the best in
0.1° steps with a sharper field. On the registered map, with a tolerance ``tau``:

* ``precision``: the map's wall cells within ``tau`` of a layout wall;
* ``recall``: the layout's wall surface cells (occupied cells with a free 4-neighbour)
  within ``tau`` of a map wall cell;
* ``agreement``: their harmonic mean (F1), 1 for a map that draws exactly the layout.

A map that misses part of the layout (a robot left unplaced) loses recall; walls drawn
where the layout has none (a misplaced robot, obstacles the model lacks) lose precision.

Public API::

    fit = fit_layout(complete_grid, load_map("mrl_arena.yaml"))
    fit.transform, fit.precision, fit.recall, fit.agreement
"""

from __future__ import annotations

import math
from typing import NamedTuple

import cv2
import numpy as np
import numpy.typing as npt
from scipy.ndimage import distance_transform_edt
from scipy.signal import fftconvolve
from scipy.spatial import cKDTree

from mrgs.errors import ConfigError
from mrgs.geometry import FloatArray, Pose2
from mrgs.grid import OccupancyGrid

__all__ = ["LayoutFit", "fit_layout", "outline_recall", "wall_points"]

_OCC = 65


class LayoutFit(NamedTuple):
    """A map registered to a layout, and how well it agrees (see the module docstring)."""

    transform: Pose2
    precision: float
    recall: float
    agreement: float
    tolerance: float
    map_walls: int
    layout_walls: int


def wall_points(grid: OccupancyGrid) -> FloatArray:
    """World ``(N, 2)`` centres of the occupied (``>= 65``) cells of ``grid``."""
    rows, cols = np.nonzero(grid.data >= _OCC)
    return grid.cell_centers(rows, cols)


class _Field(NamedTuple):
    prox: FloatArray   # proximity at cell size `cell`, rows along layout-local +y
    cell: float


def _field(walls_local: FloatArray, shape_m: FloatArray, cell: float, sigma: float) -> _Field:
    w, h = (np.ceil(shape_m / cell).astype(np.int64) + 1).tolist()
    idx = np.floor(walls_local / cell).astype(np.int64)
    ok = (idx[:, 0] >= 0) & (idx[:, 0] < w) & (idx[:, 1] >= 0) & (idx[:, 1] < h)
    free = np.ones((h, w), np.bool_)
    free[idx[ok, 1], idx[ok, 0]] = False
    d = distance_transform_edt(free) * cell
    return _Field(np.exp(-(d * d) / (2.0 * sigma * sigma)), cell)


def _best_shift(f: _Field, q: FloatArray) -> tuple[float, FloatArray]:
    """Best integer shift of points ``q`` on the field: (mean score, layout-local offset)."""
    qmin = q.min(axis=0)
    idx = np.floor((q - qmin) / f.cell).astype(np.int64)
    h, w = int(idx[:, 1].max()) + 1, int(idx[:, 0].max()) + 1
    hist = np.zeros((h, w))
    np.add.at(hist, (idx[:, 1], idx[:, 0]), 1.0)
    corr = fftconvolve(f.prox, hist[::-1, ::-1], mode="full")
    k = int(np.argmax(corr))
    kr, kc = divmod(k, corr.shape[1])
    shift = np.array([kc - (w - 1), kr - (h - 1)], np.float64) * f.cell
    return float(corr[kr, kc]) / len(q), shift - qmin


def _search(f: _Field, pts: FloatArray, thetas: FloatArray) -> tuple[float, float, FloatArray]:
    best = (-1.0, 0.0, np.zeros(2))
    for th in thetas:
        c, s = math.cos(th), math.sin(th)
        q = pts @ np.array([[c, s], [-s, c]])
        score, offset = _best_shift(f, q)
        if score > best[0]:
            best = (score, float(th), offset)
    return best


def _surface(layout: OccupancyGrid) -> npt.NDArray[np.bool_]:
    occ = (layout.data >= _OCC).astype(np.uint8)
    inner = cv2.erode(occ, np.array([[0, 1, 0], [1, 1, 1], [0, 1, 0]], np.uint8),
                      borderType=cv2.BORDER_CONSTANT, borderValue=0)
    out: npt.NDArray[np.bool_] = (occ > 0) & (inner == 0)
    return out


def fit_layout(grid: OccupancyGrid, layout: OccupancyGrid, tolerance: float = 0.10,
               sigma: float = 0.05) -> LayoutFit:
    """Register ``grid`` to ``layout`` and measure their agreement (module docstring).

    Args:
        grid: The map (any frame).
        layout: The ground-truth layout (its walls are its occupied cells).
        tolerance: ``tau`` in metres.
        sigma: Width of the fine proximity field (the coarse search uses twice it).

    Raises:
        ConfigError: A map or the layout has no occupied cell, or a bad tolerance.
    """
    if not (tolerance > 0 and sigma > 0):
        raise ConfigError(f"tolerance and sigma must be > 0, got {tolerance}, {sigma}")
    pts = wall_points(grid)
    lay_pts = wall_points(layout)
    if len(pts) == 0 or len(lay_pts) == 0:
        raise ConfigError("layout fit needs occupied cells in both the map and the layout")
    to_local = layout.origin.inverse()
    local = to_local.apply(lay_pts)
    extent = np.array([layout.width, layout.height], np.float64) * layout.resolution
    centre = pts.mean(axis=0)
    p0 = pts - centre
    coarse = _field(local, extent, max(layout.resolution, sigma), 2.0 * sigma)
    _, th, _ = _search(coarse, p0, np.radians(np.arange(0.0, 360.0, 1.0)))
    fine = _field(local, extent, max(layout.resolution, 0.5 * sigma), sigma)
    _, th, offset = _search(fine, p0, th + np.radians(np.arange(-1.5, 1.55, 0.1)))
    # layout-local = R(th) (p - centre) + offset; the transform maps map -> layout world
    rot = Pose2(0.0, 0.0, th)
    t_local = Pose2(float(offset[0]), float(offset[1]), 0.0) @ rot @ Pose2(
        float(-centre[0]), float(-centre[1]), 0.0)
    transform = layout.origin @ t_local
    placed = t_local.apply(pts)
    near = _near_walls(placed, layout, tolerance)
    rows, cols = np.nonzero(_surface(layout))
    surf = to_local.apply(layout.cell_centers(rows, cols))
    precision = float(near.mean())
    recall = _recall(placed, surf, tolerance)
    f1 = 2 * precision * recall / (precision + recall) if precision + recall > 0 else 0.0
    return LayoutFit(transform, precision, recall, f1, tolerance, len(pts), len(surf))


def _near_walls(points: FloatArray, layout: OccupancyGrid, tolerance: float
                ) -> npt.NDArray[np.bool_]:
    """Whether each layout-local point lies within ``tolerance`` of a layout wall.

    The distance field is padded beyond the layout's border by the tolerance, so a wall
    drawn just outside an outer wall still counts as agreeing.
    """
    pad = math.ceil(tolerance / layout.resolution) + 1
    walls = np.pad(layout.data >= _OCC, pad, constant_values=False)
    dist = distance_transform_edt(~walls) * layout.resolution
    idx = np.floor(points / layout.resolution).astype(np.int64) + pad
    inside = ((idx >= 0) & (idx < [walls.shape[1], walls.shape[0]])).all(axis=1)
    near = np.zeros(len(points), np.bool_)
    near[inside] = dist[idx[inside, 1], idx[inside, 0]] <= tolerance
    return near


def _recall(points: FloatArray, targets: FloatArray, tolerance: float) -> float:
    """Fraction of ``targets`` within ``tolerance`` of one of ``points``."""
    if len(targets) == 0 or len(points) == 0:
        return 0.0
    found, _ = cKDTree(points).query(targets, distance_upper_bound=tolerance)
    return float(np.isfinite(found).mean())


def outline_recall(grid: OccupancyGrid, transform: Pose2, layout: OccupancyGrid,
                   tolerance: float = 0.10) -> float:
    """Recall of the layout's largest wall component (an arena's outer wall) alone.

    Args:
        grid: The map.
        transform: The map's frame -> the layout's frame (:attr:`LayoutFit.transform`).
        layout: The ground-truth layout.
        tolerance: ``tau`` in metres.
    """
    occ = (layout.data >= _OCC).astype(np.uint8)
    n, labels, stats, _ = cv2.connectedComponentsWithStats(occ, connectivity=8)
    if n < 2:
        return 0.0
    biggest = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    rows, cols = np.nonzero(labels == biggest)
    return _recall(transform.apply(wall_points(grid)), layout.cell_centers(rows, cols),
                   tolerance)
