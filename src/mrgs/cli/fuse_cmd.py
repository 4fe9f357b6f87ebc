"""``mrgs fuse A.yaml B.yaml -o OUT.yaml``: align two maps and write the merged map.

The merged map is in A's world frame. A rejected alignment is an error (exit 1,
with the reason) unless ``--force``; ``--transform X,Y,THETA`` skips alignment
and merges with the given transform of B's frame into A's.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING, Any

from mrgs.cli.args import output_file
from mrgs.cli.choices import FUSION_METHODS as METHODS
from mrgs.errors import ConfigError, FusionError, GeometryError

if TYPE_CHECKING:
    from mrgs.geometry import Pose2

__all__ = ["parse_transform", "register", "run"]


def parse_transform(text: str) -> Pose2:
    """Parse ``X,Y,THETA`` (metres, radians).

    Raises:
        ConfigError: Not three finite numbers.
    """
    from mrgs.geometry import Pose2

    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        values = []
    if len(values) != 3:
        raise ConfigError(f"--transform expects X,Y,THETA, got {text!r}")
    try:
        return Pose2.checked(values[0], values[1], values[2], what="--transform")
    except GeometryError as exc:
        raise ConfigError(str(exc)) from None


def run(args: argparse.Namespace) -> int:
    """Align (unless ``--transform``), merge and save."""
    from mrgs.fusion import align, merge
    from mrgs.io.mapfile import load_map, save_map

    output_file(args.output, "-o")
    a, b = load_map(args.map_a), load_map(args.map_b)
    if args.transform is not None:
        transform = parse_transform(args.transform)
    else:
        result = align(a, b, args.method)
        if not result.accepted and not args.force:
            raise FusionError(f"alignment rejected ({result.reason}); use --force to merge "
                              "anyway or --transform to give the transform")
        transform = result.transform
    merged = merge(a, b, transform)
    out = save_map(merged.grid, Path(args.output), mode=args.mode)
    t = merged.transform_b
    print(f"wrote {out} ({merged.grid.width}x{merged.grid.height} cells); "
          f"B -> merged: x={t.x:.4f} y={t.y:.4f} theta={t.theta:.5f}")
    return 0


def register(sub: Any) -> None:
    """Add ``mrgs fuse``."""
    p: argparse.ArgumentParser = sub.add_parser(
        "fuse", help="align two maps and write the merged map",
        description=__doc__.split("\n\n")[0] if __doc__ else None)
    p.add_argument("map_a", metavar="A.yaml", help="reference map (its frame is kept)")
    p.add_argument("map_b", metavar="B.yaml", help="map merged into A")
    p.add_argument("-o", "--output", required=True, metavar="OUT.yaml",
                   help="merged map_server YAML (the image is written beside it)")
    p.add_argument("--method", default="auto", choices=["auto", *METHODS],
                   help="alignment method (default auto)")
    p.add_argument("--transform", metavar="X,Y,THETA",
                   help="merge with this transform of B's frame into A's, skip alignment")
    p.add_argument("--force", action="store_true", help="merge even if alignment is rejected")
    p.add_argument("--mode", default="trinary", choices=("trinary", "scale", "raw"),
                   help="map_server image mode of the output (default trinary)")
    p.set_defaults(func=run)
