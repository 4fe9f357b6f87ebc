"""``mrgs bench fusion``: map alignment on real maps with ground truth.

Pair sources (:mod:`mrgs.bench.sources`), each reported on its own: ``holdout``
(never used for tuning; reported first), ``runs`` (maps of two robot runs of a
corrected CARMEN log that share no scan, each in its own random frame), ``crops``
(overlapping windows of real maps, one rotated over the full circle, with light
noise), ``perturbed`` (runs and crops with B's walls dilated, thinned, shifted,
salted or resampled), ``seed-maps`` (the seed's own final maps: cross-SLAM,
cross-resolution, cross-day, against annotated references; different buildings
as negatives) and ``halmstad`` (Tango maps of four buildings). Every method runs
on every pair in the same run, next to the m-explore baseline.

Per source and band of true overlap (< 0.4, 0.4-0.6, > 0.6; the overlap of the
ground-truth placement as defined by :func:`mrgs.fusion.score`) it reports the
accepted-and-correct rate at the strict (< 1°, < 0.10 m), mid (< 1.5°, < 0.15 m,
the seed-maps target) and loose (< 3°, < 0.5 m) tolerances, the false-accept
rate (accepted but wrong at the loose tolerance) and the median / p95 CPU time
per pair. The translation error is that of the transform; each map's world
frame lies on the map (a robot's start frame), so it is the error near the maps.

``--seeds 0,1,2,3`` runs several independent draws of every generated source in one
run: the summary pools them, and a second table gives each draw's rate at overlap
>= 0.4 beside the pooled one. One draw of 10 to 25 pairs per band moves by several
points from seed to seed (the ``perturbed`` source from 65 % to 93 % at >= 0.4), so a
target is judged on the pool and on its worst draw, not on the default seed alone.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from rich.console import Console
from rich.table import Table

from mrgs.bench.mexplore import mexplore_align
from mrgs.bench.seedmaps import check_image
from mrgs.bench.sources import SOURCES, source_pairs
from mrgs.datasets import shared_data_dir
from mrgs.errors import ConfigError
from mrgs.fusion import Alignment, align, score
from mrgs.grid import OccupancyGrid

__all__ = ["Record", "per_draw", "register", "run_bench", "run_draws", "summarize"]

STRICT = (math.radians(1.0), 0.10)
MID = (math.radians(1.5), 0.15)
LOOSE = (math.radians(3.0), 0.50)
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
    draw: int = 0

    def correct(self, tol: tuple[float, float]) -> bool:
        """Within ``(rotation rad, translation m)`` of the truth."""
        return self.err_r < tol[0] and self.err_t < tol[1]


def run_bench(pairs: int, seed: int, methods: list[str], sources: list[str], split: str,
              progress: Callable[[str], None] | None = None,
              render: Path | None = None) -> list[Record]:
    """Run ``methods`` on the pairs of each source; one record per (pair, method).

    Args:
        pairs: Pairs per generated source (seed-maps always uses all its pairs).
        seed: Seed of the pair generation.
        methods: Keys of :data:`ALIGNERS`.
        sources: Keys of :data:`mrgs.bench.sources.SOURCES`.
        split: ``tune``, ``check`` or ``all`` logs and maps for runs, crops, perturbed.
        progress: Called with one line per pair.
        render: Folder to write a check image of each pair's reference placement
            (:func:`mrgs.bench.seedmaps.check_image`), for annotating by eye.

    Raises:
        ConfigError: Unknown method, source or split, or no shared data.
    """
    root = shared_data_dir()
    if root is None:
        raise ConfigError("shared data not found: set MRGS_DATA")
    for m in methods:
        if m not in ALIGNERS:
            raise ConfigError(f"unknown method {m!r} (known: {', '.join(ALIGNERS)})")
    records: list[Record] = []
    for source in sources:
        for k, pair in enumerate(source_pairs(source, split, pairs, seed, root)):
            overlap = 0.0 if pair.truth is None else score(pair.a, pair.b, pair.truth)[1]
            if render is not None and pair.truth is not None:
                render.mkdir(parents=True, exist_ok=True)
                name = pair.name.replace("|", "__").replace("/", "_")
                cv2.imwrite(str(render / f"{source}_{k:03d}_{name}.png"),
                            check_image(pair.a, pair.b, pair.truth))
            for m in methods:
                t0 = time.process_time()
                al = ALIGNERS[m](pair.a, pair.b)
                dt = time.process_time() - t0
                err_t, err_r = ((math.inf, math.inf) if pair.truth is None
                                else al.transform.distance(pair.truth))
                records.append(Record(source, pair.name, overlap, m, al.accepted, err_t,
                                      err_r, dt, al.reason, seed))
            if progress is not None:
                progress(f"{source} {k + 1} {pair.name} overlap={overlap:.2f}")
    return records


#: Sources that do not depend on the seed (run with the first draw only).
_ONE_DRAW = ("seed-maps",)


def run_draws(pairs: int, seeds: Sequence[int], methods: list[str], sources: list[str],
              split: str, progress: Callable[[str], None] | None = None,
              render: Path | None = None) -> list[Record]:
    """:func:`run_bench` for each seed (one draw each), records concatenated.

    ``seed-maps`` does not depend on the seed (every pair, every time): it runs with the
    first draw only, so that pooling counts each of its pairs once.
    """
    if not seeds:
        raise ConfigError("--seeds: give at least one seed")
    if len(set(seeds)) != len(seeds):
        raise ConfigError(f"--seeds: each draw once, got {list(seeds)}")
    records: list[Record] = []
    for i, seed in enumerate(seeds):
        these = [s for s in sources if i == 0 or s not in _ONE_DRAW]
        if these:
            records += run_bench(pairs, seed, methods, these, split, progress,
                                 render if i == 0 else None)
    return records


def per_draw(records: list[Record]) -> list[dict[str, Any]]:
    """Per (source, method): each draw's strict rate at overlap >= 0.4, and the pool.

    Rows also give each draw's pair count and false-accept rate over all its pairs, and
    the lowest and highest draw; the rates are :func:`summarize`'s, per draw. Sources
    that do not depend on the seed (``seed-maps``) are left out, of ``all`` too.
    """
    kept = [r for r in records if r.source not in _ONE_DRAW]
    by_draw: dict[int, list[Record]] = {}
    for r in kept:
        by_draw.setdefault(r.draw, []).append(r)
    if len(by_draw) < 2:
        return []

    def rows_of(rs: list[Record]) -> dict[tuple[str, str, str], dict[str, Any]]:
        return {(row["source"], row["band"], row["method"]): row for row in summarize(rs)}

    each = {d: rows_of(rs) for d, rs in sorted(by_draw.items())}
    pooled = rows_of(kept)
    out = []
    for src, band, method in pooled:   # summarize's order
        if band != "all":
            continue
        draws = {}
        for d, rows in each.items():
            hi, every = rows.get((src, ">=0.4", method)), rows.get((src, "all", method))
            if every is not None:
                draws[str(d)] = {"pairs": hi["pairs"] if hi else 0,
                                 "strict_pct": hi["strict_pct"] if hi else float("nan"),
                                 "false_accept_pct": every["false_accept_pct"]}
        if len(draws) < 2:
            continue
        rates = [v["strict_pct"] for v in draws.values() if v["pairs"]]
        hi = pooled.get((src, ">=0.4", method))
        out.append({
            "source": src, "method": method, "draws": draws,
            "pooled_pairs": hi["pairs"] if hi else 0,
            "pooled_strict_pct": hi["strict_pct"] if hi else float("nan"),
            "lowest_pct": min(rates) if rates else float("nan"),
            "highest_pct": max(rates) if rates else float("nan"),
        })
    return out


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
    order = {name: i for i, name in enumerate(SOURCES)} | {"all": len(SOURCES)}
    border = {b[0]: i for i, b in enumerate(BANDS)} | {">=0.4": 3, "all": 4}
    rows = []
    for (src, band, method), rs in sorted(
            groups.items(), key=lambda kv: (order.get(kv[0][0], 9), border[kv[0][1]], kv[0][2])):
        times = np.array([r.seconds for r in rs])
        rows.append({
            "source": src, "band": band, "method": method, "pairs": len(rs),
            "strict_pct": _rate(sum(r.accepted and r.correct(STRICT) for r in rs), len(rs)),
            "mid_pct": _rate(sum(r.accepted and r.correct(MID) for r in rs), len(rs)),
            "loose_pct": _rate(sum(r.accepted and r.correct(LOOSE) for r in rs), len(rs)),
            "false_accept_pct": _rate(sum(r.accepted and not r.correct(LOOSE) for r in rs),
                                      len(rs)),
            "accepted_pct": _rate(sum(r.accepted for r in rs), len(rs)),
            "median_s": float(np.median(times)), "p95_s": float(np.percentile(times, 95)),
        })
    return rows


def _table(rows: list[dict[str, Any]], title: str) -> Table:
    table = Table(title=title)
    for col in ("source", "overlap", "method", "pairs", "strict ok %", "mid ok %", "loose ok %",
                "false acc %", "accepted %", "median s", "p95 s"):
        table.add_column(col, justify="left" if col in ("source", "overlap", "method")
                         else "right")
    for r in rows:
        table.add_row(r["source"], r["band"], r["method"], str(r["pairs"]),
                      f"{r['strict_pct']:.1f}", f"{r['mid_pct']:.1f}", f"{r['loose_pct']:.1f}",
                      f"{r['false_accept_pct']:.1f}", f"{r['accepted_pct']:.1f}",
                      f"{r['median_s']:.3f}", f"{r['p95_s']:.3f}")
    return table


def _draw_table(rows: list[dict[str, Any]], seeds: list[int]) -> Table:
    table = Table(title="strict ok % at overlap >= 0.4 per draw (pairs), and pooled")
    for col in ("source", "method", *[f"seed {s}" for s in seeds], "pooled", "lowest",
                "false acc % (worst draw)"):
        table.add_column(col, justify="left" if col in ("source", "method") else "right")
    for r in rows:
        cells = []
        for s in seeds:
            d = r["draws"].get(str(s))
            cells.append("-" if d is None else f"{d['strict_pct']:.1f} ({d['pairs']})")
        worst = max(d["false_accept_pct"] for d in r["draws"].values())
        table.add_row(r["source"], r["method"], *cells,
                      f"{r['pooled_strict_pct']:.1f} ({r['pooled_pairs']})",
                      f"{r['lowest_pct']:.1f}", f"{worst:.1f}")
    return table


def _seeds(text: str) -> list[int]:
    try:
        return [int(s) for s in text.split(",") if s.strip()]
    except ValueError:
        raise ConfigError(f"--seeds: comma-separated integers, got {text!r}") from None


def _main(args: argparse.Namespace) -> int:
    from mrgs.cli.args import output_file

    output_file(args.json, "--json")
    console = Console(width=None if sys.stdout.isatty() else 150)
    methods = [m.strip() for m in args.methods.split(",") if m.strip()]
    sources = [s.strip() for s in args.sources.split(",") if s.strip()]

    def progress(msg: str) -> None:
        if args.verbose_pairs:
            console.log(msg)

    seeds = _seeds(args.seeds) if args.seeds else [args.seed]
    records = run_draws(args.pairs, seeds, methods, sources, args.split, progress,
                        args.render)
    rows = summarize(records)
    which = f"seed {seeds[0]}" if len(seeds) == 1 else f"seeds {','.join(map(str, seeds))} pooled"
    title = (f"mrgs bench fusion: {args.pairs} pairs per source, {which}, "
             f"split {args.split} (CPU seconds per pair)")
    console.print(_table(rows, title))
    draws = per_draw(records)
    if draws:
        console.print(_draw_table(draws, seeds))
    if args.json:
        doc = {"pairs": args.pairs, "seed": seeds[0], "seeds": seeds, "split": args.split,
               "methods": methods, "sources": sources, "summary": rows, "draws": draws,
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
    p.add_argument("--seeds", metavar="S,S,...",
                   help="several draws in one run (e.g. 0,1,2,3): pooled, and per draw")
    p.add_argument("--methods", default="auto,hough,features,mexplore",
                   help="comma-separated methods (auto, hough, features, mexplore)")
    p.add_argument("--sources", default=",".join(SOURCES),
                   help=f"comma-separated sources ({', '.join(SOURCES)}); holdout is never "
                   "used for tuning")
    p.add_argument("--split", default="all", choices=("tune", "check", "all"),
                   help="logs/maps of runs, crops and perturbed: tune, check or all")
    p.add_argument("--render", metavar="DIR", type=Path,
                   help="write a check image of every pair's reference placement")
    p.add_argument("--json", metavar="PATH", help="write the summary and records as JSON")
    p.add_argument("--verbose-pairs", action="store_true", help="log every pair")
    p.set_defaults(func=_main)
