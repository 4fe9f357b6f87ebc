"""Render occupancy grids into one frame: the one renderer of mrgs.

``mrgs fuse`` (:func:`mrgs.fusion.merge`), ``mrgs merge`` and the robots' complete maps
(:mod:`mrgs.complete.tree`), the mission's agreement check and the dashboard
(:class:`mrgs.dashboard.compose.LayerComposer`) all draw their cells here, so they agree
cell for cell.

*Canvas.* Axis-aligned in the common frame, its cell lattice through the frame's origin,
covering every input grid (whole grids, so the extent stays put while maps fill in) plus
``margin`` unknown cells.

*Layer.* Each input is warped once, from its own known cells (its :meth:`crop`) into the
window of the canvas they can reach:

* nearest neighbour (each canvas cell takes the input cell under its centre, so values
  are never invented), and
* a forward splat of the wall cells (``>=`` :data:`OCCUPIED_SPLAT`) that lookup skipped:
  inverse nearest-neighbour sampling of a rotated grid misses some input cells, and each
  missed wall cell is drawn once, in the canvas cell under its own centre. So every wall
  cell appears, no obstacle vanishes under rotation, and a wall the lookup already drew is
  not drawn a second time beside itself (a coverage rule such as "a quarter of the cell is
  wall" doubles one-cell walls on half-cell offsets).

*Fusion.* Layers are fused cell by cell with *occupied over free over unknown*: the
maximum of the known values (``-1 < 0 (free) <= p <= 100 (occupied)``). For probabilistic
inputs this keeps the most conservative estimate, which is what a planner wants from a map
built by several robots.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import cv2
import numpy as np
import numpy.typing as npt

from mrgs.errors import FusionError
from mrgs.geometry import FloatArray, Pose2
from mrgs.grid import UNKNOWN, CellArray, OccupancyGrid

__all__ = [
    "MAX_CELLS",
    "OCCUPIED_SPLAT",
    "Canvas",
    "Layer",
    "compose",
    "grid_corners",
    "nearest_source",
    "pixel_to_local",
    "render_layer",
    "render_mosaic",
    "warp_cells",
    "warp_into",
]

#: Largest canvas (cells) a mosaic may allocate; a wrong transform far away must not
#: exhaust memory.
MAX_CELLS = 64_000_000

#: Cells at or above this occupancy are also splatted forward when warping.
OCCUPIED_SPLAT = 50


def pixel_to_local(resolution: float, factor: int = 1) -> FloatArray:
    """Matrix mapping pixel ``(col, row)`` at pooling ``factor`` to local metres.

    Cell centres sit at integer pixels: ``local = (pixel + 0.5) * factor * resolution``.
    """
    s = resolution * factor
    return np.array([[s, 0.0, 0.5 * s], [0.0, s, 0.5 * s], [0.0, 0.0, 1.0]])


def warp_cells(src: OccupancyGrid, dst_shape: tuple[int, int], src_from_dst: FloatArray,
               ) -> npt.NDArray[np.int8]:
    """Resample ``src`` cells onto a ``dst_shape`` pixel grid (nearest cell).

    Args:
        src: The grid whose cells are resampled.
        dst_shape: ``(rows, cols)`` of the output.
        src_from_dst: 3x3 matrix mapping output pixel coordinates into ``src``'s.

    Returns:
        int8 cells; outside ``src`` they are unknown.
    """
    rows, cols = dst_shape
    if rows == 0 or cols == 0 or src.data.size == 0:
        return np.full((rows, cols), UNKNOWN, np.int8)
    shifted = (src.data.astype(np.int16) + 1).astype(np.uint8)
    out = cv2.warpAffine(shifted, src_from_dst[:2].astype(np.float64), (cols, rows),
                         flags=cv2.INTER_NEAREST | cv2.WARP_INVERSE_MAP,
                         borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    result: npt.NDArray[np.int8] = (out.astype(np.int16) - 1).astype(np.int8)
    return result


def grid_corners(grid: OccupancyGrid, transform: Pose2 | None = None) -> FloatArray:
    """The four corners of ``grid`` in its world frame mapped by ``transform``, shape (4, 2)."""
    w = grid.width * grid.resolution
    h = grid.height * grid.resolution
    local = np.array([[0.0, 0.0], [w, 0.0], [w, h], [0.0, h]])
    t = transform if transform is not None else Pose2()
    return (t @ grid.origin).apply(local)


def nearest_source(src_shape: tuple[int, int], dst_shape: tuple[int, int],
                   src_from_dst: FloatArray) -> tuple[npt.NDArray[np.int64],
                                                      npt.NDArray[np.int64]]:
    """For each output pixel, the ``(row, col)`` of the source cell nearest its centre.

    The same nearest-neighbour lookup :func:`warp_cells` does (OpenCV's, so ties fall the
    same way), returned as indices: ``-1`` where the pixel falls outside the source.
    """
    h, w = src_shape
    dtype = np.uint16 if max(h, w) < 65535 else np.float32
    index = np.empty((h, w, 2), dtype)
    index[..., 0] = np.arange(1, w + 1, dtype=dtype)[None, :]
    index[..., 1] = np.arange(1, h + 1, dtype=dtype)[:, None]
    out = cv2.warpAffine(index, src_from_dst[:2].astype(np.float64),
                         (dst_shape[1], dst_shape[0]),
                         flags=cv2.INTER_NEAREST | cv2.WARP_INVERSE_MAP,
                         borderMode=cv2.BORDER_CONSTANT, borderValue=(0, 0, 0, 0))
    return out[..., 1].astype(np.int64) - 1, out[..., 0].astype(np.int64) - 1


def warp_into(grid: OccupancyGrid, transform: Pose2, canvas_origin: Pose2,
              resolution: float, shape: tuple[int, int]) -> CellArray:
    """Warp ``grid`` into a canvas; ``transform`` maps the grid's world frame into the canvas frame.

    Nearest neighbour, plus each wall cell the lookup skipped drawn once in the canvas cell
    under its centre (see the module docstring).

    Args:
        grid: The grid to warp.
        transform: Grid world frame -> canvas world frame.
        canvas_origin: Pose of the canvas's cell (0, 0) corner in the canvas world frame.
        resolution: Canvas resolution (m/cell).
        shape: Canvas ``(height, width)``.

    Returns:
        An int8 array of ``shape``: the grid's cells, -1 where it has none.
    """
    h, w = shape
    out = np.full(shape, UNKNOWN, np.int8)
    if grid.width == 0 or grid.height == 0 or h == 0 or w == 0:
        return out
    # dst pixel -> canvas local -> canvas world -> grid world -> grid local -> src pixel
    dst_to_world = canvas_origin.matrix() @ pixel_to_local(resolution)
    world_to_src = np.linalg.inv(pixel_to_local(grid.resolution)) @ grid.origin.inverse().matrix()
    m = world_to_src @ transform.inverse().matrix() @ dst_to_world
    src_rows, src_cols = nearest_source(grid.shape, shape, m)
    inside = src_rows >= 0
    sr, sc = src_rows[inside], src_cols[inside]
    out[inside] = grid.data[sr, sc]
    skipped = grid.data >= OCCUPIED_SPLAT
    skipped[sr, sc] = False
    rows, cols = np.nonzero(skipped)
    if rows.size:
        pts = (canvas_origin.inverse() @ transform).apply(grid.cell_centers(rows, cols))
        idx = np.floor(pts / resolution).astype(np.int64)
        ok = (idx[:, 0] >= 0) & (idx[:, 0] < w) & (idx[:, 1] >= 0) & (idx[:, 1] < h)
        np.maximum.at(out, (idx[ok, 1], idx[ok, 0]), grid.data[rows[ok], cols[ok]])
    return out


@dataclass(frozen=True)
class Canvas:
    """The output lattice of a mosaic: cell (0, 0) corner, resolution and ``(rows, cols)``."""

    origin: Pose2
    resolution: float
    shape: tuple[int, int]

    @classmethod
    def around(cls, grids: Sequence[OccupancyGrid], transforms: Sequence[Pose2],
               resolution: float, margin: int = 2) -> Canvas:
        """The canvas holding every (whole) grid placed by its transform, plus ``margin``.

        Raises:
            FusionError: The canvas would exceed :data:`MAX_CELLS`.
        """
        res = float(resolution)
        corners = np.vstack([grid_corners(g, t) for g, t in zip(grids, transforms, strict=True)])
        lo = np.floor(corners.min(axis=0) / res + 1e-6) - margin
        hi = np.ceil(corners.max(axis=0) / res - 1e-6) + margin
        w, h = int(hi[0] - lo[0]), int(hi[1] - lo[1])
        if w * h > MAX_CELLS:
            raise FusionError(f"mosaic of {w}x{h} cells exceeds the limit of {MAX_CELLS} cells")
        return cls(Pose2(float(lo[0] * res), float(lo[1] * res), 0.0), res, (h, w))


@dataclass(frozen=True)
class Layer:
    """One grid's known cells warped into a window ``[row0:, col0:]`` of a canvas."""

    row0: int
    col0: int
    cells: CellArray


def render_layer(grid: OccupancyGrid, transform: Pose2, canvas: Canvas) -> Layer | None:
    """``grid``'s known cells warped into the window of ``canvas`` they can reach.

    Returns:
        The layer, or ``None`` when the grid has no known cell on the canvas.
    """
    known = grid.crop()
    if known.width == 0 or known.height == 0:
        return None
    res = canvas.resolution
    rows, cols = canvas.shape
    # the window of canvas cells the known cells can reach, one cell of slack
    c = (canvas.origin.inverse() @ transform).apply(grid_corners(known)) / res
    col0 = max(0, math.floor(c[:, 0].min()) - 1)
    row0 = max(0, math.floor(c[:, 1].min()) - 1)
    col1 = min(cols, math.ceil(c[:, 0].max()) + 1)
    row1 = min(rows, math.ceil(c[:, 1].max()) + 1)
    if col1 <= col0 or row1 <= row0:
        return None
    origin = canvas.origin @ Pose2(col0 * res, row0 * res, 0.0)
    return Layer(row0, col0, warp_into(known, transform, origin, res, (row1 - row0, col1 - col0)))


def compose(canvas: Canvas, layers: Iterable[Layer | None], frame_id: str = "map",
            stamp: float = 0.0) -> OccupancyGrid:
    """Fuse layers into the canvas: the maximum of the known values per cell."""
    out = np.full(canvas.shape, UNKNOWN, np.int8)
    for layer in layers:
        if layer is None:
            continue
        lh, lw = layer.cells.shape
        view = out[layer.row0:layer.row0 + lh, layer.col0:layer.col0 + lw]
        np.maximum(view, layer.cells, out=view)
    return OccupancyGrid(out, canvas.resolution, canvas.origin, frame_id, stamp)


def render_mosaic(grids: Sequence[OccupancyGrid], transforms: Sequence[Pose2],
                  resolution: float | None = None, frame_id: str = "map",
                  margin: int = 2) -> OccupancyGrid:
    """Fuse ``grids`` into one axis-aligned grid of the common frame.

    Args:
        grids: Input grids.
        transforms: For each grid, its world frame -> the common frame.
        resolution: Output resolution; default: that of the first grid.
        frame_id: Frame name of the output.
        margin: Unknown cells kept around the union of the inputs.

    Raises:
        FusionError: No grids, mismatched lengths, or a canvas larger than :data:`MAX_CELLS`.
    """
    if len(grids) != len(transforms):
        raise FusionError(f"{len(grids)} grids but {len(transforms)} transforms")
    if not grids:
        raise FusionError("render_mosaic needs at least one grid")
    res = float(resolution if resolution is not None else grids[0].resolution)
    live = [(g, t) for g, t in zip(grids, transforms, strict=True) if g.width and g.height]
    if not live:
        return OccupancyGrid(np.zeros((0, 0), np.int8), res, Pose2(), frame_id)
    canvas = Canvas.around([g for g, _ in live], [t for _, t in live], res, margin)
    layers = (render_layer(g, t, canvas) for g, t in live)
    return compose(canvas, layers, frame_id, max(g.stamp for g, _ in live))
