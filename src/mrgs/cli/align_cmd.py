"""``mrgs align A.yaml B.yaml``: the transform of map B's world frame into map A's.

Prints ``x y theta`` (``p_A = R(theta) p_B + (x, y)``, metres and radians) and
whether verification accepted it; ``--json`` prints one JSON object instead.
The exit code is 0 whether or not the alignment was accepted (read ``accepted``).
"""

from __future__ import annotations

import argparse
import json
import math
from typing import Any

from mrgs.cli.choices import FUSION_METHODS as METHODS

__all__ = ["register", "run"]


def run(args: argparse.Namespace) -> int:
    """Align the two maps and print the result."""
    from mrgs.fusion import align
    from mrgs.io.mapfile import load_map

    a, b = load_map(args.map_a), load_map(args.map_b)
    result = align(a, b, args.method)
    if args.json:
        print(json.dumps(result.as_dict()))
        return 0
    t = result.transform
    verdict = "accepted" if result.accepted else f"rejected: {result.reason}"
    print(f"x={t.x:.4f} m  y={t.y:.4f} m  theta={t.theta:.5f} rad "
          f"({math.degrees(t.theta):.2f} deg)  {verdict}")
    print(f"acceptance={result.acceptance:.3f}  overlap={result.overlap:.3f}  "
          f"margin={result.margin:.3f}  method={result.method}  "
          f"candidates={result.candidates}")
    return 0


def register(sub: Any) -> None:
    """Add ``mrgs align``."""
    p: argparse.ArgumentParser = sub.add_parser(
        "align", help="align map B to map A (transform of B's frame into A's)",
        description=__doc__.split("\n\n")[0] if __doc__ else None)
    p.add_argument("map_a", metavar="A.yaml", help="reference map (map_server YAML)")
    p.add_argument("map_b", metavar="B.yaml", help="map to place on A")
    p.add_argument("--method", default="auto", choices=["auto", *METHODS],
                   help="alignment method (default auto: pool every method)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run)
