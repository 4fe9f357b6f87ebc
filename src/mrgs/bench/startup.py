"""``mrgs bench startup``: what a command costs before it does anything.

Runs, side by side in one run, each a fresh interpreter ``--runs`` times: the bare
interpreter, ``mrgs --help``, ``mrgs align --help``, ``mrgs bench --help``, and the
imports the parser used to pay for (every benchmark module and the fusion stack).
Prints the median, minimum and maximum wall time and each as a ratio to the bare
interpreter. On a loaded machine the absolute times are inflated; the ratios less so.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from mrgs.errors import ConfigError

__all__ = ["CASES", "measure", "register", "run"]

#: Benchmark modules the parser imported before it built ``mrgs bench`` lazily.
_EAGER = ("mapper", "fusion", "stream", "transport", "compression", "posegraph", "faults",
          "tree")

#: Case name -> interpreter arguments.
CASES: dict[str, list[str]] = {
    "python (no mrgs)": ["-c", "pass"],
    "mrgs --help": ["-m", "mrgs", "--help"],
    "mrgs align --help": ["-m", "mrgs", "align", "--help"],
    "mrgs bench --help": ["-m", "mrgs", "bench", "--help"],
    "eager parser imports": ["-c", "import mrgs.cli.main, mrgs.fusion; "
                             + "; ".join(f"import mrgs.bench.{b}" for b in _EAGER)],
}


def measure(argv: list[str], runs: int) -> dict[str, float]:
    """Wall times of ``python argv`` over ``runs`` fresh processes (s).

    Raises:
        ConfigError: The command fails.
    """
    times: list[float] = []
    for _ in range(runs):
        t0 = time.perf_counter()
        proc = subprocess.run([sys.executable, *argv], capture_output=True, check=False)
        times.append(time.perf_counter() - t0)
        if proc.returncode != 0:
            raise ConfigError(f"{' '.join(argv)} failed: {proc.stderr.decode()[-300:]}")
    return {"median_s": statistics.median(times), "min_s": min(times), "max_s": max(times)}


def register(sub: Any) -> None:
    """Add ``mrgs bench startup``."""
    p: argparse.ArgumentParser = sub.add_parser(
        "startup", help="wall time of mrgs --help and mrgs align --help (the CLI's import cost)",
        description=__doc__.split("\n\n")[0] if __doc__ else None)
    p.add_argument("--runs", type=int, default=9, help="processes per case; median kept (9)")
    p.add_argument("--json", type=Path, help="write the results as JSON here")
    p.set_defaults(func=run)


#: Table columns: header and how a result row prints in it.
_COLUMNS: tuple[tuple[str, str], ...] = (
    ("case", "{case}"), ("median s", "{median_s:.3f}"), ("min s", "{min_s:.3f}"),
    ("max s", "{max_s:.3f}"), ("x python", "{ratio_to_python:.2f}"),
)


def run(args: argparse.Namespace) -> int:
    """Run ``mrgs bench startup``."""
    from rich.console import Console
    from rich.table import Table

    if args.runs < 1:
        raise ConfigError(f"--runs must be >= 1, got {args.runs}")
    for argv in CASES.values():  # warm the file cache, so the first case pays no extra
        measure(argv, 1)
    rows: list[dict[str, Any]] = []
    for name, argv in CASES.items():
        times = measure(argv, args.runs)
        floor = rows[0]["median_s"] if rows else times["median_s"]
        rows.append({"case": name, **times, "ratio_to_python": times["median_s"] / floor})
    table = Table(title=f"command start-up, wall time (median of {args.runs} processes)")
    for header, _ in _COLUMNS:
        table.add_column(header, justify="left" if header == "case" else "right")
    for r in rows:
        table.add_row(*(cell.format(**r) for _, cell in _COLUMNS))
    Console().print(table)
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        doc = {"bench": "startup", "runs": args.runs, "python": sys.executable, "results": rows}
        args.json.write_text(json.dumps(doc, indent=2))
    return 0
