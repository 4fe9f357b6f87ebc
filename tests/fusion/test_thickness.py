"""Wall-thickness normalisation of a pair (mrgs.fusion.thickness)."""

from __future__ import annotations

import math
from collections.abc import Callable

import cv2
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from mrgs.bench.pairs import rotated_copy
from mrgs.bench.perturb import perturb
from mrgs.fusion import align
from mrgs.fusion.thickness import UNCERTAIN, half_width, match_thickness, peel
from mrgs.fusion.verify import walls
from mrgs.geometry import Pose2
from mrgs.grid import FREE, OCCUPIED, OccupancyGrid

Window = Callable[[int, int, int, int], OccupancyGrid]


def _rooms(seed: int, thick: int, size: int = 120) -> OccupancyGrid:
    """Free space with random axis-aligned walls ``thick`` cells thick, unknown border."""
    rng = np.random.default_rng(seed)
    data = np.full((size, size), FREE, np.int8)
    data[:4] = data[-4:] = -1
    data[:, :4] = data[:, -4:] = -1
    for _ in range(8):
        r, c = (int(v) for v in rng.integers(10, size - 30, 2))
        length = int(rng.integers(15, 40))
        if rng.random() < 0.5:
            data[r:r + thick, c:c + length] = OCCUPIED
        else:
            data[r:r + length, c:c + thick] = OCCUPIED
    return OccupancyGrid(data, 0.05, Pose2())


def _dilate(grid: OccupancyGrid, k: int) -> OccupancyGrid:
    """The benchmark's own wall dilation by ``k`` cells (deterministic)."""
    return perturb(grid, f"dilate-{k}", np.random.default_rng(0))


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 10_000), st.integers(1, 3), st.integers(0, 3))
def test_half_width_is_invariant_under_quarter_turns(seed: int, thick: int, turns: int) -> None:
    g = _rooms(seed, thick)
    turned = g.with_data(np.ascontiguousarray(np.rot90(g.data, turns)))
    assert math.isclose(half_width(g), half_width(turned), abs_tol=1e-9)


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 10_000), st.integers(1, 3))
def test_peel_only_removes_wall_cells_and_keeps_every_wall(seed: int, layers: int) -> None:
    g = _dilate(_rooms(seed, 1), layers)
    out = peel(g, layers)
    changed = out.data != g.data
    assert np.all(g.data[changed] >= 65)  # only occupied cells change
    assert np.all(np.isin(out.data[changed], (FREE, UNCERTAIN)))
    assert np.array_equal(out.data < 0, g.data < 0)  # unknown untouched
    wall_in, wall_out = walls(g.data), walls(out.data)
    n, labels = cv2.connectedComponents(wall_in.view(np.uint8), connectivity=8)
    for k in range(1, n):  # every wall keeps cells (its ridge)
        assert wall_out[labels == k].any()


@settings(max_examples=20, deadline=None)
@given(st.integers(0, 10_000), st.integers(1, 2))
def test_match_thickness_brings_dilated_walls_back(seed: int, k: int) -> None:
    a = _rooms(seed, 1)
    b = _dilate(a, k)
    assert half_width(b) - half_width(a) >= 0.95
    a2, b2 = match_thickness(a, b)
    assert a2 is a
    assert abs(half_width(b2) - half_width(a)) < 1.0
    # the peeled walls lie on the original ones: most (≥ 3/4) within a cell and a half
    # (kept ridge cells at the square corners of a grown wall end lie a little farther;
    # over 272 worlds at k = 2 the share was 0.79-1.0, median 0.996, lowest at seed 5221)
    dist = cv2.distanceTransform((~(a.data >= 65)).view(np.uint8), cv2.DIST_L2, 3)
    near = dist[walls(b2.data)]
    assert float(np.mean(near <= 1.5)) >= 0.75
    assert float(near.max()) <= 1.5 * k + 0.5
    swapped = match_thickness(b, a)
    assert swapped[1] is a and np.array_equal(swapped[0].data, b2.data)


@settings(max_examples=20, deadline=None)
@given(st.integers(0, 10_000), st.integers(1, 3))
def test_equal_thickness_is_left_alone(seed: int, thick: int) -> None:
    a, b = _rooms(seed, thick), _rooms(seed + 1, thick)
    if abs(half_width(a) - half_width(b)) < 1.0:
        out = match_thickness(a, b)
        assert out[0] is a and out[1] is b


def test_dilated_wall_pair_of_real_map_aligns(window: Window) -> None:
    """A rotated window whose walls are two cells thicker (another mapper) aligns."""
    a = window(150, 150, 340, 320)
    b_part = window(230, 210, 240, 240)
    b, truth = rotated_copy(b_part, math.radians(-123.4), Pose2(4.0, -7.5, 0.3))
    b = perturb(b, "dilate-2", np.random.default_rng(0))
    assert half_width(b) - half_width(a) >= 1.0
    result = align(a, b)
    assert result.accepted, result.reason
    dt, dr = result.transform.distance(truth)
    assert dt < 0.10 and dr < math.radians(1.0)


def test_empty_and_wall_free_grids_are_left_alone() -> None:
    empty = OccupancyGrid(np.zeros((0, 0), np.int8), 0.05)
    free = OccupancyGrid(np.zeros((30, 30), np.int8), 0.05)
    assert half_width(empty) == 0.0 and half_width(free) == 0.0
    assert peel(empty, 2) is empty and peel(free, 2) is free
    assert match_thickness(empty, free) == (empty, free)
