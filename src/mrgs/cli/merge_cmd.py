"""``mrgs merge MAP.yaml... --out DIR [--json PATH]``: the complete map from map files."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from mrgs.cli.args import output_dir, output_file
from mrgs.errors import ConfigError

__all__ = ["register", "run"]


def register(sub: Any) -> None:
    """Add ``mrgs merge``."""
    p: argparse.ArgumentParser = sub.add_parser(
        "merge",
        help="build the complete map from several map files (merge tree)",
        description=(
            "Align and merge any number of map_server maps with the incremental merge tree. "
            "Writes <out>/complete.yaml + .pgm + .png. Each transform in the JSON maps that "
            "input's world frame into the complete map's frame: "
            "p_complete = R(theta) p_input + (x, y)."
        ),
    )
    p.add_argument("maps", nargs="+", type=Path, help="map_server YAML files")
    p.add_argument("--out", type=Path, required=True, help="output folder")
    p.add_argument("--json", type=Path, help="write transforms and fusion count as JSON")
    p.add_argument("--reference", help="input file name whose frame is the complete map's "
                   "frame (default: the first input)")
    p.add_argument("--method", default="auto", help="alignment method (default: auto)")
    p.add_argument("--name", default="complete", help="output file stem (default: complete)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run ``mrgs merge``."""
    from mrgs.complete.tree import MergeTree
    from mrgs.fusion import align
    from mrgs.io.mapfile import load_map, save_map
    from mrgs.io.render import save_png

    names = [p.name for p in args.maps]
    if len(set(names)) != len(names):
        names = [str(p) for p in args.maps]
    if len(set(names)) != len(names):
        raise ConfigError("the same map file is given twice")
    reference = args.reference or names[0]
    if reference not in names:
        raise ConfigError(f"--reference {reference!r} is not one of the inputs: {names}")
    output_dir(args.out, "--out")
    output_file(args.json, "--json")
    tree = MergeTree(lambda a, b: align(a, b, method=args.method))
    maps = {name: load_map(path) for name, path in zip(names, args.maps, strict=True)}
    fusions = tree.update_many(maps)
    result = tree.complete(reference)
    yaml_path = save_map(result.grid, args.out / f"{args.name}.yaml")
    save_png(result.grid, args.out / f"{args.name}.png")
    doc: dict[str, Any] = {
        "reference": reference,
        "transforms": {
            name: (
                {"x": t.x, "y": t.y, "theta": t.theta, "placed": True}
                if (t := result.transforms.get(name)) is not None
                else {"x": None, "y": None, "theta": None, "placed": False}
            )
            for name in names
        },
        "fusions": fusions,
        "decisions": [
            {"left": list(d.left), "right": list(d.right), "accepted": d.accepted,
             "acceptance": d.acceptance, "overlap": d.overlap, "reason": d.reason,
             "source": d.source}
            for d in tree.decisions
        ],
    }
    if args.json:
        args.json.write_text(json.dumps(doc, indent=2))
    print(f"complete map: {yaml_path} ({result.grid.width}x{result.grid.height} cells), "
          f"reference {reference}, {fusions} fusions")
    for name in names:
        t = result.transforms.get(name)
        where = "unplaced" if t is None else f"x={t.x:+.3f} y={t.y:+.3f} theta={t.theta:+.4f}"
        print(f"  {name}: {where}")
    for d in tree.decisions:
        verdict = "accepted" if d.accepted else f"rejected ({d.reason})"
        print(f"  fusion {'+'.join(d.left)} <- {'+'.join(d.right)}: acceptance "
              f"{d.acceptance:.3f}, overlap {d.overlap:.3f}, {verdict} [{d.source}]")
    return 0
