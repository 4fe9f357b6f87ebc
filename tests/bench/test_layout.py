"""Registration of a map to a ground-truth layout, and the agreement figures."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mrgs.bench.layout import fit_layout, outline_recall
from mrgs.complete.mosaic import render_mosaic
from mrgs.errors import ConfigError
from mrgs.geometry import Pose2
from mrgs.grid import OccupancyGrid


def _layout() -> OccupancyGrid:
    """A 4 x 4.5 m arena at 0.01 m: an outer wall with a notch, a box and a short wall."""
    d = np.zeros((450, 400), np.int8)
    d[0, :] = d[-1, :] = d[:, 0] = d[:, -1] = 100
    d[380:, 200:] = -1          # the notch, outside the arena
    d[380, 200:] = 100
    d[380:, 200] = 100
    d[100:140, 80:120] = 100    # a box
    d[250, 250:350] = 100       # a short wall
    return OccupancyGrid(d, 0.01)


def _seen(layout: OccupancyGrid, t: Pose2) -> OccupancyGrid:
    """The layout as a 0.05 m map in another frame (``t``: layout -> map frame)."""
    return render_mosaic([layout], [t], resolution=0.05)


def test_the_registration_recovers_the_frame_and_agrees() -> None:
    layout = _layout()
    t = Pose2(-1.3, 2.2, math.radians(117.0))
    fit = fit_layout(_seen(layout, t), layout)
    err = t @ fit.transform
    assert math.hypot(err.x, err.y) < 0.05 and abs(math.degrees(err.theta)) < 1.0
    assert fit.precision > 0.95 and fit.recall > 0.95 and fit.agreement > 0.95


def test_missing_and_extra_walls_lower_recall_and_precision() -> None:
    layout = _layout()
    t = Pose2(0.4, -0.2, math.radians(30.0))
    full = _seen(layout, t)
    half_cells = full.data.copy()
    centre = t.apply(np.array([[2.0, 2.25]]))[0]
    pts = full.cell_centers(*np.nonzero(np.ones_like(half_cells, bool)))
    right = (pts[:, 0] > centre[0]).reshape(half_cells.shape)
    half_cells[right & (half_cells >= 65)] = 0     # the map saw only half the walls
    half = fit_layout(full.with_data(half_cells), layout)
    extra_cells = full.data.copy()
    rows, cols = full.world_to_cell(t.apply(np.array([[3.0, 1.0]])))[0]
    extra_cells[rows - 8:rows + 8, cols - 8:cols + 8] = 100   # a box the layout lacks
    extra = fit_layout(full.with_data(extra_cells), layout)
    base = fit_layout(full, layout)
    assert half.recall < base.recall - 0.3 and half.precision > 0.9
    assert extra.precision < base.precision - 0.1 and extra.recall > 0.9
    assert outline_recall(full, base.transform, layout) > 0.95


def test_empty_inputs_are_errors() -> None:
    layout = _layout()
    with pytest.raises(ConfigError, match="occupied"):
        fit_layout(layout.with_data(np.zeros((5, 5), np.int8)), layout)
    with pytest.raises(ConfigError, match="tolerance"):
        fit_layout(layout, layout, tolerance=0.0)
