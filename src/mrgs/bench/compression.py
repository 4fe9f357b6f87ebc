"""``mrgs bench compression``: the seed's Table 3.1 and Figs. 3.4/3.5, with mrgs's grid codecs.

Every registered codec compresses and decompresses the raster bytes of each
grid (``intel``, ``aces``, ``csail``: exactly ``width * height`` bytes of the
PGM raster) ``--runs`` times, interleaved: each run times every codec once,
starting with a different codec every run. Every decode is checked byte for
byte. The table gives the compression ratio R, the mean and standard
deviation of T_c and T_d (ms, ``time.perf_counter_ns``) and the temporal
efficiency E = R / (T_c + T_d) (seed eq. 3.2, T in ms as in its Table 3.1).
Every codec is warmed up once per grid before timing; the first call of the
numba-compiled ``mrgs-*`` kernels (JIT compile or cache load) is reported
apart. Each grid also gets its entropy bound: n · H(X | W, NW, N, NE, WW, NN)
in bytes and the ratio it would allow.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mrgs.codec import CODECS, UNAVAILABLE, Codec
from mrgs.codec.entropy import conditional_entropy_bytes
from mrgs.datasets import shared_data_dir
from mrgs.errors import CodecError, ConfigError
from mrgs.io.pgm import raster_bytes, read_pgm_header

__all__ = [
    "DATASETS",
    "SEED_TABLE",
    "CodecResult",
    "DatasetResult",
    "default_data_dir",
    "plot",
    "plot_json",
    "register",
    "run_bench",
]

#: Dataset key → PGM file name in the data folder.
DATASETS: dict[str, str] = {"intel": "intel.pgm", "aces": "aces.pgm", "csail": "csail.pgm"}

#: The seed's Table 3.1 (a: Intel, b: MIT CSAIL): codec → (R, E, T_c, σ_c, T_d, σ_d).
#: ACES is only in the seed's figures.
SEED_TABLE: dict[str, dict[str, tuple[float, float, float, float, float, float]]] = {
    "intel": {
        "deflate": (27.727, 1.675, 15.130, 1.179, 1.423, 0.140),
        "deflate-fast": (18.474, 3.136, 4.503, 0.736, 1.388, 0.241),
        "deflate-slow": (31.633, 0.293, 106.519, 4.167, 1.306, 0.195),
        "lz4": (11.741, 13.616, 0.452, 0.064, 0.410, 0.064),
        "lz4hc": (22.850, 0.255, 89.312, 3.721, 0.241, 0.028),
        "lzma": (31.920, 0.248, 126.282, 7.315, 2.364, 0.287),
        "lzma-fast": (29.825, 1.524, 17.080, 1.156, 2.487, 0.181),
        "lzma-slow": (34.029, 0.147, 229.789, 13.086, 2.290, 0.242),
        "quicklz": (10.519, 5.355, 1.222, 0.153, 0.742, 0.069),
        "snappy": (10.807, 8.427, 0.753, 0.128, 0.529, 0.100),
    },
    "csail": {
        "deflate": (43.274, 1.383, 27.927, 1.203, 3.370, 0.172),
        "deflate-fast": (26.818, 2.269, 9.100, 0.382, 2.717, 0.178),
        "deflate-slow": (49.205, 0.330, 146.207, 1.760, 3.027, 0.069),
        "lz4": (18.236, 12.129, 0.779, 0.052, 0.725, 0.090),
        "lz4hc": (35.953, 0.200, 179.027, 2.698, 0.432, 0.087),
        "lzma": (48.763, 0.239, 200.306, 11.911, 4.142, 0.302),
        "lzma-fast": (45.522, 1.211, 33.280, 0.448, 4.304, 0.105),
        "lzma-slow": (53.088, 0.153, 342.213, 8.815, 4.019, 0.261),
        "quicklz": (15.359, 3.898, 2.533, 0.117, 1.407, 0.088),
        "snappy": (13.387, 5.930, 1.250, 0.059, 1.008, 0.048),
    },
}


@dataclass
class CodecResult:
    """One codec's figures on one grid."""

    payload_bytes: int
    tc_ns: list[int] = field(default_factory=list)
    td_ns: list[int] = field(default_factory=list)

    def summary(self, size: int) -> dict[str, float]:
        """The JSON record: ratio, mean/sd of T_c and T_d in ms, E."""
        tc = [t / 1e6 for t in self.tc_ns]
        td = [t / 1e6 for t in self.td_ns]
        mc, md = statistics.fmean(tc), statistics.fmean(td)
        ratio = size / self.payload_bytes if self.payload_bytes else float("inf")
        return {
            "ratio": ratio,
            "payload_bytes": float(self.payload_bytes),
            "tc_ms": mc,
            "td_ms": md,
            "sd_c": statistics.stdev(tc) if len(tc) > 1 else 0.0,
            "sd_d": statistics.stdev(td) if len(td) > 1 else 0.0,
            "E": ratio / (mc + md) if mc + md > 0 else float("inf"),
        }


@dataclass
class DatasetResult:
    """All codecs on one grid."""

    path: Path
    width: int
    height: int
    size: int
    entropy_bound_bytes: float
    codecs: dict[str, CodecResult] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        """The dataset's JSON record (see the issue for the shape)."""
        return {
            "path": str(self.path),
            "width": self.width,
            "height": self.height,
            "bytes": self.size,
            "entropy_bound_bytes": self.entropy_bound_bytes,
            "entropy_bound_ratio": self.size / self.entropy_bound_bytes
            if self.entropy_bound_bytes else float("inf"),
            "codecs": {n: r.summary(self.size) for n, r in self.codecs.items()},
            "unavailable": dict(UNAVAILABLE),
        }


def default_data_dir() -> Path:
    """``<shared data>/seed_grids/mrgs_compression_benchmark``.

    Raises:
        ConfigError: The shared data folder cannot be found.
    """
    root = shared_data_dir()
    if root is None:
        raise ConfigError("shared data folder not found: set MRGS_DATA or pass --data DIR")
    return root / "seed_grids" / "mrgs_compression_benchmark"


def _verified_roundtrip(name: str, codec: Codec, raw: bytes, width: int) -> tuple[bytes, int, int]:
    t0 = time.perf_counter_ns()
    payload = codec.encode(raw, width)
    t1 = time.perf_counter_ns()
    out = codec.decode(payload, width, len(raw))
    t2 = time.perf_counter_ns()
    if out != raw:
        raise CodecError(f"{name}: decoded grid differs from the original")
    return payload, t1 - t0, t2 - t1


def warm_up(codecs: dict[str, Codec]) -> dict[str, float]:
    """First call of every codec on a tiny grid (numba JIT compile or cache load), in ms."""
    tiny = bytes([0, 205, 254, 205] * 4)
    times: dict[str, float] = {}
    for name, codec in codecs.items():
        t0 = time.perf_counter_ns()
        _verified_roundtrip(name, codec, tiny, 4)
        times[name] = (time.perf_counter_ns() - t0) / 1e6
    return times


def run_bench(data: Path, runs: int, codecs: dict[str, Codec]) -> dict[str, DatasetResult]:
    """Measure every codec on every grid of ``data`` (see the module docstring).

    Raises:
        ConfigError: A grid is missing or ``runs`` is not positive.
    """
    if runs < 1:
        raise ConfigError(f"--runs must be at least 1, got {runs}")
    results: dict[str, DatasetResult] = {}
    names = list(codecs)
    for key, fname in DATASETS.items():
        path = data / fname
        if not path.is_file():
            raise ConfigError(f"{path}: grid missing from data folder {data}")
        header = read_pgm_header(path)
        raw = raster_bytes(path)
        res = DatasetResult(path, header.width, header.height, len(raw),
                            conditional_entropy_bytes(raw, header.width))
        for name in names:
            payload, _, _ = _verified_roundtrip(name, codecs[name], raw, header.width)
            res.codecs[name] = CodecResult(len(payload))
        for r in range(runs):
            for i in range(len(names)):
                name = names[(r + i) % len(names)]
                payload, tc, td = _verified_roundtrip(name, codecs[name], raw, header.width)
                cr = res.codecs[name]
                if len(payload) != cr.payload_bytes:
                    raise CodecError(f"{name}: payload size changed between runs")
                cr.tc_ns.append(tc)
                cr.td_ns.append(td)
        results[key] = res
    return results


def _table(key: str, res: DatasetResult) -> Any:
    from rich.table import Table

    seed = SEED_TABLE.get(key, {})
    t = Table(title=f"{key}: {res.width}×{res.height} = {res.size} bytes "
              f"(Table 3.1 layout; seed columns from the seed's Table 3.1)")
    for col in ("codec", "R", "E", "T_c ms", "σ_c", "T_d ms", "σ_d", "seed R", "seed E"):
        t.add_column(col, justify="left" if col == "codec" else "right")
    for name, cr in res.codecs.items():
        s = cr.summary(res.size)
        ref = seed.get(name)
        t.add_row(name, f"{s['ratio']:.3f}", f"{s['E']:.3f}", f"{s['tc_ms']:.3f}",
                  f"{s['sd_c']:.3f}", f"{s['td_ms']:.3f}", f"{s['sd_d']:.3f}",
                  f"{ref[0]:.3f}" if ref else "", f"{ref[1]:.3f}" if ref else "")
    for name in UNAVAILABLE:
        ref = seed.get(name)
        t.add_row(name, "unavailable", "", "", "", "", "",
                  f"{ref[0]:.3f}" if ref else "", f"{ref[1]:.3f}" if ref else "")
    bound = res.entropy_bound_bytes
    t.add_row("entropy bound", f"{res.size / bound:.3f}" if bound else "inf", "", "", "", "", "",
              "", "", end_section=True)
    t.caption = (f"entropy bound: n·H(X | W,NW,N,NE,WW,NN) = {bound:,.0f} bytes; "
                 f"best mrgs ratio / bound ratio = "
                 f"{_best_mrgs_ratio(res) / (res.size / bound) if bound else 0:.3f}")
    return t


def _best_mrgs_ratio(res: DatasetResult) -> float:
    return max((res.size / c.payload_bytes for n, c in res.codecs.items()
                if n.startswith("mrgs-")), default=0.0)


def targets(results: dict[str, DatasetResult]) -> dict[str, dict[str, Any]]:
    """Per grid: does one ``mrgs-*`` codec beat ``lzma-slow``'s R and ``lz4``'s E (issue 3)?"""
    out: dict[str, dict[str, Any]] = {}
    for key, res in results.items():
        s = {n: c.summary(res.size) for n, c in res.codecs.items()}
        if "lzma-slow" not in s or "lz4" not in s:
            continue
        bound_ratio = res.size / res.entropy_bound_bytes if res.entropy_bound_bytes else 0.0
        winners = [n for n in s if n.startswith("mrgs-")
                   and s[n]["ratio"] > s["lzma-slow"]["ratio"] and s[n]["E"] > s["lz4"]["E"]]
        stretch = [n for n in s if n.startswith("mrgs-")
                   and s[n]["ratio"] * 1.5 >= bound_ratio and s[n]["E"] >= 2 * s["lz4"]["E"]]
        out[key] = {"dominates": winners, "stretch": stretch}
    return out


def plot(results: dict[str, DatasetResult], path: Path) -> None:
    """Figs. 3.4/3.5 of the seed: E (a) and R (b) per codec and grid, log scale, to a PNG."""
    plot_json({k: r.to_json() for k, r in results.items()}, path)


def plot_json(datasets: dict[str, dict[str, Any]], path: Path) -> None:
    """:func:`plot` from the ``datasets`` part of the benchmark's JSON."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    keys = sorted(datasets, key=lambda k: datasets[k]["bytes"])
    names = list(datasets[keys[0]]["codecs"]) if keys else []
    colours = plt.get_cmap("tab20")
    fig, axes = plt.subplots(1, 2, figsize=(15, 6))
    xs = [datasets[k]["bytes"] / 1e6 for k in keys]
    ours = iter(["crimson", "black", "darkviolet", "darkorange"])
    for i, name in enumerate(names):
        colour = next(ours, "crimson") if name.startswith("mrgs-") else colours(i % 20)
        style = {"color": colour, "marker": "o" if name.startswith("mrgs-") else ".",
                 "linestyle": "-" if name.startswith("mrgs-") else "--",
                 "linewidth": 2.5 if name.startswith("mrgs-") else 1.2}
        axes[0].plot(xs, [datasets[k]["codecs"][name]["E"] for k in keys], label=name, **style)
        axes[1].plot(xs, [datasets[k]["codecs"][name]["ratio"] for k in keys], label=name,
                     **style)
    axes[1].plot(xs, [datasets[k]["entropy_bound_ratio"] for k in keys], "k:", linewidth=2,
                 label="entropy bound")
    for ax, ylabel, title in ((axes[0], "E = R / (T_c + T_d)  [1/ms]", "(a) temporal efficiency"),
                              (axes[1], "R", "(b) compression ratio")):
        ax.set_yscale("log")
        ax.set_xticks(xs, [f"{k}\n{x:.2f} MB" for k, x in zip(keys, xs, strict=True)])
        ax.set_ylabel(ylabel)
        ax.set_title(title)
        ax.grid(True, which="both", alpha=0.3)
    axes[1].legend(loc="center left", bbox_to_anchor=(1.0, 0.5), fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def run(args: argparse.Namespace) -> int:
    """Entry point of ``mrgs bench compression``."""
    from rich.console import Console

    from mrgs.cli.args import output_file

    output_file(args.json, "--json")
    output_file(args.plot, "--plot")
    data = Path(args.data) if args.data else default_data_dir()
    if not data.is_dir():
        raise ConfigError(f"--data {data}: no such folder (it must hold intel/aces/csail.pgm)")
    codecs = dict(CODECS)
    if args.codec:
        unknown = [n for n in args.codec if n not in CODECS]
        if unknown:
            raise ConfigError(f"unknown codec(s) {', '.join(unknown)}; known: {', '.join(CODECS)}")
        codecs = {n: CODECS[n] for n in args.codec}
    console = Console()
    if not console.is_terminal or console.width < 120:
        console = Console(width=120)
    warm = warm_up(codecs)
    results = run_bench(data, args.runs, codecs)
    for key, res in results.items():
        console.print(_table(key, res))
    for name, why in UNAVAILABLE.items():
        console.print(f"{name}: unavailable: {why}")
    jit = {n: round(t, 1) for n, t in warm.items() if n.startswith("mrgs-")}
    console.print(f"first call (numba JIT compile or cache load, not timed above), ms: {jit}")
    tg = targets(results)
    for key, t in tg.items():
        console.print(f"{key}: mrgs codecs with R > lzma-slow and E > lz4: "
                      f"{t['dominates'] or 'none'}; stretch (R ≥ bound/1.5, E ≥ 2·lz4): "
                      f"{t['stretch'] or 'none'}")
    if args.json:
        doc = {"runs": args.runs, "first_call_ms": warm, "targets": tg,
               "datasets": {k: r.to_json() for k, r in results.items()}}
        Path(args.json).write_text(json.dumps(doc, indent=2))
    if args.plot:
        plot(results, Path(args.plot))
    return 0


def register(sub: Any) -> None:
    """Add ``mrgs bench compression``."""
    p: argparse.ArgumentParser = sub.add_parser(
        "compression", help="grid codecs: the seed's Table 3.1 and Figs. 3.4/3.5",
        description=__doc__.split("\n\n")[0] if __doc__ else None)
    p.add_argument("--data", metavar="DIR",
                   help="folder with intel.pgm, aces.pgm, csail.pgm "
                        "(default: <shared data>/seed_grids/mrgs_compression_benchmark)")
    p.add_argument("--runs", type=int, default=100, help="timed runs per codec and grid")
    p.add_argument("--codec", action="append", help="only this codec (repeatable)")
    p.add_argument("--json", metavar="PATH", help="write the results as JSON")
    p.add_argument("--plot", metavar="PATH.png", help="draw Figs. 3.4/3.5 to a PNG")
    p.set_defaults(func=run)
