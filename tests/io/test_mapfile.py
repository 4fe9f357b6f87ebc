"""Tests for :mod:`mrgs.io.mapfile` (nav2 ``map_io`` semantics)."""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from PIL import Image

from mrgs.errors import ConfigError, MapFileError
from mrgs.geometry import Pose2
from mrgs.grid import OccupancyGrid
from mrgs.io.mapfile import (
    MapMode,
    image_rows_to_grid_rows,
    load_image_map,
    load_map,
    read_map_yaml,
    save_map,
)
from mrgs.io.pgm import read_pgm, write_pgm

YAML = (
    "image: {image}\nresolution: 0.05\norigin: [1.5, -2.0, 0.25]\nnegate: {negate}\n"
    "occupied_thresh: 0.65\nfree_thresh: 0.196\n{mode}"
)


def write_map(tmp_path: Path, pixels: np.ndarray, mode: str | None = None, negate: int = 0,
              image: str = "m.pgm") -> Path:
    img = tmp_path / image
    if image.endswith(".pgm"):
        write_pgm(img, pixels)
    else:
        Image.fromarray(pixels).save(img)
    mode_line = f"mode: {mode}\n" if mode else ""
    y = tmp_path / "m.yaml"
    y.write_text(YAML.format(image=image, negate=negate, mode=mode_line))
    return y


# One pixel row of hand-picked shades and what nav2 makes of them (thresholds 0.65 / 0.196).
SHADES = np.array([[0, 89, 90, 150, 204, 205, 206, 254, 255]], np.uint8)
# occ = 1 - v/255:  1.0, 0.651, 0.647, 0.412, 0.2, 0.196, 0.192, 0.004, 0
TRINARY = [100, 100, -1, -1, -1, -1, 0, 0, 0]
# scale: rint((occ - 0.196) / 0.454 * 100) in between
SCALE = [100, 100, 99, 48, 1, 0, 0, 0, 0]
NEG_TRINARY = [0, -1, -1, -1, 100, 100, 100, 100, 100]
RAW = [0, 89, 90, -1, -1, -1, -1, -1, -1]


def test_row_flip_and_metadata(tmp_path: Path) -> None:
    pixels = np.array([[0, 254], [254, 254], [205, 254]], np.uint8)
    grid = load_map(write_map(tmp_path, pixels))
    assert grid.shape == (3, 2)
    assert grid.data.tolist() == [[-1, 0], [0, 0], [100, 0]]
    assert grid.resolution == 0.05
    assert grid.origin == Pose2(1.5, -2.0, 0.25)
    np.testing.assert_array_equal(image_rows_to_grid_rows(grid.data)[0], [100, 0])


@pytest.mark.parametrize(
    ("mode", "negate", "expected"),
    [
        (None, 0, TRINARY),
        ("trinary", 0, TRINARY),
        ("trinary", 1, NEG_TRINARY),
        ("scale", 0, SCALE),
        ("raw", 0, RAW),
        ("raw", 1, RAW),
    ],
)
@pytest.mark.parametrize("image", ["m.pgm", "m.png"])
def test_known_pixels_every_mode(tmp_path: Path, mode: str | None, negate: int,
                                 expected: list[int], image: str) -> None:
    grid = load_map(write_map(tmp_path, SHADES, mode, negate, image))
    assert grid.data.tolist() == [expected]


def test_plain_pgm_and_sixteen_bit(tmp_path: Path) -> None:
    img = tmp_path / "m.pgm"
    write_pgm(img, (SHADES.astype(np.uint32) * 257).astype(np.uint16), plain=True)
    (tmp_path / "m.yaml").write_text(YAML.format(image="m.pgm", negate=0, mode=""))
    assert load_map(tmp_path / "m.yaml").data.tolist() == [TRINARY]


def test_colour_png_is_averaged(tmp_path: Path) -> None:
    rgb = np.zeros((1, 3, 3), np.uint8)
    rgb[0, 0] = (255, 255, 255)      # mean 255 -> free
    rgb[0, 1] = (255, 255, 0)        # mean 170 -> occ 0.333 -> unknown
    rgb[0, 2] = (255, 0, 0)          # mean 85 -> occ 0.667 -> occupied
    grid = load_map(write_map(tmp_path, rgb, image="m.png"))
    assert grid.data.tolist() == [[0, -1, 100]]


def test_alpha_rules(tmp_path: Path) -> None:
    rgba = np.zeros((1, 3, 4), np.uint8)
    rgba[0, 0] = (255, 255, 255, 255)  # opaque white
    rgba[0, 1] = (255, 255, 255, 0)    # transparent white: trinary mean (3*255+0)/4 -> occ .25
    rgba[0, 2] = (0, 0, 0, 128)        # half-transparent black: trinary occ 1 - 128/1020
    y = write_map(tmp_path, rgba, image="m.png")
    assert load_map(y).data.tolist() == [[0, -1, 100]]
    y = write_map(tmp_path, rgba, mode="scale", image="m.png")
    assert load_map(y).data.tolist() == [[0, -1, -1]]
    la = np.array([[[255, 0], [0, 255]]], np.uint8)  # grey+alpha: mean of grey x3 and alpha
    y = write_map(tmp_path, la, image="m.png")
    assert load_map(y).data.tolist() == [[-1, 100]]


def test_image_without_yaml_reads_as_a_trinary_map(tmp_path: Path) -> None:
    pixels = np.array([[0, 89, 90, 205], [206, 254, 255, 128]], np.uint8)
    write_pgm(tmp_path / "bare.pgm", pixels)
    grid = load_image_map(tmp_path / "bare.pgm", 0.1, Pose2(1.0, 2.0, 0.0))
    assert grid.resolution == 0.1 and grid.origin == Pose2(1.0, 2.0, 0.0)
    # map_server's trinary reading with map_saver's thresholds; image row 0 is the top
    assert grid.data.tolist() == [[0, 0, 0, -1], [100, 100, -1, -1]]
    with pytest.raises(MapFileError, match="resolution"):
        load_image_map(tmp_path / "bare.pgm", 0.0)
    with pytest.raises(MapFileError, match="does not exist"):
        load_image_map(tmp_path / "none.pgm", 0.1)


def test_image_without_yaml_equals_the_map_with_it(data_file: Callable[[str], Path]) -> None:
    yaml_path = data_file("mrgs_multirobot/final_maps_pgm/intel_outer.yaml")
    with_yaml = load_map(yaml_path)
    bare = load_image_map(yaml_path.with_suffix(".pgm"), with_yaml.resolution, with_yaml.origin)
    assert bare.equals(with_yaml)


def test_image_paths(tmp_path: Path) -> None:
    sub = tmp_path / "images"
    sub.mkdir()
    write_pgm(sub / "a.pgm", np.full((1, 1), 254, np.uint8))
    y = tmp_path / "rel.yaml"
    y.write_text(YAML.format(image="images/a.pgm", negate=0, mode=""))
    assert read_map_yaml(y).image == sub / "a.pgm"
    assert load_map(y).data.tolist() == [[0]]
    y.write_text(YAML.format(image=str(sub / "a.pgm"), negate=0, mode=""))
    assert load_map(y).data.tolist() == [[0]]


GOOD = {
    "image": "m.pgm", "resolution": "0.05", "origin": "[0, 0, 0]", "negate": "0",
    "occupied_thresh": "0.65", "free_thresh": "0.196",
}


@pytest.mark.parametrize(
    ("change", "problem"),
    [
        ({"image": None}, "lacks required key"),
        ({"resolution": None}, "lacks required key"),
        ({"origin": None, "negate": None}, "origin, negate"),
        ({"free_thresh": None}, "lacks required key"),
        ({"resolution": "0"}, "must be positive"),
        ({"resolution": "-0.05"}, "must be positive"),
        ({"resolution": ".nan"}, "not finite"),
        ({"resolution": ".inf"}, "not finite"),
        ({"resolution": "abc"}, "must be a number"),
        ({"origin": "[0, .nan, 0]"}, "not finite"),
        ({"origin": "[0, 0, -.inf]"}, "not finite"),
        ({"origin": "[0, 0]"}, r"\[x, y, yaw\]"),
        ({"negate": "maybe"}, "negate"),
        ({"mode": "fancy"}, "unknown mode 'fancy'"),
        ({"image": "nothere.pgm"}, "does not exist"),
        ({"image": "''"}, "non-empty"),
    ],
)
def test_bad_yaml(tmp_path: Path, change: dict[str, str | None], problem: str) -> None:
    write_pgm(tmp_path / "m.pgm", np.zeros((2, 2), np.uint8))
    keys = {**GOOD, **change}
    y = tmp_path / "bad.yaml"
    y.write_text("".join(f"{k}: {v}\n" for k, v in keys.items() if v is not None))
    with pytest.raises(MapFileError, match=problem) as info:
        load_map(y)
    assert str(y) in str(info.value)


def test_bad_files(tmp_path: Path) -> None:
    with pytest.raises(MapFileError, match="does not exist"):
        load_map(tmp_path / "none.yaml")
    y = tmp_path / "list.yaml"
    y.write_text("- 1\n- 2\n")
    with pytest.raises(MapFileError, match="mapping"):
        load_map(y)
    y.write_text("image: [unclosed\n")
    with pytest.raises(MapFileError, match="invalid YAML"):
        load_map(y)
    y.write_bytes(b"P5\n4 4\n255\n" + bytes(range(200, 216)))   # the image given as YAML
    with pytest.raises(MapFileError, match="not a map YAML"):
        load_map(y)
    (tmp_path / "m.pgm").write_bytes(b"P5\n4 4\n255\n" + bytes(10))
    y = tmp_path / "trunc.yaml"
    y.write_text("".join(f"{k}: {v}\n" for k, v in GOOD.items()))
    with pytest.raises(MapFileError, match=r"m\.pgm: PGM raster truncated: 10 of 16"):
        load_map(y)
    (tmp_path / "m.pgm").write_bytes(b"\x89PNG\r\n\x1a\ngarbage")
    with pytest.raises(MapFileError, match="cannot decode"):
        load_map(y)


def test_save_trinary_values_and_yaml(tmp_path: Path) -> None:
    cells = np.array([[-1, 0, 20, 21, 64, 65, 100]], np.int8)
    grid = OccupancyGrid(np.vstack([cells, np.zeros_like(cells)]), 0.05, Pose2(-16.0, -27.2, 0.0))
    y = save_map(grid, tmp_path / "out")
    assert y == tmp_path / "out.yaml"
    pixels, maxval = read_pgm(tmp_path / "out.pgm")
    assert maxval == 255
    assert pixels[1].tolist() == [205, 254, 254, 205, 205, 0, 0]
    assert pixels[0].tolist() == [254] * 7
    meta = read_map_yaml(y)
    assert (meta.occupied_thresh, meta.free_thresh, meta.negate) == (0.65, 0.196, False)
    assert meta.mode is MapMode.TRINARY
    assert meta.origin == Pose2(-16.0, -27.2, 0.0)
    assert load_map(y).data[0].tolist() == [-1, 0, 0, -1, -1, 100, 100]


def test_save_scale_and_raw_values(tmp_path: Path) -> None:
    grid = OccupancyGrid(np.array([[-1, 0, 50, 100]], np.int8), 0.1)
    save_map(grid, tmp_path / "s.yaml", mode="scale")
    rgba = np.asarray(Image.open(tmp_path / "s.png"))
    assert rgba[0, :, 0].tolist()[1:] == [255, 128, 0]
    assert rgba[0, :, 3].tolist() == [0, 255, 255, 255]
    save_map(grid, tmp_path / "r.yaml", mode="raw")
    assert read_pgm(tmp_path / "r.pgm")[0].tolist() == [[255, 0, 50, 100]]


def test_save_rejects_bad_options(tmp_path: Path) -> None:
    grid = OccupancyGrid(np.zeros((2, 2), np.int8), 0.1)
    with pytest.raises(ConfigError, match="unknown map mode"):
        save_map(grid, tmp_path / "a.yaml", mode="fancy")
    with pytest.raises(ConfigError, match="smaller"):
        save_map(grid, tmp_path / "a.yaml", occupied_thresh=0.2, free_thresh=0.3)
    with pytest.raises(ConfigError, match="raw"):
        save_map(grid, tmp_path / "a.yaml", mode="raw", negate=True)
    with pytest.raises(MapFileError, match="empty"):
        save_map(OccupancyGrid(np.zeros((0, 0), np.int8), 0.1), tmp_path / "a.yaml")


def _trinary(c: int) -> int:
    if c < 0:
        return -1
    if c <= 20:
        return 0
    return 100 if c >= 65 else -1


def _scale(c: int, free: float, occ: float) -> int:
    if c < 0:
        return -1
    shade = math.floor((100 - c) * 2.55 + 0.5) / 255.0
    p = 1.0 - shade
    if p > occ:
        return 100
    if p < free:
        return 0
    return int(np.rint((p - free) / (occ - free) * 100.0))


cells = hnp.arrays(np.int8, hnp.array_shapes(min_dims=2, max_dims=2, max_side=9),
                   elements=st.integers(-1, 100))
poses = st.builds(
    Pose2,
    st.floats(-1e4, 1e4, allow_nan=False),
    st.floats(-1e4, 1e4, allow_nan=False),
    st.floats(-math.pi, math.pi, allow_nan=False),
)
resolutions = st.floats(1e-4, 10.0, allow_nan=False)


@given(cells, poses, resolutions, st.sampled_from(list(MapMode)), st.booleans(),
       st.sampled_from(["pgm", "png"]))
def test_round_trip(tmp_path_factory: pytest.TempPathFactory, data: np.ndarray, origin: Pose2,
                    res: float, mode: MapMode, negate: bool, fmt: str) -> None:
    if mode is MapMode.RAW:
        negate = False
    if mode is MapMode.SCALE:
        fmt = "png"
    grid = OccupancyGrid(data, res, origin)
    folder = tmp_path_factory.mktemp("rt")
    y = save_map(grid, folder / "g.yaml", mode=mode, image_format=fmt, negate=negate)
    back = load_map(y)
    assert back.resolution == res
    assert back.origin == origin
    if mode is MapMode.TRINARY:
        expected = np.vectorize(_trinary)(data)
    elif mode is MapMode.SCALE:
        expected = np.vectorize(lambda c: _scale(c, 0.196, 0.65))(data)
    else:
        expected = data
    np.testing.assert_array_equal(back.data, expected.astype(np.int8))


@given(cells, st.booleans())
def test_scale_round_trip_is_exact_with_full_thresholds(
        tmp_path_factory: pytest.TempPathFactory, data: np.ndarray, negate: bool) -> None:
    grid = OccupancyGrid(data, 0.05)
    y = save_map(grid, tmp_path_factory.mktemp("sc") / "g.yaml", mode="scale",
                 occupied_thresh=1.0, free_thresh=0.0, negate=negate)
    assert load_map(y).equals(grid)


def test_all_seed_final_maps_load_and_round_trip(data_file: Callable[[str], Path],
                                                 tmp_path: Path) -> None:
    folder = data_file("mrgs_multirobot/final_maps_pgm")
    yamls = sorted(folder.glob("*.yaml"))
    assert len(yamls) == 19
    for y in yamls:
        grid = load_map(y)
        pixels, _ = read_pgm(folder / f"{y.stem}.pgm")
        assert grid.shape == pixels.shape
        assert set(np.unique(grid.data).tolist()) <= {-1, 0, 100}
        np.testing.assert_array_equal(grid.data[::-1] == 100, pixels == 0)
        np.testing.assert_array_equal(grid.data[::-1] == 0, pixels == 254)
        back = load_map(save_map(grid, tmp_path / y.name))
        assert back.equals(grid), y.name
    inner = load_map(folder / "intel_inner.yaml")
    assert inner.shape == (1184, 1024)
    assert inner.origin == Pose2(-16.0, -27.2, 0.0)
