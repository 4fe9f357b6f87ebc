"""World-aligned lattice, reframing and tile hashes (:mod:`mrgs.lattice`)."""

from __future__ import annotations

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from mrgs.geometry import Pose2
from mrgs.lattice import (
    Placement,
    cell_shift,
    changed_cells,
    padded,
    reframe,
    tile_hashes,
    tiles_of,
)


@given(st.integers(-300, 300), st.integers(-300, 300), st.floats(-3.1, 3.1),
       st.sampled_from([0.01, 0.05, 0.05000000074505806]))
def test_whole_cell_shifts_are_found_in_rotated_frames(dr: int, dc: int, th: float,
                                                       res: float) -> None:
    old = Pose2(3.3, -7.1, th)
    new = old @ Pose2(dc * res, dr * res, 0.0)
    assert cell_shift(old, res, new, res) == (dr, dc)


def test_fractional_shift_resolution_and_rotation_are_not_shifts() -> None:
    o = Pose2(1.0, 2.0, 0.0)
    assert cell_shift(o, 0.05, Pose2(1.0 + 0.026, 2.0, 0.0), 0.05) is None
    assert cell_shift(o, 0.05, o, 0.1) is None
    assert cell_shift(o, 0.05, Pose2(1.0, 2.0, 1e-3), 0.05) is None
    assert cell_shift(o, 0.05, Pose2(1.0 - 224 * 0.05 + 1e-7, 2.0, 0.0), 0.05) == (0, -224)


@given(st.integers(-40, 40), st.integers(-40, 40), st.integers(1, 30), st.integers(1, 30),
       st.sampled_from([4, 8, 16]))
def test_padded_tiles_cover_the_map_on_the_world_lattice(r0: int, c0: int, h: int, w: int,
                                                         t: int) -> None:
    place = Placement(r0, c0, h, w, t)
    data = np.arange(h * w).reshape(h, w).astype(np.int8) % 100
    pad = padded(data, place)
    i0, j0 = place.tile_origin
    ti, tj = place.tile_shape
    assert pad.shape == (ti * t, tj * t)
    assert i0 * t <= r0 < (i0 + 1) * t and j0 * t <= c0 < (j0 + 1) * t
    assert (i0 + ti) * t >= r0 + h > (i0 + ti - 1) * t
    r, c = r0 - i0 * t, c0 - j0 * t
    assert np.array_equal(pad[r:r + h, c:c + w], data)
    assert int((pad == -1).sum()) == pad.size - h * w + int((data == -1).sum())
    assert tiles_of(pad, t).shape == (ti, tj, t, t)


def test_reframe_moves_cells_to_the_same_lattice_cells() -> None:
    data = np.arange(12, dtype=np.int8).reshape(3, 4)
    old = Placement(10, 20, 3, 4, 8)
    new = Placement(9, 22, 4, 5, 8)
    out = reframe(data, old, new)
    assert out.shape == (4, 5)
    assert np.array_equal(out[1:4, 0:2], data[:, 2:4])
    assert (out[0] == -1).all() and (out[:, 2:] == -1).all()
    assert changed_cells(data, old, out, new) == 0


@given(st.integers(0, 2**16 - 1), st.sampled_from([-1, 0, 100]), st.integers(1, 8))
def test_one_changed_cell_changes_the_tile_hash(pos: int, value: int, nbytes: int) -> None:
    rng = np.random.default_rng(pos)
    tiles = rng.choice(np.array([-1, 0, 100], np.int8), size=(2, 2, 16, 16))
    before = tile_hashes(tiles, 8)
    i, j, r, c = (pos >> 12) % 2, (pos >> 10) % 2, (pos >> 4) % 16, pos % 16
    changed = tiles.copy()
    changed[i, j, r, c] = value if value != tiles[i, j, r, c] else (value + 1) % 100
    after = tile_hashes(changed, 8)
    differ = (before != after).reshape(2, 2)
    assert differ[i, j] and int(differ.sum()) == 1
    assert int(tile_hashes(tiles, nbytes).max()) < 2 ** (8 * nbytes)
