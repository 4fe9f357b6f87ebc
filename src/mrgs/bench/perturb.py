"""Perturbations that make one map of a pair look like another robot's or SLAM's.

Each keeps B's world frame (so a pair's ground truth still holds) and changes its
cells the way real maps differ: walls thicker (``dilate-k``: occupied grown by
``k`` cells into known space), walls thinner (``thin``: a wall cell that
borders free space on one side, with two more wall cells behind it on the other,
becomes free, as a mapper with a shorter hit kernel draws it; 1- and 2-cell walls
stay), walls offset by a cell (``shift``),
salt noise (``salt``: 2 % of free cells flipped to occupied, 10 % of walls removed),
and another resolution (``resample-r``: the grid rebuilt at ``r`` times its cell
size, occupied winning when coarsening).
"""

from __future__ import annotations

import cv2
import numpy as np
import numpy.typing as npt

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


def _shifted(mask: npt.NDArray[np.bool_], dr: int, dc: int) -> npt.NDArray[np.bool_]:
    """``mask`` read at ``(r + dr, c + dc)``, False outside the grid."""
    h, w = mask.shape
    out = np.zeros_like(mask)
    out[max(0, -dr):h - max(0, dr), max(0, -dc):w - max(0, dc)] = \
        mask[max(0, dr):h - max(0, -dr), max(0, dc):w - max(0, -dc)]
    return out


def _thin(grid: OccupancyGrid) -> OccupancyGrid:
    """Peel one cell off each free face of walls at least three cells thick.

    A wall cell goes free when, along one axis, free space lies on one side and the
    next two cells on the other side are walls. A 1- or 2-cell wall never qualifies,
    so thin walls stay walls (as a shorter hit kernel draws them) instead of vanishing.
    """
    occ = grid.data >= 65
    free = (grid.data >= 0) & (grid.data <= 25)
    drop = np.zeros_like(occ)
    for dr, dc in ((1, 0), (-1, 0), (0, 1), (0, -1)):
        drop |= (_shifted(free, -dr, -dc) & _shifted(occ, dr, dc)
                 & _shifted(occ, 2 * dr, 2 * dc))
    drop &= occ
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
