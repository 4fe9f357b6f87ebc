"""``mrgs bench align``: how long one ``mrgs align`` takes, in process and through the CLI.

For each pair of map files (default: the seed's Intel inner/outer final maps, 1184 x 1024
and 736 x 768 cells), side by side in one run: ``--runs`` in-process alignments
(:func:`mrgs.fusion.align` on freshly loaded maps, so no per-grid cache is reused; wall
and CPU time), then ``--runs`` fresh ``mrgs align --json`` processes (wall and CPU time,
start-up included). Prints the median, minimum and maximum of each, the alignment's verdict, and
the load average: on a shared machine wall times are inflated by load, CPU times less.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from mrgs.errors import ConfigError

__all__ = ["DEFAULT_PAIRS", "register", "run", "time_cli", "time_in_process"]

#: Pair name -> the two map files, relative to the shared data folder.
DEFAULT_PAIRS: dict[str, tuple[str, str]] = {
    "intel inner/outer": ("mrgs_multirobot/final_maps_pgm/intel_inner.yaml",
                          "mrgs_multirobot/final_maps_pgm/intel_outer.yaml"),
}


def _spread(times: list[float]) -> dict[str, float]:
    return {"median_s": statistics.median(times), "min_s": min(times), "max_s": max(times)}


def time_in_process(map_a: Path, map_b: Path, runs: int) -> dict[str, Any]:
    """Wall and CPU seconds of ``align`` on freshly loaded maps, ``runs`` times."""
    from mrgs.fusion import align
    from mrgs.io.mapfile import load_map

    wall: list[float] = []
    cpu: list[float] = []
    verdict: dict[str, object] = {}
    for _ in range(runs):
        a, b = load_map(map_a), load_map(map_b)
        w0, c0 = time.perf_counter(), time.process_time()
        res = align(a, b)
        wall.append(time.perf_counter() - w0)
        cpu.append(time.process_time() - c0)
        verdict = res.as_dict()
    return {"wall": _spread(wall), "cpu": _spread(cpu), "result": verdict}


def time_cli(map_a: Path, map_b: Path, runs: int) -> dict[str, Any]:
    """Wall and CPU seconds of ``python -m mrgs align A B --json`` in fresh processes.

    Raises:
        ConfigError: The command fails.
    """
    wall: list[float] = []
    cpu: list[float] = []
    verdict: dict[str, object] = {}
    for _ in range(runs):
        r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        proc = subprocess.run([sys.executable, "-m", "mrgs", "align", str(map_a), str(map_b),
                               "--json"], capture_output=True, check=False)
        wall.append(time.perf_counter() - t0)
        r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpu.append(r1.ru_utime - r0.ru_utime + r1.ru_stime - r0.ru_stime)
        if proc.returncode != 0:
            raise ConfigError(f"mrgs align failed: {proc.stderr.decode()[-300:]}")
        verdict = json.loads(proc.stdout)
    return {"wall": _spread(wall), "cpu": _spread(cpu), "result": verdict}


def register(sub: Any) -> None:
    """Add ``mrgs bench align``."""
    p: argparse.ArgumentParser = sub.add_parser(
        "align", help="mrgs align time in process and through the CLI, side by side",
        description=__doc__.split("\n\n")[0] if __doc__ else None)
    p.add_argument("--pair", nargs=2, type=Path, metavar=("A.yaml", "B.yaml"),
                   help="time this pair of map files instead of the default pairs")
    p.add_argument("--runs", type=int, default=5, help="runs per case; median kept (5)")
    p.add_argument("--json", type=Path, help="write the results as JSON here")
    p.set_defaults(func=run)


def _pairs(args: argparse.Namespace) -> dict[str, tuple[Path, Path]]:
    if args.pair:
        a, b = args.pair
        for p in (a, b):
            if not p.exists():
                raise ConfigError(f"no such map file {str(p)!r}")
        return {f"{a.stem}/{b.stem}": (a, b)}
    from mrgs.datasets import shared_data_dir

    root = shared_data_dir()
    if root is None:
        raise ConfigError("the shared data folder is needed (set MRGS_DATA) or give --pair")
    return {name: (root / a, root / b) for name, (a, b) in DEFAULT_PAIRS.items()}


def run(args: argparse.Namespace) -> int:
    """Run ``mrgs bench align``."""
    from rich.console import Console
    from rich.table import Table

    if args.runs < 1:
        raise ConfigError(f"--runs must be >= 1, got {args.runs}")
    rows: list[dict[str, Any]] = []
    for name, (a, b) in _pairs(args).items():
        inproc = time_in_process(a, b, args.runs)
        cli = time_cli(a, b, args.runs)
        rows.append({"pair": name, "in_process": inproc, "cli": cli,
                     "accepted": inproc["result"]["accepted"],
                     "same_result_cli": cli["result"] == inproc["result"]})
    load = os.getloadavg()
    table = Table(title=f"mrgs align, median of {args.runs} runs "
                        f"(load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f})")
    for col in ("pair", "in process wall s", "in process CPU s", "CLI wall s", "CLI CPU s",
                "accepted"):
        table.add_column(col, justify="left" if col == "pair" else "right")
    for r in rows:
        ip, cl = r["in_process"], r["cli"]
        table.add_row(r["pair"], f"{ip['wall']['median_s']:.3f}", f"{ip['cpu']['median_s']:.3f}",
                      f"{cl['wall']['median_s']:.3f}", f"{cl['cpu']['median_s']:.3f}",
                      str(r["accepted"]))
    Console().print(table)
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        doc = {"bench": "align", "runs": args.runs, "loadavg": list(load), "results": rows}
        args.json.write_text(json.dumps(doc, indent=2))
    return 0
