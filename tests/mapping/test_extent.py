"""The cropped map's shape from beam end points, and the resolution for a cell count."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from mrgs.errors import ConfigError
from mrgs.io.carmen import Scans
from mrgs.mapping import MapperConfig, build_map
from mrgs.mapping.extent import cropped_shape, resolution_for_cells, traced_bounds

from .conftest import room_scans, tour

_SCANS = room_scans(tour(12))


@given(res=st.floats(0.02, 0.5), cut=st.sampled_from([np.inf, 3.0]),
       origin=st.floats(-50.0, 50.0))
def test_cropped_shape_is_the_built_maps_shape(res: float, cut: float, origin: float) -> None:
    from mrgs.geometry import Pose2

    scans = _SCANS.transformed(Pose2(origin, -origin, 0.3))
    config = MapperConfig(resolution=res, max_usable_range=cut)
    lo, hi = traced_bounds(scans, config)
    assert cropped_shape(lo, hi, res) == build_map(scans, res, config).data.shape


@pytest.mark.parametrize("cells", [5_000, 40_000, 123_457])
def test_resolution_for_cells_lands_within_one_lattice_step(tour_scans: Scans,
                                                            cells: int) -> None:
    res = resolution_for_cells(tour_scans, cells)
    rows, cols = build_map(tour_scans, resolution=res).data.shape
    # one more row or column is the finest step the count can take
    assert abs(rows * cols - cells) <= max(rows, cols)


def test_bad_targets_are_errors(tour_scans: Scans) -> None:
    with pytest.raises(ConfigError, match="positive"):
        resolution_for_cells(tour_scans, 0)
    with pytest.raises(ConfigError, match="bracket"):
        resolution_for_cells(tour_scans, 10, lowest=1.0, highest=0.5)
    with pytest.raises(ConfigError, match="no beam"):
        traced_bounds(tour_scans[:0])
