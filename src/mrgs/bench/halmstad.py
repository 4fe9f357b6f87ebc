"""The ``halmstad`` source of ``mrgs bench fusion``: Tango-sliced maps of four buildings.

The Halmstad robot maps (Shahbandi & Magnusson 2019; GPL-3.0, read from the
shared data folder, never copied) are pseudo-occupancy PNGs (0 occupied, 127
unknown, 255 free) of buildings E5, F5, HIH and KPT4A, each sliced from several
Google Tango sessions, with hand-placed keypoints per map and keypoint
associations per pair. The reference transform of a pair is the rigid
least-squares fit (Kabsch) of its associated keypoints, so the truth is only as
good as the hand-placed points: the source is scored at the loose tolerance.
The resolution is not given; :data:`RESOLUTION` is assumed, so metric errors
are in units of that assumption. Pairs of two buildings are the negatives.
"""

from __future__ import annotations

import itertools
import re
from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np

from mrgs.bench.pairs import MapPair
from mrgs.fusion.refine import kabsch
from mrgs.geometry import FloatArray, Pose2
from mrgs.grid import OccupancyGrid
from mrgs.io.mapfile import image_rows_to_grid_rows

__all__ = ["FOLDER", "RESOLUTION", "halmstad_pairs", "read_png"]

FOLDER = "halmstad_maps"
#: Assumed cell size (m) of the PNGs.
RESOLUTION = 0.05
_ASSOC = re.compile(r"association_([A-Z0-9]+_\d+)_([A-Z0-9]+_\d+)\.npy")


def read_png(path: Path) -> OccupancyGrid:
    """A Halmstad pseudo-occupancy PNG as a grid at :data:`RESOLUTION`."""
    img = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
    if img is None:
        raise FileNotFoundError(path)
    cells = np.where(img < 64, 100, np.where(img > 192, 0, -1)).astype(np.int8)
    return OccupancyGrid(image_rows_to_grid_rows(cells), RESOLUTION)


def _local(keypoints: FloatArray, height: int) -> FloatArray:
    """Image keypoints ``(col, row)`` to local metres (rows flipped as the grid is)."""
    return np.column_stack(((keypoints[:, 0] + 0.5) * RESOLUTION,
                            (height - keypoints[:, 1] - 0.5) * RESOLUTION))


def _truth(root: Path, na: str, nb: str, ha: int, hb: int) -> Pose2 | None:
    ann = root / FOLDER / "annotations"
    try:  # never unpickle: some association files hold Python objects
        assoc = np.load(ann / f"association_{na}_{nb}.npy", allow_pickle=False)
    except ValueError:
        return None
    if assoc.ndim != 2 or assoc.shape[0] < 3 or assoc.dtype.kind not in "iu":
        return None
    ka = _local(np.load(ann / f"keypoints_{na}.npy"), ha)
    kb = _local(np.load(ann / f"keypoints_{nb}.npy"), hb)
    return Pose2.from_matrix(kabsch(kb[assoc[:, 1]], ka[assoc[:, 0]]))


def halmstad_pairs(root: Path, n: int, seed: int) -> Iterator[MapPair]:
    """``n`` same-building pairs (chosen by ``seed``), then ``n // 4`` cross-building pairs."""
    base = root / FOLDER
    files = sorted(base.glob("*/pseudo_occupancy/*.png"))
    names = {p.stem: p for p in files}
    assoc = sorted(m.groups() for f in (base / "annotations").glob("association_*.npy")
                   if (m := _ASSOC.fullmatch(f.name)) and m[1] in names and m[2] in names)
    rng = np.random.default_rng([seed, 3])
    cache: dict[str, OccupancyGrid] = {}

    def grid(name: str) -> OccupancyGrid:
        if name not in cache:
            cache[name] = read_png(names[name])
        return cache[name]

    picked = [assoc[int(i)] for i in rng.permutation(len(assoc))[:n]]
    for na, nb in picked:
        a, b = grid(na), grid(nb)
        truth = _truth(root, na, nb, a.height, b.height)
        if truth is not None:
            yield MapPair(a, b, truth, "halmstad", f"{na}|{nb}")
    cross = [(x, y) for x, y in itertools.combinations(sorted(names), 2)
             if x.split("_")[0] != y.split("_")[0]]
    for k in rng.permutation(len(cross))[: max(1, n // 4)]:
        na, nb = cross[int(k)]
        yield MapPair(grid(na), grid(nb), None, "halmstad", f"{na}|{nb}")
