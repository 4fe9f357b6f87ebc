"""World-aligned cell lattice and tiles.

A robot's maps in one epoch share one cell lattice: the first keyframe's origin
is lattice cell ``(0, 0)``, and every later map sits at an integer offset
``(row0, col0)`` in it. A SLAM that grows its map (GMapping, Karto) shifts the
origin by whole cells, so a cell keeps its lattice index and tile ``(i, j)``
always covers lattice cells ``[i*T, (i+1)*T) x [j*T, (j+1)*T)``: a grown map
changes only the tiles that really changed. A shift by a fraction of a cell,
a new resolution or a new rotation has no such relation (:func:`cell_shift`
returns ``None``) and the sender falls back to a keyframe.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from mrgs.geometry import Pose2, wrap_angle
from mrgs.grid import UNKNOWN, CellArray

__all__ = [
    "Placement",
    "TileArray",
    "cell_shift",
    "changed_cells",
    "padded",
    "reframe",
    "tile_hashes",
    "tiles_of",
]

TileArray = npt.NDArray[np.int8]

#: Largest deviation from a whole cell still taken as a whole-cell shift (float noise).
SHIFT_TOLERANCE = 1e-3


@dataclass(frozen=True)
class Placement:
    """Where a map's cells sit in the epoch lattice, and the tile size.

    Attributes:
        row0: Lattice row of the map's row 0.
        col0: Lattice column of the map's column 0.
        height: Rows of the map.
        width: Columns of the map.
        tile: Tile edge in cells.
    """

    row0: int
    col0: int
    height: int
    width: int
    tile: int

    @property
    def tile_origin(self) -> tuple[int, int]:
        """Lattice tile index ``(i0, j0)`` of the first tile covering the map."""
        return (self.row0 // self.tile, self.col0 // self.tile)

    @property
    def tile_shape(self) -> tuple[int, int]:
        """``(rows, cols)`` of tiles covering the map (0 for an empty map)."""
        if self.height == 0 or self.width == 0:
            return (0, 0)
        t = self.tile
        i0, j0 = self.tile_origin
        return ((self.row0 + self.height - 1) // t - i0 + 1,
                (self.col0 + self.width - 1) // t - j0 + 1)

    @property
    def n_tiles(self) -> int:
        """Number of tiles covering the map."""
        ti, tj = self.tile_shape
        return ti * tj


def cell_shift(old_origin: Pose2, old_res: float, new_origin: Pose2, new_res: float
               ) -> tuple[int, int] | None:
    """Whole-cell ``(rows, cols)`` offset of the new origin in the old map's lattice.

    Returns:
        ``(dr, dc)`` such that new cell ``(r, c)`` is old cell ``(r + dr, c + dc)``,
        or ``None`` when resolution or rotation differ or the shift is not a whole
        number of cells.
    """
    if old_res != new_res or abs(wrap_angle(new_origin.theta - old_origin.theta)) > 1e-9:
        return None
    c, s = math.cos(old_origin.theta), math.sin(old_origin.theta)
    dx, dy = new_origin.x - old_origin.x, new_origin.y - old_origin.y
    fc = (c * dx + s * dy) / old_res
    fr = (-s * dx + c * dy) / old_res
    rc, rr = round(fc), round(fr)
    if abs(fc - rc) > SHIFT_TOLERANCE or abs(fr - rr) > SHIFT_TOLERANCE:
        return None
    return (int(rr), int(rc))


def padded(data: CellArray, place: Placement) -> CellArray:
    """The map embedded in its covering tiles (cells outside the map are unknown)."""
    ti, tj = place.tile_shape
    t = place.tile
    out = np.full((ti * t, tj * t), UNKNOWN, np.int8)
    if ti:
        i0, j0 = place.tile_origin
        r, c = place.row0 - i0 * t, place.col0 - j0 * t
        out[r:r + place.height, c:c + place.width] = data
    return out


def tiles_of(pad: CellArray, tile: int) -> TileArray:
    """``(ti, tj, T, T)`` view of a padded map's tiles."""
    h, w = pad.shape
    view: TileArray = pad.reshape(h // tile, tile, w // tile, tile).swapaxes(1, 2)
    return view


def reframe(data: CellArray, old: Placement, new: Placement) -> CellArray:
    """The old map's cells seen through the new map's window (unknown where it has none)."""
    out = np.full((new.height, new.width), UNKNOWN, np.int8)
    r0, r1 = max(old.row0, new.row0), min(old.row0 + old.height, new.row0 + new.height)
    c0, c1 = max(old.col0, new.col0), min(old.col0 + old.width, new.col0 + new.width)
    if r1 > r0 and c1 > c0:
        out[r0 - new.row0:r1 - new.row0, c0 - new.col0:c1 - new.col0] = \
            data[r0 - old.row0:r1 - old.row0, c0 - old.col0:c1 - old.col0]
    return out


def changed_cells(old: CellArray, old_place: Placement, new: CellArray, new_place: Placement
                  ) -> int:
    """Cells of the new map that differ from the old one at the same lattice cell."""
    return int(np.count_nonzero(reframe(old, old_place, new_place) != new))


_MIX = np.uint64(0x9E3779B97F4A7C15)
_weights_cache: dict[int, npt.NDArray[np.uint64]] = {}


def _weights(n: int) -> npt.NDArray[np.uint64]:
    w = _weights_cache.get(n)
    if w is None:
        rng = np.random.Generator(np.random.PCG64(0x6D726773))
        w = rng.integers(0, 2**63, size=n, dtype=np.uint64) * np.uint64(2) + np.uint64(1)
        _weights_cache[n] = w
    return w


def tile_hashes(tiles: TileArray, nbytes: int) -> npt.NDArray[np.uint64]:
    """Per-tile hashes of ``nbytes`` bytes (1..8), row-major over the tile grid.

    A fixed random odd-weighted sum of the cells modulo 2**64 (so any single-cell
    change alters it), then a multiply-xorshift finaliser; the top ``8 * nbytes``
    bits are kept. Cheap and vectorised; it detects change, the signature and the
    whole-map hash guard integrity.
    """
    ti, tj, t, _ = tiles.shape
    flat = tiles.reshape(ti * tj, t * t).view(np.uint8).astype(np.uint64)
    with np.errstate(over="ignore"):
        h = (flat * _weights(t * t)).sum(axis=1, dtype=np.uint64)
        h ^= h >> np.uint64(31)
        h *= _MIX
        h ^= h >> np.uint64(29)
    out: npt.NDArray[np.uint64] = h >> np.uint64(64 - 8 * nbytes)
    return out
