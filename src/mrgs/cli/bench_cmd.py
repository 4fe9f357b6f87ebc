"""``mrgs bench ...``: the project's benchmarks, one module each under :mod:`mrgs.bench`.

Each benchmark module defines ``register(subparsers)`` like a command module.
Every benchmark prints a table and can write JSON (``--json PATH``).
"""

from __future__ import annotations

import argparse
import importlib
from typing import Any

__all__ = ["BENCHES", "register"]

#: Benchmark modules under ``mrgs.bench``.
BENCHES: tuple[str, ...] = ("mapper", "fusion", "stream", "transport", "compression", "posegraph",
                             "faults", "tree", "arena")


def register(sub: Any) -> None:
    """Add ``mrgs bench`` and its benchmarks to the top-level subparsers."""
    parser: argparse.ArgumentParser = sub.add_parser(
        "bench", help="run a benchmark (prints a table, writes JSON)",
        description="Benchmarks that measure every comparison side by side in one run.",
    )
    benches = parser.add_subparsers(dest="bench", metavar="BENCH")
    benches.required = True
    for name in BENCHES:
        importlib.import_module(f"mrgs.bench.{name}").register(benches)
