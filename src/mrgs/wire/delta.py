"""Tiled map deltas: which tiles changed, how they travel, how they are applied.

Both ends embed a map in its covering tiles (:func:`~mrgs.lattice.padded`)
after moving the base map into the new map's window
(:func:`~mrgs.lattice.reframe`); a tile travels when any of its cells
differs. XOR mode sends ``new ^ base`` (mostly zeros, so it compresses well),
absolute mode the new cells (for receivers whose base is only known by hash).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

from mrgs.errors import WireError
from mrgs.grid import CellArray
from mrgs.lattice import padded, reframe, tile_hashes, tiles_of
from mrgs.wire.message import GridInfo, compress

__all__ = [
    "apply_tiles",
    "changed_tiles",
    "diff_tiles",
    "encode_tiles",
    "lattice_tiles",
    "mask_of",
    "tile_digest",
]


def _tiles(info: GridInfo, cells: CellArray) -> npt.NDArray[np.int8]:
    return tiles_of(padded(cells, info.placement), info.tile)


def _pair(base_info: GridInfo, base: CellArray, info: GridInfo, cells: CellArray
          ) -> tuple[CellArray, CellArray]:
    n, t = info.placement.n_tiles, info.tile
    old = _tiles(info, reframe(base, base_info.placement, info.placement)).reshape(n, t, t)
    return old, _tiles(info, cells).reshape(n, t, t)


def changed_tiles(base_info: GridInfo, base: CellArray, info: GridInfo, cells: CellArray
                  ) -> npt.NDArray[np.bool_]:
    """Row-major mask over the new map's tiles: True where a cell differs from the base."""
    old, new = _pair(base_info, base, info, cells)
    changed: npt.NDArray[np.bool_] = (old != new).any(axis=(1, 2))
    return changed


def diff_tiles(base_info: GridInfo, base: CellArray, info: GridInfo, cells: CellArray,
               mask: npt.NDArray[np.bool_] | None = None
               ) -> tuple[npt.NDArray[np.bool_], CellArray, CellArray]:
    """The tiles to send: ``mask`` (default: those that changed), and the ``(k, T, T)``
    new and base contents of those tiles (XOR them for a XOR delta)."""
    old, new = _pair(base_info, base, info, cells)
    if mask is None:
        mask = (old != new).any(axis=(1, 2))
    return mask, np.ascontiguousarray(new[mask]), np.ascontiguousarray(old[mask])


def encode_tiles(tiles: CellArray, tile: int, codecs: Sequence[str]) -> tuple[str, bytes]:
    """Codec name and payload of the tiles stacked as a ``(k*T) x T`` grid (smallest wins)."""
    return compress(np.ascontiguousarray(tiles).tobytes(), tile, codecs)


def apply_tiles(base_info: GridInfo, base: CellArray, info: GridInfo,
                mask: npt.NDArray[np.bool_], tiles: CellArray, xor: bool) -> CellArray:
    """The new map: the base moved into ``info``'s window with the tiles applied.

    Raises:
        WireError: The base and the delta use different lattices (reason ``gap``).
    """
    if base_info.anchor != info.anchor or base_info.tile != info.tile:
        raise WireError("delta is on another lattice than the map held", "gap")
    place = info.placement
    pad = padded(reframe(base, base_info.placement, place), place)
    view = tiles_of(pad, info.tile)
    idx = np.flatnonzero(mask)
    ii, jj = np.divmod(idx, place.tile_shape[1])
    view[ii, jj] = np.bitwise_xor(view[ii, jj], tiles) if xor else tiles
    i0, j0 = place.tile_origin
    r, c = place.row0 - i0 * info.tile, place.col0 - j0 * info.tile
    return np.ascontiguousarray(pad[r:r + place.height, c:c + place.width])


def tile_digest(info: GridInfo, cells: CellArray, nbytes: int) -> npt.NDArray[np.uint64]:
    """Per-tile hashes of a map, row-major over its tiles."""
    return tile_hashes(_tiles(info, cells), nbytes)


def lattice_tiles(info: GridInfo, mask: npt.NDArray[np.bool_]) -> npt.NDArray[np.int32]:
    """``(k, 2)`` lattice indices ``(i, j)`` of the tiles set in ``mask``."""
    i0, j0 = info.placement.tile_origin
    ii, jj = np.divmod(np.flatnonzero(mask), info.placement.tile_shape[1])
    return np.column_stack((ii + i0, jj + j0)).astype(np.int32)


def mask_of(info: GridInfo, tiles: npt.NDArray[np.int32]) -> npt.NDArray[np.bool_]:
    """Mask over ``info``'s tiles of the lattice tile indices listed (others ignored)."""
    ti, tj = info.placement.tile_shape
    i0, j0 = info.placement.tile_origin
    mask = np.zeros(ti * tj, bool)
    if tiles.size:
        ii, jj = tiles[:, 0].astype(np.int64) - i0, tiles[:, 1].astype(np.int64) - j0
        ok = (ii >= 0) & (ii < ti) & (jj >= 0) & (jj < tj)
        mask[ii[ok] * tj + jj[ok]] = True
    return mask
