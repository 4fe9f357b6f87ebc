"""``mrgs show MAP.yaml -o map.png``: render a map_server map as a PNG for a person to look at."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING, Any

from mrgs.cli.args import number, output_file
from mrgs.errors import ConfigError, GeometryError

if TYPE_CHECKING:
    from mrgs.geometry import Pose2

__all__ = ["parse_robot", "register", "run"]


def parse_robot(text: str) -> tuple[Pose2, str]:
    """Parse ``X,Y,THETA[:LABEL]`` (metres, radians) into a robot marker.

    Raises:
        ConfigError: Not three finite numbers.
    """
    from mrgs.geometry import Pose2

    pose_text, _, label = text.partition(":")
    parts = pose_text.split(",")
    try:
        values = [float(v) for v in parts]
    except ValueError:
        values = []
    if len(values) != 3:
        raise ConfigError(f"--robot expects X,Y,THETA[:LABEL], got {text!r}")
    try:
        pose = Pose2.checked(values[0], values[1], values[2], "--robot pose")
    except GeometryError as exc:
        raise ConfigError(str(exc)) from None
    return pose, label


def register(sub: Any) -> None:
    """Add ``mrgs show`` to the top-level subparsers."""
    p: argparse.ArgumentParser = sub.add_parser(
        "show", help="render a map (YAML + PGM/PNG) as a PNG picture",
        description="Render a map_server map: free white, occupied black, unknown grey, "
                    "+y up. Robots can be drawn with --robot.",
    )
    p.add_argument("map", type=Path, help="map_server YAML file")
    p.add_argument("-o", "--output", type=Path, required=True, help="PNG file to write")
    p.add_argument("--scale", type=number(int, 1), default=1, help="pixels per cell (default: 1)")
    p.add_argument("--crop", action="store_true", help="crop to the known cells first")
    p.add_argument("--robot", action="append", default=[], metavar="X,Y,THETA[:LABEL]",
                   help="draw a robot at this world pose (repeatable)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run ``mrgs show``."""
    from mrgs.io.mapfile import load_map
    from mrgs.io.render import save_png

    robots = [parse_robot(r) for r in args.robot]
    output_file(args.output, "-o")
    grid = load_map(args.map)
    if args.crop:
        grid = grid.crop()
    save_png(grid, args.output, robots, args.scale)
    print(f"{args.output}: {grid.width}x{grid.height} cells at {grid.resolution:g} m, "
          f"scale {args.scale}")
    return 0
