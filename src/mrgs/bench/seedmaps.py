"""The ``seed-maps`` source of ``mrgs bench fusion``: the seed's own final maps.

Every pair of maps of one place among ``mrgs_multirobot/final_maps_pgm`` (the
arena with its preliminary runs, the ISR corridor, the Intel bags, jm) is a
positive pair, cross-SLAM (GMapping / Karto), cross-resolution (0.01 / 0.05 m)
and cross-day included; every pair of maps of two different places is a
negative pair that must be rejected. The reference transforms come from the
annotation file ``seed_maps.json`` (each map's pose in its place's reference
map, checked by eye on :func:`check_image` renders; procedure in
docs/benchmarks.md). Maps judged corrupted are listed there with the reason and
left out.
"""

from __future__ import annotations

import itertools
import json
import math
from collections.abc import Iterator
from dataclasses import dataclass
from functools import cache
from importlib import resources
from pathlib import Path

import numpy as np
import numpy.typing as npt

from mrgs.bench.pairs import MapPair
from mrgs.errors import DataError
from mrgs.fusion.averaging import Edge, average_poses
from mrgs.fusion.frames import pixel_transform, warp_cells
from mrgs.fusion.resample import resample
from mrgs.geometry import Pose2
from mrgs.grid import OccupancyGrid
from mrgs.io.mapfile import load_map

__all__ = ["FOLDER", "Annotation", "annotate_place", "annotation", "check_image",
           "seed_map_pairs"]

#: Folder of the seed's final maps, relative to the shared data.
FOLDER = "mrgs_multirobot/final_maps_pgm"


@dataclass(frozen=True)
class Annotation:
    """Reference poses: place -> map stem -> pose in the place's reference map.

    Attributes:
        places: The annotated maps of each place.
        excluded: Maps left out of the same-place pairs: stem -> (place, reason).
    """

    places: dict[str, dict[str, Pose2]]
    excluded: dict[str, tuple[str, str]]

    def place_of(self, stem: str) -> str | None:
        """The place a map belongs to (``None`` when unknown)."""
        if stem in self.excluded:
            return self.excluded[stem][0]
        return next((p for p, maps in self.places.items() if stem in maps), None)


@cache
def annotation() -> Annotation:
    """The bundled annotation file ``seed_maps.json``.

    Raises:
        DataError: The file is malformed.
    """
    text = (resources.files("mrgs.bench") / "seed_maps.json").read_text()
    try:
        doc = json.loads(text)
        places = {place: {stem: Pose2(float(v[0]), float(v[1]), math.radians(float(v[2])))
                          for stem, v in maps.items()}
                  for place, maps in doc["places"].items()}
        excluded = {str(k): (str(v["place"]), str(v["reason"]))
                    for k, v in doc.get("excluded", {}).items()}
    except (KeyError, TypeError, ValueError, IndexError) as exc:
        raise DataError(f"seed_maps.json is malformed: {exc}") from exc
    return Annotation(places, excluded)


def seed_map_pairs(root: Path, negatives: bool = True) -> Iterator[MapPair]:
    """Every same-place pair (with its reference transform) and every cross-place pair.

    Excluded maps take part in the cross-place pairs only.

    Args:
        root: The shared data folder.
        negatives: Also yield the different-place pairs (``truth=None``).

    Raises:
        DataError: An annotated map is missing.
    """
    ann = annotation()
    folder = root / FOLDER
    stems = [s for maps in ann.places.values() for s in maps] + list(ann.excluded)
    grids: dict[str, OccupancyGrid] = {}
    for s in stems:
        path = folder / f"{s}.yaml"
        if not path.exists():
            raise DataError(f"seed map {path} is missing")
        grids[s] = load_map(path)
    pose = {s: p for maps in ann.places.values() for s, p in maps.items()}
    for sa, sb in itertools.combinations(stems, 2):
        same = ann.place_of(sa) == ann.place_of(sb)
        if (same and (sa in ann.excluded or sb in ann.excluded)) or (not same and not negatives):
            continue
        truth = pose[sa].inverse() @ pose[sb] if same else None
        yield MapPair(grids[sa], grids[sb], truth, "seed-maps", f"{_short(sa)}|{_short(sb)}")


def _short(stem: str) -> str:
    return (stem.replace("isr_small__isr_small_", "isr_").replace("arena__arena_", "arena_")
            .replace("prelim_jm_bags__", "").removesuffix("_crop"))


def check_image(a: OccupancyGrid, b: OccupancyGrid, transform: Pose2,
                ) -> npt.NDArray[np.uint8]:
    """BGR image of B placed on A by ``transform``, for checking an annotation by eye.

    A's walls are blue, B's red, walls of both black; free space white, unknown
    grey. North (A's +y) is up.
    """
    res = max(a.resolution, b.resolution)
    ga, gb = resample(a, res).crop(20), resample(b, res)
    inv = np.asarray(np.linalg.inv(pixel_transform(ga, gb, transform)), np.float64)
    bw = warp_cells(gb, ga.shape, inv)
    img = np.full((*ga.shape, 3), 255, np.uint8)
    img[(ga.data < 0) & (bw < 0)] = (200, 200, 200)
    oa, ob = ga.data >= 65, bw >= 65
    img[oa] = (255, 0, 0)
    img[ob] = (0, 0, 255)
    img[oa & ob] = (0, 0, 0)
    out: npt.NDArray[np.uint8] = np.ascontiguousarray(img[::-1])
    return out


def annotate_place(pairwise: dict[tuple[str, str], Pose2], ref: str,
                   ) -> tuple[dict[str, Pose2], dict[tuple[str, str], tuple[float, float]]]:
    """Per-map reference poses of one place from its checked pairwise transforms.

    Step 3 of the annotation procedure: every same-place pair was aligned with
    ``mrgs fuse --force`` (or :func:`mrgs.fusion.align`) and its render checked
    by eye; the checked transforms (``(x, y) -> T``: map y's frame into map x's)
    are motion-averaged (:func:`mrgs.fusion.averaging.average_poses`) so that every
    pair's reference transform is consistent around every cycle, and no single
    alignment is taken as its own truth.

    Returns:
        Each map's pose in ``ref``'s frame, and each pair's residual
        ``(metres, radians)`` against its checked transform.
    """
    keys = list(pairwise)
    out = average_poses([Edge(i, j, t) for (i, j), t in pairwise.items()], ref)
    return out.poses, dict(zip(keys, out.residuals, strict=True))
