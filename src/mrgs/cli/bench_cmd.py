"""``mrgs bench ...``: the project's benchmarks, one module each under :mod:`mrgs.bench`.

Each benchmark module defines ``register(subparsers)`` like a command module. Building
the parser imports only the module of the benchmark named on the command line; the
others are listed from :data:`BENCHES` (their one-line help), so ``mrgs --help`` and
``mrgs bench --help`` pay for none of them. Every benchmark prints a table and can
write JSON (``--json PATH``).
"""

from __future__ import annotations

import argparse
import importlib
from collections.abc import Sequence
from typing import Any

__all__ = ["BENCHES", "invoked_bench", "register"]

#: Benchmark modules under ``mrgs.bench`` and the help line ``mrgs bench --help`` shows
#: (each module's own ``register`` gives the same line; a test keeps them equal).
BENCHES: dict[str, str] = {
    "mapper": "parser and known-pose mapper speed on corrected CARMEN logs",
    "fusion": "map alignment on real partial maps with ground truth",
    "stream": "map-stream bytes: seed scheme vs mrgs (Table 5.1)",
    "transport": "DROP vs BLOCK vs pacing vs tiles on a slow netns link (root)",
    "compression": "grid codecs: the seed's Table 3.1, appendix Tables 1-2, Figs. 3.4/3.5",
    "posegraph": "pose-graph optimisation of raw logs with ground-truth relations",
    "faults": "robot processes in network namespaces under loss, rate limits, "
              "partitions, a chain, kill -9, strangers and garbage (root)",
    "tree": "merge tree on real robot teams split from logs, against ground truth",
    "arena": "the seed's MRL arena experiment: 3 SLAMs, 2 robots, ground-truth layout",
    "startup": "wall time of mrgs --help and mrgs align --help (the CLI's import cost)",
    "align": "mrgs align time in process and through the CLI, side by side",
    "scale": "8 to 64 robot nodes in one process over the in-memory hub: cost per map "
             "update against n",
}


def invoked_bench(argv: Sequence[str]) -> str | None:
    """The benchmark ``argv`` (``mrgs``'s arguments) runs, if it runs one."""
    args = list(argv)
    if "bench" not in args:
        return None
    rest = [a for a in args[args.index("bench") + 1:] if not a.startswith("-")]
    return rest[0] if rest and rest[0] in BENCHES else None


def register(sub: Any, argv: Sequence[str] = ()) -> None:
    """Add ``mrgs bench``; only the benchmark named in ``argv`` gets its full parser."""
    parser: argparse.ArgumentParser = sub.add_parser(
        "bench", help="run a benchmark (prints a table, writes JSON)",
        description="Benchmarks that measure every comparison side by side in one run.",
    )
    benches = parser.add_subparsers(dest="bench", metavar="BENCH")
    benches.required = True
    wanted = invoked_bench(argv)
    for name, line in BENCHES.items():
        if name == wanted:
            importlib.import_module(f"mrgs.bench.{name}").register(benches)
        else:
            benches.add_parser(name, help=line)
