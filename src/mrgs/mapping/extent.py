"""The size of a known-pose map before building it, and the resolution that gives a size.

The mapper crops its grid to the known cells (:meth:`mrgs.mapping.Mapper.grid`). Every
known cell lies on a traced beam, so the crop is exactly the lattice bounding box of the
beams' start and end cells: its shape at any resolution follows from the beam end points
alone, without tracing a single beam. That makes "the resolution at which this log's map
has ``n`` cells" a cheap one-dimensional search.

Public API::

    lo, hi = traced_bounds(scans, config)          # (2,) world xy minimum and maximum
    rows, cols = cropped_shape(lo, hi, 0.05)       # the cropped map's shape at 0.05 m
    res = resolution_for_cells(scans, 9_732_096)   # the resolution giving closest to n cells
"""

from __future__ import annotations

import math

import numpy as np

from mrgs.errors import ConfigError
from mrgs.geometry import FloatArray
from mrgs.io.carmen import Scans
from mrgs.mapping.logodds import Mapper, MapperConfig

__all__ = ["cropped_shape", "resolution_for_cells", "traced_bounds"]


def traced_bounds(scans: Scans, config: MapperConfig | None = None) -> tuple[FloatArray,
                                                                              FloatArray]:
    """World ``(x, y)`` minimum and maximum over the start and end of every traced beam.

    Raises:
        ConfigError: No beam of ``scans`` would be traced.
    """
    start, _, end, _, _ = Mapper(config).segments(scans)
    if start.shape[0] == 0:
        raise ConfigError("no beam to trace: the map would be empty")
    pts = np.concatenate((start, end))
    lo: FloatArray = pts.min(axis=0)
    hi: FloatArray = pts.max(axis=0)
    return lo, hi


def cropped_shape(lo: FloatArray, hi: FloatArray, resolution: float) -> tuple[int, int]:
    """``(rows, cols)`` of the map cropped to the lattice cells spanning ``lo``..``hi``."""
    c0, r0 = np.floor(lo / resolution).astype(np.int64)
    c1, r1 = np.floor(hi / resolution).astype(np.int64)
    return int(r1 - r0 + 1), int(c1 - c0 + 1)


def resolution_for_cells(scans: Scans, cells: int, config: MapperConfig | None = None,
                         lowest: float = 1e-3, highest: float = 10.0) -> float:
    """The resolution in ``[lowest, highest]`` whose cropped map has closest to ``cells`` cells.

    The cell count falls (by lattice steps) as the resolution grows, so a bisection
    on the resolution brackets the target; the closer end of the final bracket wins.

    Raises:
        ConfigError: ``cells`` is not positive, or the bracket is empty.
    """
    if cells < 1:
        raise ConfigError(f"target cell count must be positive, got {cells}")
    if not 0 < lowest < highest:
        raise ConfigError(f"resolution bracket must satisfy 0 < lowest < highest, got "
                          f"{lowest}, {highest}")
    lo_xy, hi_xy = traced_bounds(scans, config)

    def count(res: float) -> int:
        rows, cols = cropped_shape(lo_xy, hi_xy, res)
        return rows * cols

    a, b = math.log(lowest), math.log(highest)
    for _ in range(80):
        mid = 0.5 * (a + b)
        if count(math.exp(mid)) >= cells:
            a = mid
        else:
            b = mid
    ra, rb = math.exp(a), math.exp(b)
    return ra if abs(count(ra) - cells) <= abs(count(rb) - cells) else rb
