"""map_server / nav2_map_server map files: a YAML description plus a PGM or PNG image.

Reading follows nav2's ``map_io`` (``loadMapYaml`` and ``loadMapFromFile``):

* keys ``image`` (relative to the YAML's folder unless absolute), ``resolution``,
  ``origin [x, y, yaw]``, ``negate``, ``occupied_thresh`` and ``free_thresh`` are
  required; ``mode`` is optional (``trinary`` by default, or ``scale`` / ``raw``);
* a pixel's shade is the mean of its red, green and blue samples over maxval (in
  ``trinary`` mode the alpha sample, when the image has one, joins the mean);
* ``occ = shade`` when ``negate`` else ``1 - shade``;
* ``trinary``: ``occ > occupied_thresh`` → 100, ``occ < free_thresh`` → 0, else -1;
* ``scale``: not fully opaque → -1, then as trinary, with the values in between
  ``rint((occ - free) / (occupied - free) * 100)``;
* ``raw``: ``round(shade * 255)`` when in 0..100, else -1 (nav2 ignores ``negate`` here).

Saving follows ``tryWriteMapToFile``: trinary writes 254 free (cell ≤ rint(100 free)),
0 occupied (cell ≥ rint(100 occupied)) and 205 otherwise; scale writes grey
``(100 - cell) / 100`` and transparent unknown cells (RGBA PNG); raw writes the
cell value and 255 for unknown. Image row 0 is the top of the map, the highest
y: :func:`image_rows_to_grid_rows` is the one place where rows are flipped.
"""

from __future__ import annotations

import logging
import math
import os
import threading
from enum import StrEnum
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import numpy.typing as npt
import yaml

from mrgs.errors import ConfigError, GridError, MapFileError
from mrgs.geometry import Pose2
from mrgs.grid import OccupancyGrid
from mrgs.io.pgm import parse_pgm, write_pgm

__all__ = [
    "DEFAULT_FREE_THRESH",
    "DEFAULT_OCCUPIED_THRESH",
    "ImagePixels",
    "MapMetadata",
    "MapMode",
    "cells_from_pixels",
    "image_rows_to_grid_rows",
    "load_image_map",
    "load_map",
    "pixels_from_cells",
    "read_image",
    "read_map_yaml",
    "save_map",
]

log = logging.getLogger(__name__)

#: ``occupied_thresh`` that nav2's and ROS 1's map_saver write.
DEFAULT_OCCUPIED_THRESH = 0.65
#: ``free_thresh`` written by ROS 1's map_saver. nav2 writes 0.25, with which its own
#: loader reads the unknown grey 205 (occ = 50/255 = 0.196) back as free.
DEFAULT_FREE_THRESH = 0.196

_REQUIRED = ("image", "resolution", "origin", "negate", "occupied_thresh", "free_thresh")

UnknownGrey = 205
FreeGrey = 254
OccupiedGrey = 0


class MapMode(StrEnum):
    """How image shades become cell values (nav2 ``MapMode``)."""

    TRINARY = "trinary"
    SCALE = "scale"
    RAW = "raw"


class MapMetadata(NamedTuple):
    """The contents of a map YAML file.

    Attributes:
        image: Absolute (or YAML-relative resolved) path of the image.
        resolution: Metres per cell.
        origin: Pose of the lower-left pixel's corner in the map frame.
        negate: Whether white means occupied.
        occupied_thresh: Occupancy above which a cell is occupied.
        free_thresh: Occupancy below which a cell is free.
        mode: The :class:`MapMode`.
    """

    image: Path
    resolution: float
    origin: Pose2
    negate: bool
    occupied_thresh: float
    free_thresh: float
    mode: MapMode = MapMode.TRINARY


class ImagePixels(NamedTuple):
    """Samples of an image, row 0 at the top.

    Attributes:
        colour: ``(H, W)`` grey or ``(H, W, 3)`` RGB samples.
        alpha: ``(H, W)`` alpha samples (maxval = opaque), or ``None``.
        maxval: The largest sample value (255 or the PGM maxval).
    """

    colour: npt.NDArray[np.integer[Any]]
    alpha: npt.NDArray[np.integer[Any]] | None
    maxval: int


def image_rows_to_grid_rows(array: npt.NDArray[Any]) -> npt.NDArray[Any]:
    """Flip rows between image order (row 0 = top) and grid order (row 0 = origin).

    The flip is its own inverse; every conversion in mrgs goes through here.
    """
    return np.ascontiguousarray(array[::-1])


def _number(doc: dict[str, Any], key: str, name: str) -> float:
    value = doc[key]
    if isinstance(value, bool) or not isinstance(value, int | float | str):
        raise MapFileError(f"{name}: key {key!r} must be a number, got {value!r}")
    try:
        out = float(value)
    except ValueError:
        raise MapFileError(f"{name}: key {key!r} must be a number, got {value!r}") from None
    if not math.isfinite(out):
        raise MapFileError(f"{name}: key {key!r} is not finite: {value!r}")
    return out


def read_map_yaml(yaml_path: str | Path) -> MapMetadata:
    """Read and check a map YAML file (nav2 ``loadMapYaml``).

    Raises:
        MapFileError: Missing or unreadable file, missing key, bad value.
    """
    path = Path(yaml_path)
    name = str(path)
    try:
        doc = yaml.safe_load(path.read_text())
    except FileNotFoundError:
        raise MapFileError(f"{name}: map YAML file does not exist") from None
    except UnicodeDecodeError:
        raise MapFileError(f"{name}: not a map YAML (binary data; give the .yaml that names "
                           "the image, not the image)") from None
    except OSError as exc:
        raise MapFileError(f"{name}: cannot read map YAML: {exc}") from None
    except yaml.YAMLError as exc:
        raise MapFileError(f"{name}: invalid YAML: {exc}") from None
    if not isinstance(doc, dict):
        raise MapFileError(f"{name}: map YAML must be a mapping, got {type(doc).__name__}")
    missing = [k for k in _REQUIRED if k not in doc]
    if missing:
        raise MapFileError(f"{name}: map YAML lacks required key(s) {', '.join(missing)}")
    image = doc["image"]
    if not isinstance(image, str) or not image:
        raise MapFileError(f"{name}: key 'image' must be a non-empty file name, got {image!r}")
    image_path = Path(image)
    if not image_path.is_absolute():
        image_path = path.parent / image_path
    resolution = _number(doc, "resolution", name)
    if resolution <= 0.0:
        raise MapFileError(f"{name}: resolution must be positive, got {resolution!r}")
    origin = doc["origin"]
    if not isinstance(origin, list) or len(origin) != 3:
        raise MapFileError(f"{name}: key 'origin' must be a list [x, y, yaw], got {origin!r}")
    coords = [_number({"origin": v}, "origin", name) for v in origin]
    negate = doc["negate"]
    if isinstance(negate, bool):
        neg = negate
    elif isinstance(negate, int):
        neg = negate != 0
    else:
        raise MapFileError(f"{name}: key 'negate' must be 0, 1 or a boolean, got {negate!r}")
    occ = _number(doc, "occupied_thresh", name)
    free = _number(doc, "free_thresh", name)
    mode_value = doc.get("mode", MapMode.TRINARY.value)
    try:
        mode = MapMode(mode_value)
    except ValueError:
        choices = ", ".join(m.value for m in MapMode)
        raise MapFileError(f"{name}: unknown mode {mode_value!r} (expected {choices})") from None
    return MapMetadata(image_path, resolution, Pose2(*coords), neg, occ, free, mode)


def read_image(path: str | Path) -> ImagePixels:
    """Read a map image: P5/P2 PGM with :mod:`mrgs.io.pgm`, anything else with Pillow.

    Raises:
        MapFileError: Missing, truncated or undecodable image.
    """
    p = Path(path)
    try:
        data = p.read_bytes()
    except FileNotFoundError:
        raise MapFileError(f"{p}: map image does not exist") from None
    except OSError as exc:
        raise MapFileError(f"{p}: cannot read map image: {exc.strerror or exc}") from None
    if data[:2] in (b"P2", b"P5"):
        pixels, maxval = parse_pgm(data, str(p))
        return ImagePixels(pixels, None, maxval)
    return _read_with_pillow(p, data)


def _read_with_pillow(path: Path, data: bytes) -> ImagePixels:
    import io

    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(io.BytesIO(data)) as opened:
            opened.load()
            if opened.mode in ("I;16", "I;16B", "I;16L", "I"):
                return ImagePixels(np.asarray(opened).astype(np.uint16), None, 65535)
            img: Image.Image = opened
            if img.mode == "P":
                img = img.convert("RGBA" if "transparency" in img.info else "RGB")
            elif img.mode == "1":
                img = img.convert("L")
            elif img.mode not in ("L", "LA", "RGB", "RGBA"):
                img = img.convert("RGBA" if "A" in img.mode else "RGB")
            arr = np.asarray(img)
            mode = img.mode
    except (UnidentifiedImageError, OSError, ValueError, SyntaxError) as exc:
        raise MapFileError(f"{path}: cannot decode map image: {exc}") from None
    if mode == "L":
        return ImagePixels(arr, None, 255)
    if mode == "LA":
        return ImagePixels(arr[..., 0], arr[..., 1], 255)
    if mode == "RGB":
        return ImagePixels(arr, None, 255)
    return ImagePixels(arr[..., :3], arr[..., 3], 255)


def cells_from_pixels(
    pixels: ImagePixels,
    mode: MapMode = MapMode.TRINARY,
    negate: bool = False,
    occupied_thresh: float = DEFAULT_OCCUPIED_THRESH,
    free_thresh: float = DEFAULT_FREE_THRESH,
) -> npt.NDArray[np.int8]:
    """Cell values of an image, in image row order (nav2 ``loadMapFromFile``)."""
    colour = pixels.colour.astype(np.float64)
    total = colour.sum(axis=2) if colour.ndim == 3 else 3.0 * colour
    count = 3.0
    if mode is MapMode.TRINARY and pixels.alpha is not None:
        total = total + pixels.alpha.astype(np.float64)
        count = 4.0
    shade = total / count / float(pixels.maxval)
    if mode is MapMode.RAW:
        value = np.floor(shade * 255.0 + 0.5)
        raw = np.where((value >= 0) & (value <= 100), value, -1.0)
        return raw.astype(np.int8)
    occ = shade if negate else 1.0 - shade
    out = np.full(occ.shape, -1, np.int8)
    if mode is MapMode.SCALE:
        span = occupied_thresh - free_thresh
        scaled = np.rint((occ - free_thresh) / span * 100.0) if span != 0 else occ * 0.0
        out = np.clip(scaled, -1, 100).astype(np.int8)
    out[occ < free_thresh] = 0
    out[occ > occupied_thresh] = 100
    if mode is MapMode.SCALE and pixels.alpha is not None:
        out[pixels.alpha != pixels.maxval] = -1
    return out


def load_map(yaml_path: str | Path) -> OccupancyGrid:
    """Load a map_server map (YAML + image) as an :class:`OccupancyGrid`.

    Args:
        yaml_path: The map's YAML file.

    Returns:
        The grid, with ``frame_id="map"``; grid row 0 is the image's bottom row.

    Raises:
        MapFileError: Bad YAML, missing or broken image.
    """
    meta = read_map_yaml(yaml_path)
    if not meta.image.exists():
        raise MapFileError(f"{yaml_path}: image {meta.image} does not exist")
    pixels = read_image(meta.image)
    cells = cells_from_pixels(
        pixels, meta.mode, meta.negate, meta.occupied_thresh, meta.free_thresh
    )
    return _grid(cells, meta.resolution, meta.origin, yaml_path)


def load_image_map(image_path: str | Path, resolution: float,
                   origin: Pose2 | None = None) -> OccupancyGrid:
    """Load a map image that has no YAML (a bare map_saver PGM, say).

    The image is read as :func:`load_map` reads a trinary map with the thresholds
    map_saver writes (:data:`DEFAULT_OCCUPIED_THRESH`, :data:`DEFAULT_FREE_THRESH`):
    black 0 is occupied, white 254 free, the grey 205 unknown.

    Raises:
        MapFileError: Missing, truncated or undecodable image, or a bad resolution.
    """
    cells = cells_from_pixels(read_image(image_path))
    return _grid(cells, resolution, origin if origin is not None else Pose2(), image_path)


def _grid(cells: npt.NDArray[np.int8], resolution: float, origin: Pose2,
          source: str | Path) -> OccupancyGrid:
    try:
        return OccupancyGrid(image_rows_to_grid_rows(cells), resolution, origin)
    except GridError as exc:
        raise MapFileError(f"{source}: {exc}") from None


def pixels_from_cells(
    cells: npt.NDArray[np.int8],
    mode: MapMode = MapMode.TRINARY,
    occupied_thresh: float = DEFAULT_OCCUPIED_THRESH,
    free_thresh: float = DEFAULT_FREE_THRESH,
    negate: bool = False,
) -> ImagePixels:
    """8-bit image samples for cells (any row order), as nav2 ``tryWriteMapToFile``.

    Scale mode returns an alpha plane (0 for unknown cells, else 255).
    """
    c = cells.astype(np.int32)
    unknown = (c < 0) | (c > 100)
    alpha: npt.NDArray[np.uint8] | None = None
    if mode is MapMode.TRINARY:
        free_int = int(np.rint(free_thresh * 100.0))
        occ_int = int(np.rint(occupied_thresh * 100.0))
        grey = np.full(c.shape, UnknownGrey, np.uint8)
        grey[~unknown & (c <= free_int)] = FreeGrey
        grey[~unknown & (c >= occ_int) & (c > free_int)] = OccupiedGrey
    elif mode is MapMode.SCALE:
        known = np.where(unknown, 50, c)
        grey = ((100 - known) * 510 + 100) // 200
        grey = grey.astype(np.uint8)
        alpha = np.where(unknown, 0, 255).astype(np.uint8)
    else:
        grey = np.where(unknown, 255, c).astype(np.uint8)
    if negate:
        grey = (255 - grey).astype(np.uint8)
    return ImagePixels(grey, alpha, 255)


def _float_text(value: float) -> str:
    text = repr(float(value))
    if "e" in text and "." not in text.split("e")[0]:
        mantissa, exponent = text.split("e")
        text = f"{mantissa}.0e{exponent}"
    return text


def _check_save_thresholds(occupied_thresh: float, free_thresh: float) -> None:
    if not (math.isfinite(occupied_thresh) and math.isfinite(free_thresh)):
        raise ConfigError("map thresholds must be finite")
    if occupied_thresh > 1.0:
        raise ConfigError(f"occupied_thresh must be 1.0 or less, got {occupied_thresh}")
    if free_thresh < 0.0:
        raise ConfigError(f"free_thresh must be 0.0 or greater, got {free_thresh}")
    if occupied_thresh <= free_thresh:
        raise ConfigError(
            f"free_thresh ({free_thresh}) must be smaller than occupied_thresh "
            f"({occupied_thresh})"
        )


def save_map(
    grid: OccupancyGrid,
    yaml_path: str | Path,
    mode: MapMode | str = MapMode.TRINARY,
    image_format: str | None = None,
    occupied_thresh: float = DEFAULT_OCCUPIED_THRESH,
    free_thresh: float = DEFAULT_FREE_THRESH,
    negate: bool = False,
) -> Path:
    """Save a grid as map_server YAML + image, readable by :func:`load_map` and nav2.

    Args:
        grid: The map.
        yaml_path: The YAML file to write; the image goes beside it with the same
            stem (``.yaml`` is appended when the name has no YAML suffix).
        mode: ``trinary``, ``scale`` or ``raw``.
        image_format: ``pgm``, ``png`` (or another Pillow format such as ``bmp``);
            defaults to ``png`` for scale (it needs transparency) and ``pgm`` otherwise.
        occupied_thresh: Written to the YAML; trinary writes cells ≥ rint(100 x it) black.
        free_thresh: Written to the YAML; trinary writes cells ≤ rint(100 x it) white.
        negate: Write inverted shades and ``negate: 1`` (not for raw mode, whose
            reading in nav2 ignores ``negate``).

    Returns:
        The YAML path.

    Raises:
        ConfigError: Unknown mode, bad thresholds, raw with ``negate``.
        MapFileError: The files cannot be written.
    """
    try:
        map_mode = MapMode(mode)
    except ValueError:
        choices = ", ".join(m.value for m in MapMode)
        raise ConfigError(f"unknown map mode {mode!r} (expected {choices})") from None
    _check_save_thresholds(occupied_thresh, free_thresh)
    if negate and map_mode is MapMode.RAW:
        raise ConfigError("negate is not supported in raw mode (nav2 ignores it when reading)")
    if grid.width == 0 or grid.height == 0:
        raise MapFileError(f"{yaml_path}: cannot save an empty {grid.width}x{grid.height} grid")
    fmt = (image_format or ("png" if map_mode is MapMode.SCALE else "pgm")).lower().lstrip(".")
    ypath = Path(yaml_path)
    if ypath.suffix.lower() not in (".yaml", ".yml"):
        ypath = ypath.with_name(ypath.name + ".yaml")
    image_path = ypath.with_suffix(f".{fmt}")
    pixels = pixels_from_cells(
        image_rows_to_grid_rows(grid.data), map_mode, occupied_thresh, free_thresh, negate
    )
    _write_image(image_path, pixels, fmt)
    text = _map_yaml(image_path.name, map_mode, grid, occupied_thresh, free_thresh, negate)
    tmp_yaml = _temp_beside(ypath)
    try:
        tmp_yaml.write_text(text)
        os.replace(tmp_yaml, ypath)
    except OSError as exc:
        raise MapFileError(f"{ypath}: cannot write map YAML: {exc.strerror or exc}") from None
    finally:
        tmp_yaml.unlink(missing_ok=True)
    return ypath


def _write_image(image_path: Path, pixels: ImagePixels, fmt: str) -> None:
    """Write a map image beside its name and rename it into place (see :func:`save_map`)."""
    # Each file is written beside its name and renamed into place, so that a reader (a
    # teammate's dashboard, a mission checking convergence) never sees a partial file.
    tmp_image = _temp_beside(image_path)
    try:
        if fmt == "pgm":
            if pixels.alpha is not None:
                log.warning("%s: scale mode needs transparency; PGM drops it, so unknown "
                            "cells will load as known. Use image_format='png'.", image_path)
            write_pgm(tmp_image, pixels.colour, 255)
        else:
            _write_with_pillow(tmp_image, pixels, fmt)
        os.replace(tmp_image, image_path)
    except MapFileError as exc:
        raise MapFileError(str(exc).replace(str(tmp_image), str(image_path))) from None
    except OSError as exc:
        raise MapFileError(f"{image_path}: cannot write image: {exc.strerror or exc}") from None
    finally:
        tmp_image.unlink(missing_ok=True)


def _temp_beside(path: Path) -> Path:
    return path.with_name(f".{path.name}.{os.getpid()}.{threading.get_ident()}.tmp")


def _map_yaml(image: str, mode: MapMode, grid: OccupancyGrid, occupied_thresh: float,
              free_thresh: float, negate: bool) -> str:
    """The map_server YAML of a saved map (floats written so they read back exactly)."""
    o = grid.origin
    return (
        f"image: {image}\n"
        f"mode: {mode.value}\n"
        f"resolution: {_float_text(grid.resolution)}\n"
        f"origin: [{_float_text(o.x)}, {_float_text(o.y)}, {_float_text(o.theta)}]\n"
        f"negate: {1 if negate else 0}\n"
        f"occupied_thresh: {_float_text(occupied_thresh)}\n"
        f"free_thresh: {_float_text(free_thresh)}\n"
    )


def _write_with_pillow(path: Path, pixels: ImagePixels, fmt: str) -> None:
    from PIL import Image

    grey = np.asarray(pixels.colour, dtype=np.uint8)
    if pixels.alpha is not None:
        rgba = np.dstack([grey, grey, grey, np.asarray(pixels.alpha, dtype=np.uint8)])
        img = Image.fromarray(rgba, "RGBA")
    else:
        img = Image.fromarray(grey, "L")
    try:
        img.save(path, format=fmt.upper() if fmt != "jpg" else "JPEG")
    except (OSError, KeyError, ValueError) as exc:
        raise MapFileError(f"{path}: cannot write {fmt} image: {exc}") from None
