"""``mrgs map LOG --out DIR``: build an occupancy map from a CARMEN log with known poses.

Writes ``DIR/NAME.yaml`` + ``DIR/NAME.pgm`` (map_server format), with ``--every K``
also ``DIR/NAME_<scans>.yaml`` after every K scans, and with ``--png`` a picture.
With ``--relations FILE`` the raw log's odometry poses are first corrected by SE(2)
pose-graph optimisation against the relations (:mod:`mrgs.mapping.posegraph`).
``mrgs map --demo intel --out out/ --png out/intel.png`` does that for the bundled
raw Intel log and its ground-truth relations.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

from mrgs.cli.args import number, output_dir, output_file
from mrgs.errors import ConfigError

if TYPE_CHECKING:
    from mrgs.io.carmen import Scans

__all__ = ["DEMOS", "SCAN_CHOICES", "register", "run"]

#: ``--demo`` names and their bundled raw log and relations files.
DEMOS: dict[str, tuple[str, str]] = {"intel": ("intel.clf.bz2", "intel.relations")}
#: ``--scans`` choices: integrate every scan, or only those a relation constrains.
SCAN_CHOICES = ("related", "all")

_SUFFIXES = (".gz", ".bz2", ".log", ".clf", ".txt", ".g2o")


def _default_name(log: Path) -> str:
    name = log.name
    stripped = True
    while stripped:
        stripped = False
        for suffix in _SUFFIXES:
            if name.endswith(suffix) and len(name) > len(suffix):
                name, stripped = name[: -len(suffix)], True
    return name


def register(sub: Any) -> None:
    """Add ``mrgs map`` to the top-level subparsers."""
    p: argparse.ArgumentParser = sub.add_parser(
        "map", help="build an occupancy map from a CARMEN log with known poses",
        description="Integrate the scans of a CARMEN log (FLASER / ROBOTLASER1; plain, .gz or "
                    ".bz2) into a log-odds occupancy grid at their logged poses, and write it "
                    "as map_server YAML + PGM. Raw odometry gives a smeared map: use a "
                    "corrected (*-corrected.log) log, or a raw log with --relations.",
    )
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("log", type=Path, nargs="?", help="CARMEN log file")
    src.add_argument("--demo", choices=sorted(DEMOS),
                     help="use a bundled raw log and its relations instead")
    p.add_argument("--relations", type=Path, metavar="PATH",
                   help="correct the poses first: pose-graph optimisation of the log's "
                        "odometry with these relations (t1 t2 dx dy dz roll pitch yaw)")
    p.add_argument("--scans", choices=SCAN_CHOICES, default="related",
                   help="with relations: map only the scans a relation constrains "
                        "(sharpest; default) or all scans")
    p.add_argument("--out", type=Path, required=True, help="output folder (created)")
    p.add_argument("--name", help="base name of the map files (default: from the log name)")
    p.add_argument("--resolution", type=number(float, 0, above=True), default=0.05,
                   help="metres per cell (0.05)")
    p.add_argument("--every", type=number(int, 0), default=0, metavar="K",
                   help="also write the map after every K scans, as a SLAM node would")
    p.add_argument("--png", type=Path, help="also render the final map to this PNG")
    p.add_argument("--max-range", type=float, default=None,
                   help="readings >= this are no return (default: detected from the log)")
    p.add_argument("--no-return-range", type=float, default=0.0,
                   help="free space cleared along beams without a return (m; default 0 = none)")
    p.add_argument("--max-usable-range", type=float, default=float("inf"),
                   help="returns beyond this mark no hit and clear free space up to it")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run ``mrgs map``."""
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeRemainingColumn

    from mrgs.datasets import bundled
    from mrgs.io.carmen import read_scans
    from mrgs.io.mapfile import save_map
    from mrgs.mapping.logodds import Mapper, MapperConfig

    if args.demo:
        log_path, rel_path = (bundled(f) for f in DEMOS[args.demo])
        if args.relations is not None:
            rel_path = Path(args.relations)
    else:
        log_path, rel_path = Path(args.log), args.relations
    name = args.name or (args.demo if args.demo else _default_name(log_path))
    config = MapperConfig(resolution=args.resolution, no_return_range=args.no_return_range,
                          max_usable_range=args.max_usable_range)
    out_dir = output_dir(Path(args.out), "--out")
    output_file(args.png, "--png")
    console = Console(stderr=True)
    t_read = time.perf_counter()
    scans = read_scans(log_path, max_range=args.max_range)
    if len(scans) == 0:
        raise ConfigError(f"{log_path}: the log has no FLASER or ROBOTLASER1 scans")
    print(f"read {len(scans)} scans from {log_path.name} in "
          f"{time.perf_counter() - t_read:.1f} s")
    if rel_path is not None:
        scans = _correct(scans, Path(rel_path), args.scans)
    mapper = Mapper(config)
    step = args.every if args.every else config.batch_size  # same batches as build_map
    written: list[Path] = []
    t0 = time.perf_counter()
    with Progress("[progress.description]{task.description}", BarColumn(),
                  MofNCompleteColumn(), TimeRemainingColumn(), console=console,
                  disable=args.no_progress or not console.is_terminal, transient=True) as bar:
        task = bar.add_task(f"mapping {log_path.name}", total=len(scans))
        for a in range(0, len(scans), step):
            b = min(len(scans), a + step)
            mapper.integrate(scans[a:b])
            bar.update(task, completed=b)
            if args.every and b < len(scans):
                written.append(save_map(mapper.grid(), out_dir / f"{name}_{b:06d}.yaml"))
    elapsed = time.perf_counter() - t0
    grid = mapper.grid()
    final = save_map(grid, out_dir / f"{name}.yaml")
    if args.png:
        from mrgs.io.render import save_png

        save_png(grid, args.png)
    rate = len(scans) / elapsed if elapsed > 0 else float("inf")
    print(f"{name}: {len(scans)} scans -> {grid.width}x{grid.height} cells at "
          f"{grid.resolution:g} m in {elapsed:.2f} s ({rate:.0f} scans/s)", file=sys.stdout)
    if written:
        print(f"wrote {len(written)} intermediate maps {written[0].name} .. {written[-1].name}")
    print(f"wrote {final}" + (f" and {args.png}" if args.png else ""))
    return 0


def _correct(scans: Scans, rel_path: Path, which: str) -> Scans:
    """Pose-graph-correct ``scans`` with the relations at ``rel_path``; print what it did."""
    import numpy as np

    from mrgs.io.relations import match, read_relations
    from mrgs.mapping.posegraph import correct_scans, relation_errors

    relations = read_relations(rel_path)
    if len(relations) == 0:
        raise ConfigError(f"--relations {rel_path}: the file holds no relations")
    i, j, z = match(relations, scans)
    before = relation_errors(scans.poses, i, j, z)
    fixed, report = correct_scans(scans, relations)
    after = relation_errors(fixed.poses, i, j, z)
    state = "converged" if report.converged else "NOT converged"
    print(f"pose graph: {report.nodes} poses, {report.edges} edges ({len(i)} relations from "
          f"{rel_path.name}), {report.iterations} iterations in {report.seconds:.1f} s, "
          f"{state}; chi2 {report.chi2_initial:.4g} -> {report.chi2_final:.4g}")
    print(f"relation error (Kuemmerle): odometry {before[0].mean():.3f} m / "
          f"{np.degrees(before[1].mean()):.2f} deg -> optimised {after[0].mean():.3f} m / "
          f"{np.degrees(after[1].mean()):.2f} deg")
    if which == "related":
        keep = np.unique(np.concatenate((i, j)))
        print(f"integrating the {len(keep)} of {len(scans)} scans that a relation constrains "
              "(--scans all for every scan)")
        return fixed[keep]
    return fixed
