"""Per-map preprocessing shared by every alignment method (computed once per map)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any, TypeVar

import cv2
import numpy as np
import numpy.typing as npt

from mrgs.fusion.verify import FREE, walls
from mrgs.geometry import FloatArray
from mrgs.grid import OccupancyGrid

__all__ = ["MapView", "pool"]

BoolArray = npt.NDArray[np.bool_]
T = TypeVar("T")


def pool(mask: BoolArray, factor: int, mode: str) -> BoolArray:
    """Pool a boolean image by ``factor`` (``"any"`` or ``"all"`` of each block).

    Blocks past the border are padded with ``False``.
    """
    if factor == 1:
        return mask.copy()
    h, w = mask.shape
    hc, wc = -(-h // factor), -(-w // factor)
    padded = np.zeros((hc * factor, wc * factor), bool)
    padded[:h, :w] = mask
    blocks = padded.reshape(hc, factor, wc, factor)
    out = blocks.any(axis=(1, 3)) if mode == "any" else blocks.all(axis=(1, 3))
    return np.asarray(out, dtype=bool)


@dataclass(eq=False)
class MapView:
    """A map cropped to its known cells, with its masks and occupied points.

    Attributes:
        grid: The cropped grid (its world frame is the input's).
    """

    grid: OccupancyGrid
    _memo: dict[Any, Any] = field(default_factory=dict, repr=False)

    @classmethod
    def of(cls, grid: OccupancyGrid) -> MapView:
        """View of ``grid`` cropped to the bounding box of its known cells."""
        return cls(grid.crop())

    @cached_property
    def occupied(self) -> BoolArray:
        """Wall cells: occupied (``>= 65``) without isolated specks (the map's own noise,
        :func:`mrgs.fusion.verify.walls`), so that stray returns neither vote in the
        search nor pull the refinement."""
        return walls(self.grid.data)

    @cached_property
    def free(self) -> BoolArray:
        """Free cells (``0..25``)."""
        d = self.grid.data
        out: BoolArray = (d >= 0) & (d <= FREE)
        return out

    @cached_property
    def n_known(self) -> int:
        """Number of known cells."""
        return int(np.count_nonzero(self.grid.data >= 0))

    @cached_property
    def pixels(self) -> FloatArray:
        """``(N, 2)`` pixel coordinates ``(col, row)`` of occupied cells."""
        rows, cols = np.nonzero(self.occupied)
        return np.column_stack((cols, rows)).astype(np.float64)

    @cached_property
    def points(self) -> FloatArray:
        """``(N, 2)`` local metric coordinates of occupied cell centres."""
        out: FloatArray = (self.pixels + 0.5) * self.grid.resolution
        return out

    @cached_property
    def _nearest_index(self) -> npt.NDArray[np.int64]:
        """Per cell (flattened), the index in :attr:`points` of the nearest occupied cell,
        or -1 on unknown cells."""
        _, labels = cv2.distanceTransformWithLabels(
            (~self.occupied).view(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_5,
            labelType=cv2.DIST_LABEL_PIXEL)
        out = np.asarray(labels, np.int64) - 1
        out[self.grid.data < 0] = -1
        return out.ravel()

    def nearest(self, points: FloatArray, gate: float) -> tuple[FloatArray, npt.NDArray[np.int64]]:
        """Nearest occupied point of each local point, by the cell it falls in.

        A distance transform with labels (computed once per map) gives every cell
        its nearest occupied cell, so a query is one lookup instead of a KD-tree
        search. Points off the grid or on an unknown cell (a wall of the other map
        there has no counterpart and would pull the fit towards unrelated walls near
        the frontier), or farther than ``gate``, get distance ``inf`` (their index
        is then meaningless).

        Returns:
            ``(distance, index into points)``.
        """
        h, w = self.grid.shape
        cells = np.floor(points / self.grid.resolution).astype(np.int64)
        cx, cy = cells[:, 0], cells[:, 1]
        inside = (cx >= 0) & (cx < w) & (cy >= 0) & (cy < h)
        idx = np.full(points.shape[0], -1, np.int64)
        idx[inside] = self._nearest_index[cy[inside] * w + cx[inside]]
        ok = idx >= 0
        idx[~ok] = 0
        diff = points - self.points[idx]
        dist = np.sqrt(np.einsum("ij,ij->i", diff, diff))
        dist[~ok | (dist > gate)] = np.inf
        return dist, idx

    def memo(self, key: Any, make: Callable[[], T]) -> T:
        """``make()``, computed once per view and ``key`` (pooled masks, a method's per-map
        features: both search directions of a pair use the same views)."""
        if key not in self._memo:
            self._memo[key] = make()
        out: T = self._memo[key]
        return out

    def coarse(self, factor: int) -> tuple[BoolArray, BoolArray]:
        """``(occupied, free)`` pooled by ``factor``: any cell occupied; all cells free."""
        def make() -> tuple[BoolArray, BoolArray]:
            occ = pool(self.occupied, factor, "any")
            return occ, pool(self.free, factor, "all") & ~occ

        return self.memo(("coarse", factor), make)
