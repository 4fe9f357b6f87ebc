"""Teammates' footprints cleared from the complete map: bodies go, walls stay."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given
from hypothesis import strategies as st

from mrgs.complete.footprint import Teammate, clear_footprints, swept_mask
from mrgs.errors import ConfigError, GeometryError
from mrgs.geometry import Pose2
from mrgs.grid import OccupancyGrid

RES = 0.05


def _room() -> np.ndarray:
    """A free 4 x 4 m room, a wall along y = 2.0 and a box far from the path."""
    d = np.zeros((80, 80), np.int8)
    d[40, :] = 100            # the wall, 0.2 m beside the path (inside the 0.3 m radius)
    d[8:12, 18:22] = 100      # a box at (1.0, 0.5), 1.3 m from the path
    return d


def _path() -> np.ndarray:
    x = np.linspace(0.5, 3.5, 61)
    return np.column_stack((x, np.full_like(x, 1.8), np.zeros_like(x)))


def _body(d: np.ndarray, cx: float, cy: float, r: float = 0.15) -> np.ndarray:
    rows, cols = np.mgrid[0:d.shape[0], 0:d.shape[1]]
    return np.hypot((cols + 0.5) * RES - cx, (rows + 0.5) * RES - cy) <= r


def _scene() -> tuple[OccupancyGrid, OccupancyGrid, np.ndarray]:
    own = _room()                       # robot A's own map: walls, never its body
    other = _room()                     # B's map: the same walls, and A's body twice
    body = _body(other, 2.0, 1.8) | _body(other, 3.0, 1.8)
    other[body] = 100
    complete = np.maximum(own, other)   # occupied wins, as in the merge
    return (OccupancyGrid(complete, RES), OccupancyGrid(own, RES), body)


def test_the_body_clears_and_no_wall_does() -> None:
    complete, own, body = _scene()
    before = complete.data.copy()
    out = clear_footprints(complete, {"a": Teammate(_path(), own, Pose2())}, radius=0.3)
    assert np.array_equal(complete.data, before)            # rendering only
    walls = own.data >= 65
    assert (out.grid.data[walls] == 100).all()              # the wall 0.2 m away stays
    assert (out.grid.data[body & ~walls] == 0).all()        # every body cell clears
    assert out.cleared == {"a": int(np.count_nonzero(body & ~walls))}
    assert out.total == out.cleared["a"] > 0
    # the wall cells within the radius of the path are the ones the own map protected
    near_wall = walls & swept_mask(complete, _path()[:, :2], 0.3)
    assert out.protected["a"] >= int(np.count_nonzero(near_wall)) > 0


def test_the_own_margin_absorbs_a_one_cell_misplacement() -> None:
    complete, own, _ = _scene()
    shifted = own.with_data(np.roll(own.data, 1, axis=0))   # own map one cell off
    mate = {"a": Teammate(_path(), shifted, Pose2())}
    wall = complete.data.copy() * 0
    wall[40, 10:70] = 1                                     # wall cells within the radius
    kept = clear_footprints(complete, mate, radius=0.3, own_margin=1).grid.data
    assert (kept[wall == 1] == 100).all()
    lost = clear_footprints(complete, mate, radius=0.3, own_margin=0).grid.data
    assert (lost[wall == 1] == 0).any()                     # why the margin is there


def test_own_map_in_another_frame_is_placed_by_its_transform() -> None:
    complete, own, body = _scene()
    t = Pose2(1.0, -0.5, math.radians(90.0))                # own frame -> complete frame
    own_cells = np.rot90(own.data, k=-1)                    # the same room seen in A's frame
    moved = OccupancyGrid(np.ascontiguousarray(own_cells), RES,
                          t.inverse() @ Pose2(0.0, 4.0, math.radians(-90.0)))
    out = clear_footprints(complete, {"a": Teammate(_path(), moved, t)}, radius=0.3)
    assert (out.grid.data[own.data >= 65] == 100).all()
    assert (out.grid.data[body & (own.data < 65)] == 0).all()


def test_a_far_robot_clears_nothing() -> None:
    complete, own, _ = _scene()
    far = _path() + np.array([0.0, -1.5, 0.0])
    out = clear_footprints(complete, {"a": Teammate(far, own, Pose2())}, radius=0.3)
    assert out.cleared == {"a": 0} and np.array_equal(out.grid.data, complete.data)


@given(x=st.floats(0.0, 2.0), y=st.floats(0.0, 2.0), r=st.floats(0.0, 0.6),
       ox=st.floats(-1.0, 1.0))
def test_swept_mask_of_a_point_is_the_disc_of_cell_centres(x: float, y: float, r: float,
                                                           ox: float) -> None:
    # a point on a cell border (up to rounding of x + ox - ox) may fall in either cell
    assume(all(abs(v / RES - round(v / RES)) > 1e-6 for v in (x, y)))
    g = OccupancyGrid(np.zeros((40, 40), np.int8), RES, Pose2(ox, 0.0, 0.0))
    mask = swept_mask(g, [[x + ox, y]], r)
    rows, cols = np.mgrid[0:40, 0:40]
    cx, cy = math.floor(x / RES), math.floor(y / RES)
    want = np.hypot(cols - cx, rows - cy) * RES <= r
    assert np.array_equal(mask, want)


def test_bad_inputs_are_errors() -> None:
    g = OccupancyGrid(np.zeros((4, 4), np.int8), RES)
    with pytest.raises(GeometryError, match="NaN"):
        swept_mask(g, [[np.nan, 0.0]], 0.3)
    with pytest.raises(GeometryError, match=r"\(N, 2\)"):
        swept_mask(g, [1.0, 2.0], 0.3)
    with pytest.raises(ConfigError, match="radius"):
        swept_mask(g, [[0.0, 0.0]], -1.0)
    with pytest.raises(ConfigError, match="own_margin"):
        clear_footprints(g, {}, own_margin=-1)
    assert swept_mask(g, np.zeros((0, 2)), 0.3).sum() == 0
