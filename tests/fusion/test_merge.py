"""Merging two aligned maps."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest

from mrgs.bench.pairs import rotated_copy
from mrgs.errors import FusionError
from mrgs.fusion import merge, score
from mrgs.fusion.resample import resample
from mrgs.geometry import Pose2
from mrgs.grid import OccupancyGrid

Window = Callable[[int, int, int, int], OccupancyGrid]


def test_merge_with_itself_keeps_every_cell(window: Window) -> None:
    a = window(100, 100, 200, 200)
    m = merge(a, a, Pose2())
    assert m.transform_a == Pose2() and m.transform_b == Pose2()
    crop_m, crop_a = m.grid.crop(), a.crop()
    assert crop_m.equals(crop_a, tol=1e-9)


def test_merge_keeps_both_maps_known_and_walls(window: Window) -> None:
    a = window(0, 0, 260, 260)
    b, truth = rotated_copy(window(150, 150, 260, 260), math.radians(33.0),
                            Pose2(5.0, -2.0, 1.0))
    m = merge(a, b, truth)
    assert m.transform_b == truth
    g = m.grid
    assert g.resolution == a.resolution
    # nothing of A or B is lost: both are fully covered by known merged cells
    for part, t in ((a, Pose2()), (b, truth)):
        omega, overlap = score(g, part, t)
        assert overlap > 0.99
        assert omega > 0.95
    # A's own cells are unchanged where B knows nothing
    bw = score(a, b, truth)
    assert bw[1] < 1.0
    known = int(np.count_nonzero(g.data >= 0))
    assert known > int(np.count_nonzero(a.data >= 0))


def test_fusion_rule_occupied_over_free_over_unknown() -> None:
    a = OccupancyGrid(np.array([[0, 0, -1, 100]], np.int8), 1.0)
    b = OccupancyGrid(np.array([[100, -1, 0, 0]], np.int8), 1.0)
    m = merge(a, b, Pose2())
    row = m.grid.crop().data[0].tolist()
    assert row == [100, 0, 0, 100]


def test_merge_rejects_non_finite_and_handles_empty(window: Window) -> None:
    a = window(0, 0, 260, 260)
    assert a.crop().width > 0
    with pytest.raises(FusionError):
        merge(a, a, Pose2(math.nan, 0.0, 0.0))
    empty = OccupancyGrid.unknown(10, 10, 0.05)
    assert merge(a, empty, Pose2()).grid.crop().equals(a.crop())


def test_resample_coarsening_keeps_walls(window: Window) -> None:
    a = window(0, 0, 200, 200)
    coarse = resample(a, 0.1)
    assert coarse.shape == (100, 100)
    assert coarse.origin == a.origin
    assert np.count_nonzero(coarse.data >= 65) >= 0.4 * np.count_nonzero(a.data >= 65)
    assert resample(a, 0.05) is a
