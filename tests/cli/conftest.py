"""A synthetic map pair for the command tests: B is a rotated part of A (Intel map windows)."""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path

import pytest

from mrgs.bench.pairs import rotated_copy
from mrgs.geometry import Pose2
from mrgs.grid import CellBounds
from mrgs.io.mapfile import load_map, save_map

PairFiles = Callable[[float, Pose2], tuple[Path, Path, Pose2]]


@pytest.fixture
def map_pair(data_file: Callable[[str], Path], tmp_path: Path) -> PairFiles:
    """``map_pair(degrees, move)``: A and B files and the true transform of B into A."""
    intel = load_map(data_file("mrgs_multirobot/final_maps_pgm/intel_inner.yaml"))
    box = intel.known_bounds()
    assert box is not None

    def make(degrees: float, move: Pose2) -> tuple[Path, Path, Pose2]:
        a = intel.window(CellBounds(box.row0 + 100, box.row0 + 450, box.col0 + 100,
                                    box.col0 + 450))
        part = intel.window(CellBounds(box.row0 + 200, box.row0 + 500, box.col0 + 150,
                                       box.col0 + 450))
        b, truth = rotated_copy(part, math.radians(degrees), move)
        pa, pb = tmp_path / "a.yaml", tmp_path / "b.yaml"
        save_map(a, pa)
        save_map(b, pb)
        return pa, pb, truth

    return make
