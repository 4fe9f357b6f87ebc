"""Perturbations that make one map of a pair look like another robot's or SLAM's.

Each keeps B's world frame (so a pair's ground truth still holds) and changes its
cells the way real maps differ: walls thicker (``dilate-k``: occupied grown by
``k`` cells into known space), walls thinner (``thin``: every occupied cell that
borders free space on one side and occupied on the other becomes free, as a
mapper with a shorter hit kernel draws it), walls offset by a cell (``shift``),
salt noise (``salt``: 2 % of free cells flipped to occupied, 10 % of walls removed),
and another resolution (``resample-r``: the grid rebuilt at ``r`` times its cell
size, occupied winning when coarsening).
"""

from __future__ import annotations

import cv2
import numpy as np

from mrgs.fusion.resample import resample
from mrgs.grid import FREE, OCCUPIED, OccupancyGrid

__all__ = ["PERTURBATIONS", "perturb"]

#: Names accepted by :func:`perturb`.
PERTURBATIONS: tuple[str, ...] = ("dilate-1", "dilate-2", "thin", "shift", "salt",
                                  "resample-2", "resample-0.5")


def _dilate(grid: OccupancyGrid, k: int) -> OccupancyGrid:
    occ = (grid.data >= 65).astype(np.uint8)
    grown = cv2.dilate(occ, np.ones((2 * k + 1, 2 * k + 1), np.uint8)).astype(bool)
    out = grid.data.copy()
    out[grown & (grid.data >= 0)] = OCCUPIED
    return grid.with_data(out)


def _thin(grid: OccupancyGrid) -> OccupancyGrid:
    occ = (grid.data >= 65).astype(np.uint8)
    free = ((grid.data >= 0) & (grid.data <= 25)).astype(np.uint8)
    cross = np.array([[0, 1, 0], [1, 0, 1], [0, 1, 0]], np.uint8)
    near_free = cv2.dilate(free, cross).astype(bool)
    near_occ = cv2.filter2D(occ, -1, cross.astype(np.float32), borderType=cv2.BORDER_CONSTANT)
    # a wall cell on the free side of a wall at least two cells thick
    drop = occ.astype(bool) & near_free & (near_occ >= 2)
    out = grid.data.copy()
    out[drop] = FREE
    return grid.with_data(out)


def _shift(grid: OccupancyGrid, rng: np.random.Generator) -> OccupancyGrid:
    dr, dc = [(0, 1), (1, 0), (0, -1), (-1, 0)][int(rng.integers(0, 4))]
    occ = grid.data >= 65
    moved = np.roll(np.roll(occ, dr, axis=0), dc, axis=1)
    out = grid.data.copy()
    out[occ] = FREE
    out[moved & (grid.data >= 0)] = OCCUPIED
    return grid.with_data(out)


def _salt(grid: OccupancyGrid, rng: np.random.Generator) -> OccupancyGrid:
    out = grid.data.copy()
    free = (out >= 0) & (out <= 25)
    occ = out >= 65
    out[occ & (rng.random(out.shape) < 0.10)] = FREE
    out[free & (rng.random(out.shape) < 0.02)] = OCCUPIED
    return grid.with_data(out)


def perturb(grid: OccupancyGrid, name: str, rng: np.random.Generator) -> OccupancyGrid:
    """``grid`` perturbed by the perturbation ``name`` (see :data:`PERTURBATIONS`).

    Raises:
        ValueError: Unknown perturbation.
    """
    if name.startswith("dilate-"):
        return _dilate(grid, int(name.split("-")[1]))
    if name == "thin":
        return _thin(grid)
    if name == "shift":
        return _shift(grid, rng)
    if name == "salt":
        return _salt(grid, rng)
    if name.startswith("resample-"):
        return resample(grid, grid.resolution * float(name.split("-")[1]))
    raise ValueError(f"unknown perturbation {name!r} (known: {', '.join(PERTURBATIONS)})")
