"""``mrgs convert BAG --out DIR``: write a bag's maps as map_server YAML + PGM files."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from mrgs.cli.args import output_dir

__all__ = ["register", "run"]


def register(sub: Any) -> None:
    """Add ``mrgs convert`` to the top-level subparsers."""
    p: argparse.ArgumentParser = sub.add_parser(
        "convert", help="write the maps of a ROS 1/ROS 2 bag as YAML + PGM files",
        description="Read every nav_msgs/OccupancyGrid on a topic of a ROS 1 .bag or ROS 2 "
                    "bag (.db3/.mcap) and write each as <bagstem>_<index>.yaml + .pgm, with "
                    "the robot pose (map -> base_link from /tf) in the table.",
    )
    p.add_argument("bag", type=Path, help="ROS 1 .bag file, or ROS 2 bag folder / .db3 / .mcap")
    p.add_argument("--topic", default="/map", help="map topic (default: /map)")
    p.add_argument("--out", type=Path, required=True, help="output folder")
    p.add_argument("--last", action="store_true", help="only the last map")
    p.add_argument("--robot-frame", default="base_link",
                   help="frame whose pose is reported (default: base_link)")
    p.add_argument("--mode", default="trinary", choices=("trinary", "scale", "raw"),
                   help="map_server mode of the written files (default: trinary)")
    p.add_argument("--png", action="store_true",
                   help="also render each map as <bagstem>_<index>.png with the robot drawn")
    p.set_defaults(func=run)


def _pose_text(pose: Any) -> str:
    if pose is None:
        return "unknown"
    return f"({pose.x:.3f}, {pose.y:.3f}, {pose.theta:.3f})"


def run(args: argparse.Namespace) -> int:
    """Run ``mrgs convert``."""
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn
    from rich.table import Table

    from mrgs.io.bag import StampedMap, count_messages, iter_maps, last_map
    from mrgs.io.mapfile import save_map
    from mrgs.io.render import save_png

    console = Console()
    if not console.is_terminal:
        console = Console(width=200)
    output_dir(args.out, "--out")
    stem = args.bag.stem if args.bag.is_file() else args.bag.name
    table = Table(title=f"{args.bag.name}: {args.topic}")
    for name in ("index", "stamp (s)", "size (cells)", "resolution (m)", "origin (x, y, yaw)",
                 f"robot pose map→{args.robot_frame}", "file"):
        table.add_column(name, justify="right" if name in ("index", "resolution (m)") else "left")

    def write(index: int, sm: StampedMap) -> None:
        yaml_path = save_map(sm.grid, args.out / f"{stem}_{index}.yaml", mode=args.mode)
        if args.png:
            robots = [(sm.pose, args.robot_frame)] if sm.pose is not None else []
            save_png(sm.grid, args.out / f"{stem}_{index}.png", robots)
        o = sm.grid.origin
        table.add_row(str(index), f"{sm.stamp:.3f}", f"{sm.grid.width}x{sm.grid.height}",
                      f"{sm.grid.resolution:g}", f"({o.x:.3f}, {o.y:.3f}, {o.theta:.3f})",
                      _pose_text(sm.pose), yaml_path.name)

    if args.last:
        total = count_messages(args.bag, args.topic)
        write(max(total - 1, 0), last_map(args.bag, args.topic, robot_frame=args.robot_frame))
    else:
        total = count_messages(args.bag, args.topic)
        columns = (TextColumn("converting"), BarColumn(), MofNCompleteColumn())
        with Progress(*columns, console=console, transient=True) as progress:
            task = progress.add_task("maps", total=total)
            maps = iter_maps(args.bag, args.topic, robot_frame=args.robot_frame)
            for index, sm in enumerate(maps):
                write(index, sm)
                progress.advance(task)
    console.print(table)
    return 0
