"""Merging two aligned grids into one.

The merged grid lives in A's world frame at A's resolution, drawn by the one renderer
of mrgs (:func:`mrgs.complete.mosaic.render_mosaic`: nearest neighbour plus a forward splat of
wall cells, fused *occupied over free over unknown*), so ``mrgs fuse`` writes the same
cells as ``mrgs merge`` and the robots' complete maps for the same transform. It holds
every known cell of both maps and is cropped to them with a one-cell unknown border.
"""

from __future__ import annotations

from mrgs.complete.mosaic import render_mosaic
from mrgs.errors import FusionError
from mrgs.fusion.types import Merged
from mrgs.geometry import Pose2
from mrgs.grid import OccupancyGrid

__all__ = ["merge"]


def merge(a: OccupancyGrid, b: OccupancyGrid, transform: Pose2) -> Merged:
    """Merge B into A's frame.

    Args:
        a: The reference map (its world frame and resolution are kept).
        b: The other map.
        transform: Maps B's world frame into A's world frame.

    Returns:
        The merged grid and both inputs' transforms into its world frame
        (``transform_a`` is the identity, ``transform_b`` is ``transform``).

    Raises:
        FusionError: ``transform`` is not finite, or the merged map would be too large.
    """
    if not transform.is_finite():
        raise FusionError(f"merge transform is not finite: {tuple(transform)}")
    grid = render_mosaic([a, b], [Pose2(), transform], resolution=a.resolution,
                         frame_id=a.frame_id)
    return Merged(grid.crop(margin=1), Pose2(), transform)
