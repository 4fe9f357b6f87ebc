"""``mrgs bench tree``: complete-map generation on real robot teams with ground truth.

For each corrected CARMEN log and team size n, the log is split into n disjoint robot
runs (:func:`mrgs.mapping.runs.split_runs`, each in a random frame), each run is mapped
with the known-pose mapper, and the merge tree fuses the n maps with the real aligner.
Reported per team: robots placed, robots placed wrong inside any component (not only
the reference robot's: a teammate whose frame is another component sees its joins), the
worst error of a placed robot's transform against the truth (relative to the reference
robot), the fusions of the first build, and the most global alignments a single-map
update needed in the steady state (every robot's map updated once), without and with
tracking (the robot node's mode), against ``ceil(log2 n) + 1``.

``reachable``: the robots connected to the reference robot through pairs whose maps, at
the ground-truth placement, pass the aligner's overlap and net wall-evidence floors
(:func:`reachable_at_truth`). A pair below them cannot be accepted even at the truth, so
this bounds what pairwise alignment can place (a mosaic of several maps can sometimes
do a little better).
"""

from __future__ import annotations

import argparse
import json
import math
import time
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from mrgs.complete.types import Component
    from mrgs.geometry import Pose2

__all__ = ["LOGS", "register", "run_team"]

#: Corrected logs of the shared collection used by default (name -> relative path).
LOGS: dict[str, str] = {
    "intel": "intel/intel-corrected.log",
    "aces": "aces/aces-corrected.log",
    "fr079": "fr079/freiburg-079-corrected.log.gz",
}

USABLE_RANGE = 25.0

#: A robot is placed wrong when its transform is off the truth by more than this (the
#: fusion bench's loose tolerance: metres, degrees).
WRONG_M, WRONG_DEG = 0.5, 3.0


def wrong_in_components(components: Iterable[Component], truth: Callable[[str, str], Pose2]
                        ) -> dict[str, int]:
    """Robots placed wrong inside every component, not only the reference's.

    A robot whose complete map is another component's (its own frame) sees that
    component's joins, so a wrong join anywhere counts. Within a component, the most
    members that agree with one member's frame are taken as right, the rest as wrong.

    Args:
        components: The tree's root components (``members``: robot -> transform).
        truth: ``truth(ra, rb)``: rb's map frame into ra's, the ground truth.
    """
    out: dict[str, int] = {}
    for c in components:
        best = 0
        for ref in c.members:
            to_ref = c.members[ref].inverse()
            ok = 0
            for r, t in c.members.items():
                dt, dr = (to_ref @ t).distance(truth(ref, r))
                ok += dt <= WRONG_M and math.degrees(dr) <= WRONG_DEG
            best = max(best, ok)
        if best < len(c.members):
            out[min(c.members)] = len(c.members) - best
    return out


def register(sub: Any) -> None:
    """Add ``mrgs bench tree``."""
    p: argparse.ArgumentParser = sub.add_parser(
        "tree", help="merge tree on real robot teams split from logs, against ground truth",
        description=__doc__.splitlines()[0] if __doc__ else None,
    )
    p.add_argument("--logs", nargs="+", default=list(LOGS),
                   help=f"log names ({', '.join(LOGS)}) or paths (default: all)")
    p.add_argument("--sizes", nargs="+", type=int, default=[3, 4, 6, 8])
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--resolution", type=float, default=0.1,
                   help="map resolution in metres (default: 0.1)")
    p.add_argument("--json", type=Path, help="write the results as JSON")
    p.set_defaults(func=_run)


def _path(name: str) -> Path:
    from mrgs.datasets import named_log

    return named_log(name, LOGS)


def run_team(log: Path, n: int, seed: int = 0, resolution: float = 0.1) -> dict[str, Any]:
    """Split, map, fuse and score one team (see the module docstring)."""
    from mrgs.complete.tree import MergeTree, fusion_bound
    from mrgs.fusion import align
    from mrgs.io.carmen import read_scans
    from mrgs.mapping import build_map
    from mrgs.mapping.runs import relative_truth, split_runs

    runs = split_runs(read_scans(log), n, frame="random", seed=seed,
                      names=[f"r{i}" for i in range(n)])
    maps = {r.name: build_map(r.scans, resolution=resolution, max_usable_range=USABLE_RANGE,
                              frame_id=f"{r.name}/map") for r in runs}
    tree = MergeTree(align)
    t0 = time.perf_counter()
    first = tree.update_many(maps)
    build_s = time.perf_counter() - t0
    ref = "r0"
    result = tree.complete(ref)
    by_name = {r.name: r for r in runs}
    errors = {}
    for robot, t in result.transforms.items():
        truth = relative_truth(by_name[ref], by_name[robot])
        dt, dr = t.distance(truth)
        errors[robot] = (dt, math.degrees(dr))
    wrong = wrong_in_components(
        tree.components, lambda ra, rb: relative_truth(by_name[ra], by_name[rb]))
    per_update = [tree.update(robot, maps[robot]) for robot in sorted(maps)]
    from mrgs.fusion.track import track

    tracking = MergeTree(align, track_growth=1.25, tracker=track)
    tracking.update_many(maps)
    tracked = [tracking.update(robot, maps[robot]) for robot in sorted(maps)]
    placed = len(result.transforms)
    reach = reachable_at_truth(maps, lambda ra, rb: relative_truth(by_name[ra], by_name[rb]),
                               ref)
    return {
        "log": log.name, "n": n, "placed": placed, "unplaced": list(result.unplaced),
        "reachable": len(reach), "reachable_robots": reach,
        "wrong": sum(wrong.values()), "wrong_by_component": wrong,
        "components": [sorted(c) for c in result.components],
        "max_trans_err_m": max((e[0] for e in errors.values()), default=0.0),
        "max_rot_err_deg": max((e[1] for e in errors.values()), default=0.0),
        "errors": {r: {"m": e[0], "deg": e[1]} for r, e in errors.items()},
        "fusions_first_build": first, "fusions_per_update_max": max(per_update),
        "fusions_per_update_tracking_max": max(tracked),
        "fusion_bound": fusion_bound(n), "build_s": build_s,
        "acceptance": [d.acceptance for d in tree.decisions if d.accepted],
    }


def reachable_at_truth(maps: dict[str, Any], truth: Callable[[str, str], Pose2], ref: str
                       ) -> list[str]:
    """Robots linked to ``ref`` by pairs that pass the overlap and evidence floors at the
    truth (see the module docstring), ``ref`` included, sorted."""
    from mrgs.fusion.types import FusionConfig
    from mrgs.fusion.verify import placement_stats

    cfg = FusionConfig()
    robots = sorted(maps)
    links: dict[str, set[str]] = {r: set() for r in robots}
    for i, ra in enumerate(robots):
        for rb in robots[i + 1:]:
            s = placement_stats(maps[ra], maps[rb], truth(ra, rb))
            cell = max(maps[ra].resolution, maps[rb].resolution)
            if s.overlap >= cfg.min_overlap and (
                    s.matched - s.conflicts) * cell >= cfg.min_evidence:
                links[ra].add(rb)
                links[rb].add(ra)
    seen, todo = {ref}, [ref]
    while todo:
        for q in links[todo.pop()] - seen:
            seen.add(q)
            todo.append(q)
    return sorted(seen)


def _run(args: argparse.Namespace) -> int:
    from rich.console import Console
    from rich.table import Table

    rows = []
    console = Console()
    with console.status("fusing teams") as status:
        for name in args.logs:
            for n in args.sizes:
                status.update(f"{name}: team of {n}")
                rows.append(run_team(_path(name), n, args.seed, args.resolution))
    table = Table(title=f"merge tree on teams split from real logs (seed {args.seed}, "
                        f"{args.resolution} m)")
    for col in ("log", "n", "placed", "reachable", "wrong", "max err m", "max err °",
                "fusions (build)", "max / update", "… tracking", "bound", "build s"):
        table.add_column(col, justify="right")
    for r in rows:
        table.add_row(r["log"].split("-")[0], str(r["n"]), f"{r['placed']}/{r['n']}",
                      str(r["reachable"]), str(r["wrong"]),
                      f"{r['max_trans_err_m']:.3f}", f"{r['max_rot_err_deg']:.2f}",
                      str(r["fusions_first_build"]), str(r["fusions_per_update_max"]),
                      str(r["fusions_per_update_tracking_max"]),
                      str(r["fusion_bound"]), f"{r['build_s']:.1f}")
    console.print(table)
    total = sum(r["n"] for r in rows)
    console.print(f"placed {sum(r['placed'] for r in rows)}/{total}, reachable at the truth "
                  f"{sum(r['reachable'] for r in rows)}/{total}, wrong "
                  f"{sum(r['wrong'] for r in rows)}")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({"teams": rows}, indent=2))
    return 0
