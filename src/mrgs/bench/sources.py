"""Pair sources of ``mrgs bench fusion`` and the splits of their logs and maps.

* ``holdout``: the split never used to tune anything, chosen by a fixed rule
  before any tuning: robot-run pairs of four corrected logs
  (:data:`HOLDOUT_LOGS`: Edmonton, FHW, Örebro, Seattle) and rotated crops of the
  CSAIL map whose B has its walls changed by one or two cells (dilated, thinned or
  offset), generated from seed ``1000 + seed``. Reported first.
* ``runs`` / ``crops``: as in :mod:`mrgs.bench.pairs`, from the *tune* or *check*
  logs and maps (``--split``).
* ``perturbed``: runs and crops pairs of the tune and check sets whose B is
  perturbed (:mod:`mrgs.bench.perturb`: walls dilated, thinned, shifted, salt
  noise, another resolution).
* ``seed-maps``: the seed's final maps (:mod:`mrgs.bench.seedmaps`).
* ``halmstad``: Tango-sliced maps (:mod:`mrgs.bench.halmstad`).
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np

from mrgs.bench.halmstad import halmstad_pairs
from mrgs.bench.pairs import MapPair, crop_pair, foreign_pair, runs_pair
from mrgs.bench.perturb import PERTURBATIONS, perturb
from mrgs.bench.seedmaps import seed_map_pairs
from mrgs.errors import ConfigError
from mrgs.grid import OccupancyGrid
from mrgs.io.carmen import Scans, read_scans
from mrgs.io.mapfile import load_image_map, load_map

__all__ = ["CHECK_LOGS", "CHECK_MAPS", "HOLDOUT_LOGS", "HOLDOUT_MAPS", "SOURCES",
           "TUNE_LOGS", "TUNE_MAPS", "source_pairs"]

TUNE_LOGS = ("intel/intel-corrected.log", "aces/aces-corrected.log",
             "fr079/freiburg-079-corrected.log.gz")
CHECK_LOGS = (
    "mit-csail/csail-corrected.log",
    "fr-campus/freiburg-campus-corrected.log.gz",
    "radish_corrected_other/acapulco-corrected.log.gz",
    "radish_corrected_other/belgioioso-corrected.log.gz",
    "radish_corrected_other/freiburg-101-corrected.log.gz",
    "radish_corrected_other/infinite-corridor-corrected.log.gz",
)
HOLDOUT_LOGS = (
    "radish_corrected_other/edmonton-corrected.log.gz",
    "radish_corrected_other/fhw-corrected.log.gz",
    "radish_corrected_other/orebro-corrected.log.gz",
    "radish_corrected_other/seattle-corrected.log.gz",
)
_PGM = "mrgs_multirobot/final_maps_pgm/"
_CB = "seed_grids/mrgs_compression_benchmark/"
# Maps under about 9 m across (arena, prelim, jm_robot) are too small for 7 m windows.
# The compression-benchmark PGMs (CC-BY) have no YAML: read at an assumed 0.05 m.
TUNE_MAPS = (_PGM + "intel_inner.yaml", _PGM + "isr_small__isr_small_gmapping__1.yaml",
             _PGM + "isr_small__isr_small_karto__2.yaml", _CB + "intel.pgm")
CHECK_MAPS = (_PGM + "intel_outer.yaml", _PGM + "isr_small__isr_small_gmapping__2.yaml",
              _PGM + "isr_small__isr_small_gmapping__3.yaml",
              _PGM + "isr_small__isr_small_karto__1.yaml",
              _PGM + "isr_small__isr_small_karto__3.yaml", _CB + "aces.pgm")
HOLDOUT_MAPS = (_CB + "csail.pgm",)
#: Resolution assumed for PGMs without a YAML.
PGM_RESOLUTION = 0.05
#: Share of ``runs`` pairs whose maps come from two different logs (no overlap).
FOREIGN_SHARE = 0.15
#: Wall changes of the held-out crops (one or two cells).
HOLDOUT_WALLS = ("dilate-1", "dilate-2", "thin", "shift")
#: Every source, in report order.
SOURCES: tuple[str, ...] = ("holdout", "runs", "crops", "perturbed", "seed-maps", "halmstad")


def _short(rel: str) -> str:
    return Path(rel).name.split("-corrected")[0].removesuffix(".yaml").removesuffix(".pgm")


class _Loader:
    """Logs and maps of the shared data, each read once."""

    def __init__(self, root: Path) -> None:
        self.root = root
        self.cache: dict[str, Scans | OccupancyGrid] = {}

    def get(self, rel: str) -> Scans | OccupancyGrid:
        if rel not in self.cache:
            path = self.root / rel
            if rel.endswith((".log", ".log.gz")):
                self.cache[rel] = read_scans(path)
            elif rel.endswith(".pgm"):
                self.cache[rel] = load_image_map(path, PGM_RESOLUTION)
            else:
                self.cache[rel] = load_map(path)
        return self.cache[rel]


def _one(load: _Loader, paths: tuple[str, ...], rng: np.random.Generator) -> MapPair | None:
    """One pair from a random log (runs or foreign) or map (crop) of ``paths``."""
    rel = paths[int(rng.integers(0, len(paths)))]
    name = _short(rel)
    item = load.get(rel)
    if isinstance(item, Scans):
        if len(paths) > 1 and rng.random() < FOREIGN_SHARE:
            other = paths[int(rng.integers(0, len(paths)))]
            b = load.get(other)
            return (foreign_pair(item, b, rng, f"{name}|{_short(other)}")
                    if other != rel and isinstance(b, Scans) else None)
        return runs_pair(item, rng, name)
    overlap = float(rng.choice([0.0, 0.2, 0.4, 0.6, 0.8]))
    return crop_pair(item, rng, overlap, side=int(rng.integers(250, 600)), name=name)


def _perturbed(pair: MapPair, names: tuple[str, ...], rng: np.random.Generator,
               source: str) -> MapPair:
    how = names[int(rng.integers(0, len(names)))]
    b = perturb(pair.b, how, rng)
    return MapPair(pair.a, b, pair.truth, source, f"{pair.name}+{how}")


def _generated(load: _Loader, paths: tuple[str, ...], n: int, rng: np.random.Generator,
               source: str, walls: tuple[str, ...] = ()) -> Iterator[MapPair]:
    made = tries = 0
    while made < n and tries < 5 * n + 10:
        tries += 1
        pair = _one(load, paths, rng)
        if pair is None:
            continue
        made += 1
        if walls and (source == "perturbed" or pair.source == "crops"):
            yield _perturbed(pair, walls, rng, source)
        else:
            yield MapPair(pair.a, pair.b, pair.truth, source, pair.name)


def source_pairs(source: str, split: str, n: int, seed: int, root: Path) -> Iterator[MapPair]:
    """The pairs of one source (``n`` per generated source; every seed-maps pair).

    Raises:
        ConfigError: Unknown source or split.
    """
    if split not in ("tune", "check", "all"):
        raise ConfigError(f"unknown split {split!r} (known: tune, check, all)")
    logs = {"tune": TUNE_LOGS, "check": CHECK_LOGS, "all": TUNE_LOGS + CHECK_LOGS}[split]
    maps = {"tune": TUNE_MAPS, "check": CHECK_MAPS, "all": TUNE_MAPS + CHECK_MAPS}[split]
    load = _Loader(root)
    if source == "holdout":
        rng = np.random.default_rng([1000 + seed, 0])
        half = n // 2
        yield from _generated(load, HOLDOUT_LOGS, n - half, rng, source)
        yield from _generated(load, HOLDOUT_MAPS, half, rng, source, HOLDOUT_WALLS)
    elif source in ("runs", "crops"):
        rng = np.random.default_rng([seed, 0 if source == "runs" else 1])
        yield from _generated(load, logs if source == "runs" else maps, n, rng, source)
    elif source == "perturbed":
        rng = np.random.default_rng([seed, 2])
        yield from _generated(load, logs + maps, n, rng, source, PERTURBATIONS)
    elif source == "seed-maps":
        yield from seed_map_pairs(root)
    elif source == "halmstad":
        yield from halmstad_pairs(root, n, seed)
    else:
        raise ConfigError(f"unknown source {source!r} (known: {', '.join(SOURCES)})")
