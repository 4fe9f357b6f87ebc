"""The table and the plot of ``mrgs bench scale`` (see :mod:`mrgs.bench.scale`)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

__all__ = ["growth", "plot", "table"]


def _f(v: float | None, digits: int = 2) -> str:
    return "-" if v is None else f"{v:,.{digits}f}"


def growth(rows: dict[int, dict[str, Any]], key: str) -> dict[str, float | None]:
    """How ``key`` grew from the smallest to each larger team, against ``log2 n``.

    ``ratio``: value(n) / value(n0); ``log_ratio``: log2 n / log2 n0. A ratio above
    ``log_ratio`` is growth worse than log n.
    """
    ns = sorted(rows)
    base = rows[ns[0]].get(key)
    out: dict[str, float | None] = {}
    for n in ns[1:]:
        v = rows[n].get(key)
        out[str(n)] = None if not base or v is None else v / base
    return out


def table(rows: dict[int, dict[str, Any]], log: str) -> Any:
    """A rich table of the teams."""
    from rich.table import Table

    t = Table(title=f"robot teams in one process over the in-memory hub ({log}; per map "
                    "update; means over robots)")
    for col in ("n", "converged", "wall s", "updates", "every", "B sent / own update",
                "B recv / teammate update", "global / update / robot",
                "tracks / update / robot", "team global / update",
                "team global / update (steady)", "log2 n"):
        t.add_column(col, justify="right")
    for n, r in sorted(rows.items()):
        steady = r.get("steady") or {}
        t.add_row(str(n), "yes" if r["converged"] else f"no ({r['reason']})",
                  _f(r["wall_s"], 0), str(r["updates"]), str(r["every"]),
                  _f(r["bytes_per_update"], 0), _f(r["bytes_received_per_update"], 0),
                  _f(r["global_alignments_per_update"], 3),
                  _f(r["trackings_per_update"], 3),
                  _f(r["team_global_alignments_per_update"]),
                  _f(steady.get("team_global_alignments_per_update")),
                  _f(math.log2(n)))
    return t


def plot(rows: dict[int, dict[str, Any]], path: Path) -> None:
    """Cost per map update against n, with ``log2 n`` scaled to the smallest team."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ns = sorted(rows)
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    series = [("global_alignments_per_update", "global alignments / update / robot"),
              ("trackings_per_update", "trackings / update / robot")]
    for key, label in series:
        ys = [rows[n].get(key) for n in ns]
        axes[0].plot(ns, [math.nan if y is None else y for y in ys], "o-", label=label)
    team = [rows[n].get("team_global_alignments_per_update") for n in ns]
    axes[0].plot(ns, [math.nan if y is None else y for y in team], "s--",
                 label="team global alignments / update")
    steady = [(rows[n].get("steady") or {}).get("team_global_alignments_per_update")
              for n in ns]
    axes[0].plot(ns, [math.nan if y is None else y for y in steady], "^--",
                 label="team global alignments / update after start-up")
    axes[0].axhline(1.0, color="grey", lw=0.8, ls=":")
    axes[1].plot(ns, [rows[n].get("bytes_per_update") or math.nan for n in ns], "o-",
                 label="bytes sent / own update")
    axes[1].plot(ns, [rows[n].get("bytes_received_per_update") or math.nan for n in ns],
                 "s-", label="bytes received / teammate update")
    for ax, key in ((axes[0], "trackings_per_update"), (axes[1], "bytes_per_update")):
        y0 = rows[ns[0]].get(key)
        if y0:
            ax.plot(ns, [y0 * math.log2(n) / math.log2(ns[0]) for n in ns], color="grey",
                    lw=0.8, label="∝ log2 n")
        ax.set_xscale("log", base=2)
        ax.set_xticks(ns, [str(n) for n in ns])
        ax.set_yscale("log")
        ax.set_xlabel("robots n")
        ax.legend(fontsize=8)
    axes[0].set_title("merge work per map update")
    axes[1].set_title("bytes per map update")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
