"""The complete map for the page, re-rendered incrementally from cached per-robot layers.

The dashboard redraws after *each* robot's new map version. :class:`LayerComposer` draws
exactly what :func:`mrgs.complete.mosaic.render_mosaic` draws (the same canvas, the same
:func:`~mrgs.complete.mosaic.render_layer` per robot, the same fusion), but keeps each robot's layer
per version, transform and canvas, so only the robots whose map or placement changed are
warped again.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Sequence

import numpy as np

from mrgs.complete.mosaic import Canvas, Layer, compose, render_layer
from mrgs.errors import FusionError
from mrgs.geometry import Pose2
from mrgs.grid import OccupancyGrid

__all__ = ["Layer", "LayerComposer"]

LayerKey = tuple[object, ...]


class LayerComposer:
    """Renders mosaics like :func:`~mrgs.complete.mosaic.render_mosaic`, reusing unchanged layers.

    Args:
        max_layers: Cached layers kept (least recently used are dropped).
        margin: Unknown cells kept around the union of the inputs.
    """

    def __init__(self, max_layers: int = 64, margin: int = 2) -> None:
        self.max_layers = max_layers
        self.margin = margin
        self._layers: OrderedDict[LayerKey, Layer | None] = OrderedDict()
        self.warps = 0

    def render(self, items: Sequence[tuple[str, int, OccupancyGrid, Pose2]],
               frame_id: str = "map") -> OccupancyGrid:
        """Fuse ``(robot, version, grid, transform)`` items into one grid.

        Transforms map each grid's world frame into the common frame; the resolution is
        that of the first grid.

        Raises:
            FusionError: No items, or a canvas larger than :data:`~mrgs.complete.mosaic.MAX_CELLS`.
        """
        if not items:
            raise FusionError("a complete map needs at least one robot map")
        res = items[0][2].resolution
        live = [it for it in items if it[2].width and it[2].height]
        if not live:
            return OccupancyGrid(np.zeros((0, 0), np.int8), res, Pose2(), frame_id)
        canvas = Canvas.around([g for _, _, g, _ in live], [t for _, _, _, t in live], res,
                               self.margin)
        layers = [self._layer(robot, version, g, t, canvas) for robot, version, g, t in live]
        return compose(canvas, layers, frame_id, max(g.stamp for _, _, g, _ in live))

    def _layer(self, robot: str, version: int, grid: OccupancyGrid, t: Pose2,
               canvas: Canvas) -> Layer | None:
        key: LayerKey = (robot, version, id(grid), tuple(t), tuple(canvas.origin),
                         canvas.resolution, canvas.shape)
        if key in self._layers:
            self._layers.move_to_end(key)
            return self._layers[key]
        layer = render_layer(grid, t, canvas)
        self.warps += layer is not None
        self._layers[key] = layer
        while len(self._layers) > self.max_layers:
            self._layers.popitem(last=False)
        return layer
