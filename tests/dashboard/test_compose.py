"""Incremental complete-map rendering: the cells of render_mosaic, unchanged layers reused."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from mrgs.complete.mosaic import render_mosaic
from mrgs.dashboard.compose import LayerComposer
from mrgs.errors import FusionError
from mrgs.geometry import Pose2
from mrgs.grid import OccupancyGrid
from mrgs.io.mapfile import load_map

_MAPS: list[OccupancyGrid] = []


def corridor_maps(data_file: Any) -> list[OccupancyGrid]:
    if not _MAPS:
        _MAPS.extend(load_map(data_file(
            f"mrgs_multirobot/final_maps_pgm/isr_small__isr_small_gmapping__{i}.yaml"))
            for i in (1, 2, 3))
    return _MAPS


def mismatch(a: OccupancyGrid, b: OccupancyGrid) -> float:
    assert a.shape == b.shape and a.origin == b.origin and a.resolution == b.resolution
    return np.count_nonzero(a.data != b.data) / a.data.size


poses = st.builds(Pose2, st.floats(-20, 20), st.floats(-20, 20), st.floats(-3.1, 3.1))


@settings(max_examples=15, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.lists(poses, min_size=3, max_size=3))
@example([Pose2(0.0, 0.0, 0.0), Pose2(0.0, 0.0, 0.0), Pose2(0.0, 0.025, 0.0)])
def test_same_cells_as_render_mosaic(data_file: Any, transforms: list[Pose2]) -> None:
    maps = corridor_maps(data_file)
    want = render_mosaic(maps, transforms)
    got = LayerComposer().render([(f"r{i}", 0, g, t) for i, (g, t)
                                  in enumerate(zip(maps, transforms, strict=True))])
    # one renderer: the same layers in the same canvas, so the same cells, even when a
    # shift is exactly half a cell and float rounding decides every nearest-neighbour tie
    assert mismatch(want, got) == 0.0


def test_only_the_changed_robot_is_warped_again(data_file: Any) -> None:
    a, b, c = corridor_maps(data_file)
    ts = [Pose2(), Pose2(-13.8, 9.0, -0.363), Pose2(-22.3, 19.4, -0.677)]
    comp = LayerComposer()
    first = comp.render([("a", 1, a, ts[0]), ("b", 1, b, ts[1]), ("c", 1, c, ts[2])])
    assert comp.warps == 3
    data = b.data.copy()
    data[500:520, 300:320] = 100
    b2 = b.with_data(data)
    second = comp.render([("a", 1, a, ts[0]), ("b", 2, b2, ts[1]), ("c", 1, c, ts[2])])
    assert comp.warps == 4
    assert mismatch(second, render_mosaic([a, b2, c], ts)) == 0.0
    assert np.count_nonzero(second.data != first.data) > 0


def test_empty_inputs() -> None:
    with pytest.raises(FusionError, match="at least one"):
        LayerComposer().render([])
    empty = OccupancyGrid(np.zeros((0, 0), np.int8), 0.05)
    assert LayerComposer().render([("a", 0, empty, Pose2())]).shape == (0, 0)
    unknown = OccupancyGrid.unknown(10, 10, 0.05)
    out = LayerComposer().render([("a", 0, unknown, Pose2())])
    assert out.shape == (14, 14) and np.all(out.data == -1)
