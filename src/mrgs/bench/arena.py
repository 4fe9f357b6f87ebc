"""``mrgs bench arena``: the seed's MRL arena experiment (§5.2.1, Figs. 5.5–5.7).

Two robots' runs in the MRL arena, each mapped with GMapping, Karto and Hector (the
mapped bags ``arena__arena_<slam>__{1,2}.bag``). For each SLAM the pair goes through the
team pipeline as the robots would run it: every map the bag's SLAM published passes the
robot's map dam, the two streams are interleaved by time since each run's start, and
the merge tree is updated map by map with the robot node's settings (tracking, the
lenient keeper), then refreshed once as the fusion thread does when the stream goes
quiet. Reported per SLAM:

* ``placed``: whether the tree placed robot 2 in robot 1's frame, and the transform;
* ``layout_agreement``: F1 agreement of the complete map with the arena's ground-truth
  layout after a registration independent of the fusion (:mod:`mrgs.bench.layout`), with
  its precision and recall, and ``outline_recall`` (the arena's outer wall alone: the
  Stage model's interior obstacles are not those of the day the bags were recorded);
* ``layout_transform_error``: the tree's robot 2 -> robot 1 transform against the one the
  layout implies (each robot's own map registered to the layout), also for an unplaced
  robot (what the fusion should have found);
* ``footprint_cleared``: the cells the footprint filter (:mod:`mrgs.complete.footprint`) cleared
  from the complete map, per robot, with each robot's ``/tf`` trajectory, and
  ``runs_overlap_s``: how long both runs were recording at once. The arena runs were
  recorded one after the other (the seed gathered "two sets of data", §5.1), so neither
  robot can show in the other's map; the filter is therefore also run on a pair that was
  recorded at the same time (``simultaneous``: J. Martins's robots 0 and 1).

With ``--out DIR`` it writes, per SLAM, the seed's figure layout (``arena_<slam>.png``:
(a), (b) the local maps, (c) the complete map, (d) the complete map on the layout) and the
complete map itself (``arena_<slam>_complete.yaml`` + ``.pgm`` + ``.png``).
"""

from __future__ import annotations

import argparse
import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import fields
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from mrgs.complete.footprint import DEFAULT_RADIUS, FootprintResult, Teammate, clear_footprints
from mrgs.complete.tree import CompleteMap, MergeTree
from mrgs.errors import ConfigError
from mrgs.geometry import FloatArray, Pose2
from mrgs.grid import OccupancyGrid

__all__ = ["LAYOUT", "SLAMS", "RobotLog", "load_robot", "register", "run_slam", "run_team"]

SLAMS: tuple[str, ...] = ("gmapping", "karto", "hector")
#: The mapped bags of one SLAM, relative to the shared data folder.
BAGS = "mrgs_multirobot/mapped_bags/arena__arena_{slam}__{robot}.bag"
#: The arena's 0.01 m Stage model as a map_server map.
LAYOUT = "mrgs_multirobot/arena_groundtruth/mrl_arena.yaml"
ROBOTS: tuple[str, ...] = ("r1", "r2")
#: A pair of runs recorded at the same time (the arena's were recorded one after the
#: other, so its robots never met): J. Martins's robots 0 and 1, already mapped.
SIMULTANEOUS: dict[str, tuple[str, str]] = {
    "jm_robots_0_1": ("mrgs_multirobot/mapped_bags/prelim_jm_bags__jm_robot_0_crop.bag",
                      "mrgs_multirobot/mapped_bags/prelim_jm_bags__jm_robot_1_crop.bag"),
}
#: Trajectory samples per second taken from ``/tf``.
TRAJECTORY_RATE = 10.0


class RobotLog(NamedTuple):
    """One robot's run: the maps its dam let through and its trajectory.

    Attributes:
        maps: ``(seconds since the run's first map, cropped map)`` in order.
        trajectory: ``(N, 3)`` poses of ``base_link`` in the robot's map frame.
        received: Maps the SLAM published.
        span: First and last ``/tf`` stamp of the run (bag clock), if any.
    """

    maps: list[tuple[float, OccupancyGrid]]
    trajectory: FloatArray
    received: int
    span: tuple[float, float] | None


def load_robot(bag: Path) -> RobotLog:
    """A bag's maps through the robot's map dam, and its ``map -> base_link`` trajectory."""
    from mrgs.dam import MapDam
    from mrgs.io.bag import read_maps, read_tf

    stamped = read_maps(bag)
    if not stamped:
        raise ConfigError(f"{bag}: no /map message")
    dam = MapDam()
    t0 = stamped[0].stamp
    out = [dam.offer(m.grid, m.pose, m.stamp) for m in stamped]
    out.append(dam.flush())
    maps = [(p.stamp - t0, p.grid) for p in out if p is not None]
    tf = read_tf(bag)
    span = tf.time_range("odom", "base_link") or tf.time_range("map", "odom")
    traj = np.zeros((0, 3))
    if span is not None:
        stamps = np.arange(span[0], span[1], 1.0 / TRAJECTORY_RATE)
        poses = tf.lookup_many("map", "base_link", stamps)
        traj = poses[np.isfinite(poses).all(axis=1)]
    return RobotLog(maps, traj, len(stamped), span)


def _node_tree() -> MergeTree:
    """A merge tree set up as :class:`mrgs.node.robot.RobotNode` sets up its own."""
    from mrgs.fusion import FusionConfig, align
    from mrgs.fusion.track import track
    from mrgs.node.robot import NodeConfig

    defaults: dict[str, Any] = {f.name: f.default for f in fields(NodeConfig)}
    lenient = FusionConfig(min_acceptance=float(defaults["keep_acceptance"]))
    return MergeTree(lambda a, b: align(a, b, method=str(defaults["method"])),
                     track_growth=float(defaults["track_growth"]), tracker=track,
                     keeper=lambda a, b, t: track(a, b, t, lenient))


def run_team(logs: Mapping[str, RobotLog], reference: str) -> tuple[MergeTree, CompleteMap]:
    """Feed the robots' maps to one merge tree in time order, refresh, take the complete map."""
    tree = _node_tree()
    events = sorted((t, robot, i) for robot, log in logs.items()
                    for i, (t, _) in enumerate(log.maps))
    for _, robot, i in events:
        tree.update(robot, logs[robot].maps[i][1])
    tree.refresh()
    return tree, tree.complete(reference)


def _footprints(tree: MergeTree, complete: CompleteMap, logs: Mapping[str, RobotLog],
                radius: float) -> FootprintResult:
    mates: dict[str, Teammate] = {}
    for robot, t in complete.transforms.items():
        own = tree.grid(robot)
        traj = logs[robot].trajectory
        if own is None or len(traj) == 0:
            continue
        mates[robot] = Teammate(t.apply(traj[:, :2]), own, t)
    return clear_footprints(complete.grid, mates, radius)


def _overlap(logs: Mapping[str, RobotLog]) -> float:
    """Seconds during which every run was recording (0: the robots never met)."""
    spans = [log.span for log in logs.values()]
    if any(sp is None for sp in spans):
        return 0.0
    lo = max(sp[0] for sp in spans if sp is not None)
    hi = min(sp[1] for sp in spans if sp is not None)
    return max(0.0, hi - lo)


def team_footprints(logs: Mapping[str, RobotLog], radius: float = DEFAULT_RADIUS
                    ) -> tuple[dict[str, Any], CompleteMap, FootprintResult]:
    """The team pipeline and the footprint filter on any pair: placement and counts."""
    ref, other = sorted(logs)[:2]
    tree, complete = run_team(logs, ref)
    fp = _footprints(tree, complete, logs, radius)
    rec = {"placed": other in complete.transforms,
           **_pose_json(complete.transforms.get(other)),
           "runs_overlap_s": _overlap(logs), "footprint_cleared": fp.cleared,
           "footprint_cleared_total": fp.total, "footprint_protected": fp.protected,
           "footprint_radius": radius, "fusions": tree.fusions_total,
           "decisions": [{"accepted": d.accepted, "acceptance": d.acceptance,
                          "overlap": d.overlap, "reason": d.reason, "source": d.source}
                         for d in tree.decisions[-4:]]}
    return rec, complete, fp


def _pose_json(t: Pose2 | None) -> dict[str, float | None]:
    if t is None:
        return {"x": None, "y": None, "theta": None}
    return {"x": t.x, "y": t.y, "theta": t.theta}


def _error(a: Pose2, b: Pose2) -> dict[str, float]:
    d = a.inverse() @ b
    return {"m": math.hypot(d.x, d.y), "deg": abs(math.degrees(d.theta))}


def run_slam(logs: Mapping[str, RobotLog], layout: OccupancyGrid, radius: float = DEFAULT_RADIUS,
             tolerance: float = 0.10) -> tuple[dict[str, Any], dict[str, OccupancyGrid]]:
    """One SLAM's pair through the team pipeline, scored against the layout.

    Returns:
        The JSON record (see the module docstring) and the grids for the figures
        (each robot's last map, ``complete``, ``filtered``, ``_fit``: the filtered map in
        the layout's frame).
    """
    from mrgs.bench.layout import fit_layout, outline_recall

    ref, other = sorted(logs)[:2]
    team, complete, fp = team_footprints(logs, radius)
    fit = fit_layout(fp.grid.crop(), layout, tolerance)
    own = {r: fit_layout(logs[r].maps[-1][1], layout, tolerance) for r in (ref, other)}
    implied = own[ref].transform.inverse() @ own[other].transform
    placed = complete.transforms.get(other)
    rec: dict[str, Any] = {
        **team,
        "layout_agreement": fit.agreement, "layout_precision": fit.precision,
        "layout_recall": fit.recall,
        "outline_recall": outline_recall(fp.grid.crop(), fit.transform, layout, tolerance),
        "layout_agreement_unfiltered": fit_layout(complete.grid.crop(), layout,
                                                  tolerance).agreement,
        "layout_transform": _pose_json(implied),
        "layout_transform_error": _error(implied, placed) if placed is not None else None,
        "own_map_agreement": {r: f.agreement for r, f in own.items()},
        "maps": {r: {"received": logs[r].received, "published": len(logs[r].maps)}
                 for r in (ref, other)},
        "tolerance": tolerance,
    }
    grids = {ref: logs[ref].maps[-1][1], other: logs[other].maps[-1][1],
             "complete": complete.grid, "filtered": fp.grid}
    return rec, {**grids, "_fit": _fit_grid(fit.transform, fp.grid)}


def _fit_grid(transform: Pose2, grid: OccupancyGrid) -> OccupancyGrid:
    """``grid`` with its origin moved into the layout's frame (for the overlay panel)."""
    return grid.with_data(grid.data, transform @ grid.origin)


def figure(slam: str, grids: Mapping[str, OccupancyGrid], layout: OccupancyGrid,
           rec: Mapping[str, Any], path: Path) -> None:
    """The seed's Figs. 5.5–5.7 layout, plus the complete map on the ground-truth layout."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from mrgs.bench.layout import wall_points
    from mrgs.io.render import render_rgb

    robots = [k for k in grids if not k.startswith("_") and k not in ("complete", "filtered")]
    fig, axes = plt.subplots(1, 4, figsize=(18, 5))
    panels = [(grids[r].crop(), f"({'ab'[i]}) {r}'s local map") for i, r in enumerate(robots)]
    state = "placed" if rec["placed"] else "robot 2 NOT placed"
    panels.append((grids["filtered"].crop(), f"(c) complete map, {state}; "
                   f"{rec['footprint_cleared_total']} footprint cells cleared"))
    for ax, (g, title) in zip(axes, panels, strict=False):
        ax.imshow(render_rgb(g), interpolation="nearest")
        ax.set_title(title, fontsize=9)
        ax.axis("off")
    lay = wall_points(layout)
    ours = wall_points(grids["_fit"])
    axes[3].plot(lay[:, 0], lay[:, 1], ",", color="black")
    axes[3].plot(ours[:, 0], ours[:, 1], ".", color="crimson", markersize=2)
    axes[3].set_aspect("equal")
    axes[3].set_title(f"(d) on the layout: agreement {rec['layout_agreement']:.3f} "
                      f"(P {rec['layout_precision']:.2f}, R {rec['layout_recall']:.2f})",
                      fontsize=9)
    fig.suptitle(f"MRL arena, {slam}")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _paths(args: argparse.Namespace, slams: Sequence[str]
           ) -> tuple[dict[str, list[Path]], Path, Path]:
    from mrgs.datasets import shared_data_dir

    root = Path(args.data) if args.data else shared_data_dir()
    if root is None:
        raise ConfigError("shared data folder not found: set MRGS_DATA or pass --data DIR")
    if not root.is_dir():
        raise ConfigError(f"--data {root}: no such folder")
    bags = {s: [root / BAGS.format(slam=s, robot=i) for i in (1, 2)] for s in slams}
    layout = Path(args.layout) if args.layout else root / LAYOUT
    for p in [*(b for pair in bags.values() for b in pair), layout]:
        if not p.exists():
            raise ConfigError(f"{p}: missing (the arena bags and layout are in the shared "
                              "data folder's mrgs_multirobot/)")
    return bags, layout, root


def _table(results: Mapping[str, Mapping[str, Any]]) -> Any:
    from rich.table import Table

    t = Table(title="MRL arena (seed §5.2.1): robot 2 into robot 1's frame, complete map "
              "against the ground-truth layout")
    for col in ("SLAM", "placed", "x", "y", "θ°", "err m / °", "agreement", "P / R",
                "outline R", "unfiltered", "cleared"):
        t.add_column(col, justify="left" if col == "SLAM" else "right")
    for slam, r in results.items():
        err = r["layout_transform_error"]
        t.add_row(slam, "yes" if r["placed"] else "no",
                  *(f"{r[k]:.3f}" if r[k] is not None else "-" for k in ("x", "y")),
                  f"{math.degrees(r['theta']):.1f}" if r["theta"] is not None else "-",
                  f"{err['m']:.3f} / {err['deg']:.2f}" if err else "-",
                  f"{r['layout_agreement']:.3f}",
                  f"{r['layout_precision']:.2f} / {r['layout_recall']:.2f}",
                  f"{r['outline_recall']:.3f}", f"{r['layout_agreement_unfiltered']:.3f}",
                  str(r["footprint_cleared_total"]))
    return t


def run(args: argparse.Namespace) -> int:
    """Entry point of ``mrgs bench arena``."""
    from rich.console import Console

    from mrgs.io.mapfile import load_map, save_map
    from mrgs.io.render import save_png

    unknown = [s for s in args.slams if s not in SLAMS]
    if unknown:
        raise ConfigError(f"unknown SLAM(s) {', '.join(unknown)}; known: {', '.join(SLAMS)}")
    bags, layout_path, root = _paths(args, args.slams)
    layout = load_map(layout_path)
    out = Path(args.out) if args.out else None
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
    results: dict[str, dict[str, Any]] = {}
    for slam, pair in bags.items():
        logs = {name: load_robot(bag) for name, bag in zip(ROBOTS, pair, strict=True)}
        rec, grids = run_slam(logs, layout, args.radius, args.tolerance)
        results[slam] = rec
        if out is not None:
            figure(slam, grids, layout, rec, out / f"arena_{slam}.png")
            save_map(grids["filtered"], out / f"arena_{slam}_complete.yaml")
            save_png(grids["filtered"], out / f"arena_{slam}_complete.png")
    console = Console(width=max(120, Console().width))
    console.print(_table(results))
    together = {} if args.no_simultaneous else _simultaneous(root, args.radius, out)
    for name, rec in together.items():
        console.print(f"{name} (runs overlap {rec['runs_overlap_s']:.0f} s): "
                      f"{'placed' if rec['placed'] else 'NOT placed'}; footprint cells "
                      f"cleared {rec['footprint_cleared']}, kept by own walls "
                      f"{rec['footprint_protected']}")
    if args.json:
        Path(args.json).write_text(json.dumps(
            {"layout": str(layout_path), "slams": results, "simultaneous": together},
            indent=2))
    return 0


def _simultaneous(root: Path, radius: float, out: Path | None) -> dict[str, dict[str, Any]]:
    """The footprint filter on :data:`SIMULTANEOUS` pairs (skipped when absent)."""
    from mrgs.io.render import save_png

    found: dict[str, dict[str, Any]] = {}
    for name, rel in SIMULTANEOUS.items():
        paths = [root / r for r in rel]
        if not all(p.exists() for p in paths):
            continue
        logs = {f"r{i}": load_robot(p) for i, p in enumerate(paths)}
        rec, complete, fp = team_footprints(logs, radius)
        found[name] = rec
        if out is not None:
            save_png(complete.grid, out / f"{name}_complete_unfiltered.png")
            save_png(fp.grid, out / f"{name}_complete.png")
    return found


def register(sub: Any) -> None:
    """Add ``mrgs bench arena``."""
    p: argparse.ArgumentParser = sub.add_parser(
        "arena", help="the seed's MRL arena experiment: 3 SLAMs, 2 robots, ground-truth layout",
        description=__doc__.split("\n\n")[0] if __doc__ else None)
    p.add_argument("--data", metavar="DIR", help="shared data folder (default: MRGS_DATA)")
    p.add_argument("--layout", metavar="YAML", help=f"ground-truth layout (default: <data>/"
                   f"{LAYOUT})")
    p.add_argument("--slams", nargs="+", default=list(SLAMS), metavar="SLAM",
                   help=f"SLAMs to run (default: {' '.join(SLAMS)})")
    p.add_argument("--radius", type=float, default=DEFAULT_RADIUS,
                   help=f"footprint radius in metres (default: {DEFAULT_RADIUS})")
    p.add_argument("--tolerance", type=float, default=0.10,
                   help="wall distance counted as agreeing with the layout, m (default: 0.10)")
    p.add_argument("--no-simultaneous", action="store_true",
                   help="skip the footprint filter on a pair recorded at the same time")
    p.add_argument("--out", metavar="DIR", help="write the figures and complete maps here")
    p.add_argument("--json", metavar="PATH", help="write the results as JSON")
    p.set_defaults(func=run)
