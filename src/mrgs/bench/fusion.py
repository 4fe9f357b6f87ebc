"""``mrgs bench fusion``: map alignment on real partial maps with ground truth.

Two pair sources (see :mod:`mrgs.bench.pairs`): ``runs`` (the headline: maps of
two robot runs of a corrected CARMEN log that share no scan, each in its own
random frame) and ``crops`` (overlapping windows of real maps, one rotated over
the full circle, with light noise). Every method runs on every pair in the same
run, next to the m-explore baseline.

Per source and band of true overlap (< 0.4, 0.4-0.6, > 0.6; the overlap of the
ground-truth placement as defined by :func:`mrgs.fusion.score`) it reports the
accepted-and-correct rate at the strict (< 1°, < 0.10 m) and loose (< 3°,
< 0.5 m) tolerances, the false-accept rate (accepted but wrong at the loose
tolerance) and the median / p95 time per pair. The translation error is that of
the transform; each map's world frame lies on the map (a robot's start frame),
so it is the error near the maps, not one amplified by a far-away frame origin.

Logs and maps are split into a *tune* set (used to choose the thresholds of
:class:`mrgs.fusion.FusionConfig`) and a *check* set never used for tuning
(``--split``).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Callable, Iterator
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
from rich.console import Console
from rich.table import Table

from mrgs.bench.mexplore import mexplore_align
from mrgs.bench.pairs import MapPair, crop_pair, foreign_pair, runs_pair
from mrgs.datasets import shared_data_dir
from mrgs.errors import ConfigError
from mrgs.fusion import Alignment, align, score
from mrgs.grid import OccupancyGrid
from mrgs.io.carmen import Scans, read_scans
from mrgs.io.mapfile import image_rows_to_grid_rows, load_image_map, load_map
from mrgs.io.pgm import read_pgm

__all__ = ["CHECK_LOGS", "CHECK_MAPS", "TUNE_LOGS", "TUNE_MAPS", "Record", "register",
           "run_bench", "summarize"]

TUNE_LOGS = ("intel/intel-corrected.log", "aces/aces-corrected.log",
             "fr079/freiburg-079-corrected.log.gz")
CHECK_LOGS = (
    "mit-csail/csail-corrected.log",
    "fr-campus/freiburg-campus-corrected.log.gz",
    "radish_corrected_other/acapulco-corrected.log.gz",
    "radish_corrected_other/belgioioso-corrected.log.gz",
    "radish_corrected_other/edmonton-corrected.log.gz",
    "radish_corrected_other/fhw-corrected.log.gz",
    "radish_corrected_other/freiburg-101-corrected.log.gz",
    "radish_corrected_other/infinite-corridor-corrected.log.gz",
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
              _PGM + "isr_small__isr_small_karto__3.yaml", _CB + "aces.pgm", _CB + "csail.pgm")
#: Resolution assumed for PGMs without a YAML.
PGM_RESOLUTION = 0.05

STRICT = (math.radians(1.0), 0.10)
LOOSE = (math.radians(3.0), 0.50)
#: Share of ``runs`` pairs whose maps come from two different logs (no overlap).
FOREIGN_SHARE = 0.15
BANDS = (("<0.4", 0.0, 0.4), ("0.4-0.6", 0.4, 0.6), (">0.6", 0.6, math.inf))

Aligner = Callable[[OccupancyGrid, OccupancyGrid], Alignment]


def _ours(method: str) -> Aligner:
    return lambda a, b: align(a, b, method)


ALIGNERS: dict[str, Aligner] = {
    "auto": _ours("auto"),
    "hough": _ours("hough"),
    "features": _ours("features"),
    "mexplore": mexplore_align,
}


@dataclass(frozen=True)
class Record:
    """One method on one pair."""

    source: str
    pair: str
    overlap: float
    method: str
    accepted: bool
    err_t: float
    err_r: float
    seconds: float
    reason: str

    def correct(self, tol: tuple[float, float]) -> bool:
        """Within ``(rotation rad, translation m)`` of the truth."""
        return self.err_r < tol[0] and self.err_t < tol[1]


def _short(rel: str) -> str:
    return Path(rel).name.split("-corrected")[0].removesuffix(".yaml").removesuffix(".pgm")


def trinary_pgm(path: Path, resolution: float) -> OccupancyGrid:
    """A map_server trinary PGM without YAML (0 occupied, 254 free, else unknown)."""
    pixels, _ = read_pgm(path)
    cells = np.where(pixels == 0, 100, np.where(pixels >= 250, 0, -1)).astype(np.int8)
    return OccupancyGrid(image_rows_to_grid_rows(cells), resolution)


def _pairs(source: str, paths: tuple[str, ...], n: int, seed: int,
           root: Path) -> Iterator[MapPair]:
    rng = np.random.default_rng([seed, 0 if source == "runs" else 1])
    cache: dict[str, Scans | OccupancyGrid] = {}

    def get(rel: str) -> Scans | OccupancyGrid:
        if rel not in cache:
            if source == "runs":
                cache[rel] = read_scans(root / rel)
            elif rel.endswith(".pgm"):
                cache[rel] = load_image_map(root / rel, PGM_RESOLUTION)
            else:
                cache[rel] = load_map(root / rel)
        return cache[rel]

    made = tries = 0
    while made < n and tries < 5 * n + 10:
        tries += 1
        rel = paths[int(rng.integers(0, len(paths)))]
        name = _short(rel)
        item = get(rel)
        if isinstance(item, Scans) and len(paths) > 1 and rng.random() < FOREIGN_SHARE:
            other = paths[int(rng.integers(0, len(paths)))]
            b = get(other)
            pair = (foreign_pair(item, b, rng, f"{name}|{_short(other)}")
                    if other != rel and isinstance(b, Scans) else None)
        elif isinstance(item, Scans):
            pair = runs_pair(item, rng, name)
        else:
            overlap = float(rng.choice([0.0, 0.2, 0.4, 0.6, 0.8]))
            pair = crop_pair(item, rng, overlap, side=int(rng.integers(250, 600)), name=name)
        if pair is not None:
            made += 1
            yield pair


def run_bench(pairs: int, seed: int, methods: list[str], sources: list[str], split: str,
              progress: Callable[[str], None] | None = None) -> list[Record]:
    """Run ``methods`` on ``pairs`` pairs of each source; one record per (pair, method).

    Raises:
        ConfigError: Unknown method, source or split, or no shared data.
    """
    root = shared_data_dir()
    if root is None:
        raise ConfigError("shared data not found: set MRGS_DATA")
    for m in methods:
        if m not in ALIGNERS:
            raise ConfigError(f"unknown method {m!r} (known: {', '.join(ALIGNERS)})")
    sets = {"runs": {"tune": TUNE_LOGS, "check": CHECK_LOGS},
            "crops": {"tune": TUNE_MAPS, "check": CHECK_MAPS}}
    records: list[Record] = []
    for source in sources:
        if source not in sets:
            raise ConfigError(f"unknown source {source!r} (known: runs, crops)")
        if split not in ("tune", "check", "all"):
            raise ConfigError(f"unknown split {split!r} (known: tune, check, all)")
        paths = (sets[source]["tune"] + sets[source]["check"] if split == "all"
                 else sets[source][split])
        for k, pair in enumerate(_pairs(source, paths, pairs, seed, root)):
            overlap = 0.0 if pair.truth is None else score(pair.a, pair.b, pair.truth)[1]
            for m in methods:
                t0 = time.process_time()
                al = ALIGNERS[m](pair.a, pair.b)
                dt = time.process_time() - t0
                err_t, err_r = ((math.inf, math.inf) if pair.truth is None
                                else al.transform.distance(pair.truth))
                records.append(Record(source, pair.name, overlap, m, al.accepted, err_t,
                                      err_r, dt, al.reason))
            if progress is not None:
                progress(f"{source} {k + 1}/{pairs} {pair.name} overlap={overlap:.2f}")
    return records


def _rate(hits: int, n: int) -> float:
    return 100.0 * hits / n if n else float("nan")


def summarize(records: list[Record]) -> list[dict[str, Any]]:
    """Rows per (source, band, method), plus ``all`` sources and the ``>=0.4`` band."""
    groups: dict[tuple[str, str, str], list[Record]] = {}
    for r in records:
        bands = [name for name, lo, hi in BANDS if lo <= r.overlap < hi]
        if r.overlap >= 0.4:
            bands.append(">=0.4")
        bands.append("all")
        for src in (r.source, "all"):
            for band in bands:
                groups.setdefault((src, band, r.method), []).append(r)
    order = {"runs": 0, "crops": 1, "all": 2}
    border = {b[0]: i for i, b in enumerate(BANDS)} | {">=0.4": 3, "all": 4}
    rows = []
    for (src, band, method), rs in sorted(
            groups.items(), key=lambda kv: (order.get(kv[0][0], 9), border[kv[0][1]], kv[0][2])):
        times = np.array([r.seconds for r in rs])
        rows.append({
            "source": src, "band": band, "method": method, "pairs": len(rs),
            "strict_pct": _rate(sum(r.accepted and r.correct(STRICT) for r in rs), len(rs)),
            "loose_pct": _rate(sum(r.accepted and r.correct(LOOSE) for r in rs), len(rs)),
            "false_accept_pct": _rate(sum(r.accepted and not r.correct(LOOSE) for r in rs),
                                      len(rs)),
            "accepted_pct": _rate(sum(r.accepted for r in rs), len(rs)),
            "median_s": float(np.median(times)), "p95_s": float(np.percentile(times, 95)),
        })
    return rows


def _table(rows: list[dict[str, Any]], title: str) -> Table:
    table = Table(title=title)
    for col in ("source", "overlap", "method", "pairs", "strict ok %", "loose ok %",
                "false acc %", "accepted %", "median s", "p95 s"):
        table.add_column(col, justify="left" if col in ("source", "overlap", "method")
                         else "right")
    for r in rows:
        table.add_row(r["source"], r["band"], r["method"], str(r["pairs"]),
                      f"{r['strict_pct']:.1f}", f"{r['loose_pct']:.1f}",
                      f"{r['false_accept_pct']:.1f}", f"{r['accepted_pct']:.1f}",
                      f"{r['median_s']:.3f}", f"{r['p95_s']:.3f}")
    return table


def _main(args: argparse.Namespace) -> int:
    from mrgs.cli.args import output_file

    output_file(args.json, "--json")
    console = Console(width=None if sys.stdout.isatty() else 150)
    methods = [m.strip() for m in args.methods.split(",") if m.strip()]
    sources = [s.strip() for s in args.sources.split(",") if s.strip()]

    def progress(msg: str) -> None:
        if args.verbose_pairs:
            console.log(msg)

    records = run_bench(args.pairs, args.seed, methods, sources, args.split, progress)
    rows = summarize(records)
    title = (f"mrgs bench fusion: {args.pairs} pairs per source, seed {args.seed}, "
             f"split {args.split} (CPU seconds per pair)")
    console.print(_table(rows, title))
    if args.json:
        doc = {"pairs": args.pairs, "seed": args.seed, "split": args.split,
               "methods": methods, "sources": sources, "summary": rows,
               "records": [asdict(r) for r in records]}
        Path(args.json).write_text(json.dumps(doc, indent=1))
    return 0


def register(sub: Any) -> None:
    """Add ``mrgs bench fusion``."""
    p: argparse.ArgumentParser = sub.add_parser(
        "fusion", help="map alignment on real partial maps with ground truth",
        description=__doc__.split("\n\n")[0] if __doc__ else None)
    p.add_argument("--pairs", type=int, default=40, help="pairs per source (default 40)")
    p.add_argument("--seed", type=int, default=0, help="seed of the pair generation")
    p.add_argument("--methods", default="auto,hough,features,mexplore",
                   help="comma-separated methods (auto, hough, features, mexplore)")
    p.add_argument("--sources", default="runs,crops", help="runs, crops or both")
    p.add_argument("--split", default="all", choices=("tune", "check", "all"),
                   help="logs/maps used for tuning, held out for checking, or all")
    p.add_argument("--json", metavar="PATH", help="write the summary and records as JSON")
    p.add_argument("--verbose-pairs", action="store_true", help="log every pair")
    p.set_defaults(func=_main)
