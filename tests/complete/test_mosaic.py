"""The one renderer: walls neither vanish nor double under rotation and sub-cell shifts."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from mrgs.complete.mosaic import MAX_CELLS, render_mosaic
from mrgs.errors import FusionError
from mrgs.geometry import Pose2
from mrgs.grid import OccupancyGrid

RES = 0.05


def walls() -> OccupancyGrid:
    """Free space crossed by two one-cell walls, an L and a lone post."""
    d = np.zeros((60, 60), np.int8)
    d[30, 5:55] = 100
    d[5:55, 20] = 100
    d[50, 50] = 100
    return OccupancyGrid(d, RES, Pose2(-1.0, 0.5, 0.0))


def wall_count(grid: OccupancyGrid) -> int:
    return int(np.count_nonzero(grid.data == 100))


poses = st.builds(Pose2, st.floats(-3, 3), st.floats(-3, 3), st.floats(-3.2, 3.2))
half_cells = st.integers(-40, 40).map(lambda k: k * RES / 2)


def wall_centres(grid: OccupancyGrid, to_common: Pose2) -> np.ndarray:
    rows, cols = np.nonzero(grid.data == 100)
    return to_common.apply(grid.cell_centers(rows, cols))


@given(poses)
def test_every_wall_cell_is_drawn_and_no_wall_is_invented(t: Pose2) -> None:
    g = walls()
    m = render_mosaic([g], [t])
    src, out = wall_centres(g, t), wall_centres(m, Pose2())
    gap = np.linalg.norm(src[:, None, :] - out[None, :, :], axis=2)
    # a wall cell is drawn where its centre falls or where an output centre falls in it:
    # either way an output wall centre lies within half a cell diagonal of its own
    reach = RES * np.sqrt(0.5) * (1 + 1e-6)
    assert gap.min(axis=1).max() <= reach
    assert gap.min(axis=0).max() <= reach


@given(poses)
def test_rotated_walls_are_not_thickened(t: Pose2) -> None:
    # nearest-neighbour sampling of a rotated one-cell wall draws at most ~1.41 cells per
    # wall cell near 45 degrees (3000 random poses: mean 1.05, max 1.41); a coverage rule
    # ("a quarter of the cell is wall") draws 1.5 to 1.75
    g = walls()
    assert wall_count(render_mosaic([g], [t])) <= 1.45 * wall_count(g)


@given(half_cells, half_cells)
def test_a_shift_by_half_cells_moves_walls_without_doubling(dx: float, dy: float) -> None:
    g = walls()
    m = render_mosaic([g], [Pose2(dx, dy, 0.0)])
    assert wall_count(m) == wall_count(g)
    assert np.count_nonzero(m.data == 0) == np.count_nonzero(g.data == 0)


def test_identity_keeps_every_cell_and_fuses_occupied_over_free_over_unknown() -> None:
    g = walls()
    assert render_mosaic([g], [Pose2()], margin=0).equals(g)
    a = OccupancyGrid(np.array([[0, 0, -1, 100, -1]], np.int8), 1.0)
    b = OccupancyGrid(np.array([[100, -1, 0, 0, -1]], np.int8), 1.0)
    fused = render_mosaic([a, b], [Pose2(), Pose2()], margin=0)
    assert fused.data[0].tolist() == [100, 0, 0, 100, -1]


def test_bad_inputs_are_fusion_errors() -> None:
    g = walls()
    with pytest.raises(FusionError, match="at least one"):
        render_mosaic([], [])
    with pytest.raises(FusionError, match="transforms"):
        render_mosaic([g], [])
    with pytest.raises(FusionError, match=str(MAX_CELLS)):
        render_mosaic([g, g], [Pose2(), Pose2(1e4, 1e4, 0.0)])
