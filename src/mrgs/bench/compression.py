"""``mrgs bench compression``: the seed's Table 3.1, its appendix's Tables 1–2 and Figs. 3.4/3.5.

Every registered codec compresses and decompresses the raster bytes of each
grid ``--runs`` times, interleaved: each run times every codec once, starting
with a different codec every run. Every decode is checked byte for byte. The
grids are the seed's own three (``intel``, ``aces``, ``csail``: exactly
``width * height`` bytes of the PGM raster) and MIT Killian Court at the seed's
two sizes (``killian-low``, ``killian-high``), built here from the g2o file's
scans at its vertex poses with the known-pose mapper (the seed's Killian grids
were not published; see :func:`killian_inputs`). The table gives the compression
ratio R, the mean and standard deviation of T_c and T_d (ms,
``time.perf_counter_ns``) and the temporal efficiency E = R / (T_c + T_d) (seed
eq. 3.2, T in ms as in its Table 3.1), beside the seed's values for the same
dataset (:mod:`mrgs.bench.compression_seed`), and the means over the three
smaller grids (the seed's Fig. 3.5). Every codec is warmed up once per grid
before timing; the first call of the numba-compiled ``mrgs-*`` kernels (JIT
compile or cache load) is reported apart. Each grid also gets its entropy bound:
n · H(X | W, NW, N, NE, WW, NN) in bytes and the ratio it would allow.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

from mrgs.bench.compression_seed import SEED_BYTES, SEED_E_DERIVED, SEED_TABLE, SMALLER
from mrgs.codec import CODECS, UNAVAILABLE, Codec
from mrgs.codec.entropy import conditional_entropy_bytes
from mrgs.datasets import shared_data_dir
from mrgs.errors import CodecError, ConfigError
from mrgs.io.pgm import raster_bytes, read_pgm_header

__all__ = [
    "DATASETS",
    "KILLIAN",
    "SEED_TABLE",
    "CodecResult",
    "DatasetResult",
    "GridInput",
    "default_data_dir",
    "killian_inputs",
    "measure",
    "plot",
    "plot_json",
    "register",
    "run_bench",
    "seed_grids",
    "smaller_means",
]

#: Dataset key → PGM file name in the data folder.
DATASETS: dict[str, str] = {"intel": "intel.pgm", "aces": "aces.pgm", "csail": "csail.pgm"}

#: The Killian Court g2o file, relative to the shared data folder.
KILLIAN_FILE = "mit-killian/killian.g2o.gz"

#: Bytes of the PGM header of the seed's Killian files. The seed gives file sizes (its
#: Intel, ACES and CSAIL files are raster + a 54/56-byte GIMP header). A 56-byte header
#: would leave 9,732,098 = 2 x 4,866,049 (prime) raster bytes for the low grid: no image
#: has that shape. ROS map_saver's 58-byte header ("P5", "# CREATOR: Map_generator.cpp
#: 0.050 m/pix", 4-digit sides, "255") leaves 9,732,096 = 2^15 3^3 11 and 49,561,600 =
#: 7040^2 (a square, uncropped GMapping map), so that is the header assumed here.
SEED_PGM_HEADER = 58

#: Killian dataset → raster bytes to build: the seed's file size less its PGM header.
KILLIAN: dict[str, int] = {k: SEED_BYTES[k] - SEED_PGM_HEADER
                           for k in ("killian-low", "killian-high")}


class GridInput(NamedTuple):
    """One grid to measure: its raster bytes (image row order) and where it came from."""

    source: str
    width: int
    height: int
    raw: bytes
    info: dict[str, Any]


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

    source: str
    width: int
    height: int
    size: int
    entropy_bound_bytes: float
    runs: int = 0
    info: dict[str, Any] = field(default_factory=dict)
    codecs: dict[str, CodecResult] = field(default_factory=dict)

    def to_json(self, key: str = "") -> dict[str, Any]:
        """The dataset's JSON record, with the seed's values for ``key`` beside it."""
        return {
            "path": self.source,
            "width": self.width,
            "height": self.height,
            "bytes": self.size,
            "runs": self.runs,
            **self.info,
            "entropy_bound_bytes": self.entropy_bound_bytes,
            "entropy_bound_ratio": self.size / self.entropy_bound_bytes
            if self.entropy_bound_bytes else float("inf"),
            "codecs": {n: r.summary(self.size) for n, r in self.codecs.items()},
            "unavailable": dict(UNAVAILABLE),
            **_seed_json(key),
        }


def _seed_json(key: str) -> dict[str, Any]:
    if key not in SEED_TABLE:
        return {}
    names = ("ratio", "E", "tc_ms", "sd_c", "td_ms", "sd_d")
    return {"seed_bytes": SEED_BYTES[key], "seed_E_derived": key in SEED_E_DERIVED,
            "seed": {c: dict(zip(names, row, strict=True))
                     for c, row in SEED_TABLE[key].items()}}


def default_data_dir() -> Path:
    """``<shared data>/seed_grids/mrgs_compression_benchmark``.

    Raises:
        ConfigError: The shared data folder cannot be found.
    """
    root = shared_data_dir()
    if root is None:
        raise ConfigError("shared data folder not found: set MRGS_DATA or pass --data DIR")
    return root / "seed_grids" / "mrgs_compression_benchmark"


def seed_grids(data: Path) -> dict[str, GridInput]:
    """The seed's three grids (:data:`DATASETS`) from ``data``.

    Raises:
        ConfigError: A grid is missing.
    """
    out: dict[str, GridInput] = {}
    for key, fname in DATASETS.items():
        path = data / fname
        if not path.is_file():
            raise ConfigError(f"{path}: grid missing from data folder {data}")
        header = read_pgm_header(path)
        out[key] = GridInput(str(path), header.width, header.height, raster_bytes(path), {})
    return out


def killian_inputs(path: Path, targets: Mapping[str, int], scans: int | None = None
                   ) -> dict[str, GridInput]:
    """Killian Court grids with as close to ``targets[key]`` cells as the data allows.

    The scans are placed at the g2o file's vertex poses, which are already the optimum
    of its own graph (re-optimising them with :func:`mrgs.mapping.posegraph.optimize`
    moves no pose by more than 2 cm). The mapper crops to the known cells, so the
    resolution is the one whose cropped map has the target's cell count
    (:func:`mrgs.mapping.extent.resolution_for_cells`); the raster is the map_server
    trinary image (0 / 205 / 254), as the seed's grids are.

    Args:
        path: The Killian g2o file.
        targets: Dataset key → raster bytes (cells) wanted.
        scans: Use only the first ``scans`` scans (smoke tests).

    Raises:
        ConfigError: ``path`` is missing.
        LogError: ``path`` is not a g2o file with a scan at its vertices.
    """
    from mrgs.io.g2o import vertex_scans
    from mrgs.io.mapfile import image_rows_to_grid_rows, pixels_from_cells
    from mrgs.mapping import build_map
    from mrgs.mapping.extent import resolution_for_cells

    if not path.is_file():
        raise ConfigError(f"{path}: Killian g2o file not found (pass --killian-file PATH "
                          "or --killian none)")
    all_scans = vertex_scans(path)
    use = all_scans if scans is None else all_scans[:scans]
    out: dict[str, GridInput] = {}
    for key, cells in targets.items():
        res = resolution_for_cells(use, cells)
        t0 = time.perf_counter()
        grid = build_map(use, resolution=res)
        seconds = time.perf_counter() - t0
        raw = pixels_from_cells(image_rows_to_grid_rows(grid.data)).colour.tobytes()
        h, w = grid.data.shape
        out[key] = GridInput(str(path), w, h, raw, {
            "resolution": res, "target_bytes": cells, "scans": len(use),
            "poses": "g2o vertices", "build_seconds": round(seconds, 2)})
    return out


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


def _measure_one(grid: GridInput, runs: int, codecs: dict[str, Codec]) -> DatasetResult:
    res = DatasetResult(grid.source, grid.width, grid.height, len(grid.raw),
                        conditional_entropy_bytes(grid.raw, grid.width), runs, dict(grid.info))
    names = list(codecs)
    for name in names:
        payload, _, _ = _verified_roundtrip(name, codecs[name], grid.raw, grid.width)
        res.codecs[name] = CodecResult(len(payload))
    for r in range(runs):
        for i in range(len(names)):
            name = names[(r + i) % len(names)]
            payload, tc, td = _verified_roundtrip(name, codecs[name], grid.raw, grid.width)
            cr = res.codecs[name]
            if len(payload) != cr.payload_bytes:
                raise CodecError(f"{name}: payload size changed between runs")
            cr.tc_ns.append(tc)
            cr.td_ns.append(td)
    return res


def measure(inputs: Mapping[str, GridInput], runs: int | Mapping[str, int],
            codecs: dict[str, Codec]) -> dict[str, DatasetResult]:
    """Measure every codec on every grid (see the module docstring).

    Args:
        inputs: The grids, by dataset key.
        runs: Timed runs per codec, for every grid or per dataset key.
        codecs: The codecs, by name.

    Raises:
        ConfigError: A run count is not positive.
    """
    out: dict[str, DatasetResult] = {}
    for key, grid in inputs.items():
        n = runs if isinstance(runs, int) else runs[key]
        if n < 1:
            raise ConfigError(f"runs must be at least 1, got {n} for {key}")
        out[key] = _measure_one(grid, n, codecs)
    return out


def run_bench(data: Path, runs: int, codecs: dict[str, Codec]) -> dict[str, DatasetResult]:
    """Measure every codec on the seed's three grids in ``data``.

    Raises:
        ConfigError: A grid is missing or ``runs`` is not positive.
    """
    if runs < 1:
        raise ConfigError(f"--runs must be at least 1, got {runs}")
    return measure(seed_grids(data), runs, codecs)


def smaller_means(summaries: Mapping[str, Mapping[str, Mapping[str, float]]]
                  ) -> dict[str, dict[str, float]]:
    """The seed's Fig. 3.5: per codec, mean R and E over :data:`SMALLER`, ours and the seed's.

    Args:
        summaries: Dataset key → codec → its :meth:`CodecResult.summary` (the JSON's
            ``datasets[key]["codecs"]``).

    Returns:
        Codec → ``ratio``/``E`` (ours, when measured on all three smaller grids) and
        ``seed_ratio``/``seed_E`` (when the seed gives all three: not zstd, brotli, mrgs).
        Empty when a smaller grid was not measured.
    """
    if not all(k in summaries for k in SMALLER):
        return {}
    ours = [n for n in summaries[SMALLER[0]] if all(n in summaries[k] for k in SMALLER)]
    out: dict[str, dict[str, float]] = {}
    for name in [*ours, *(n for n in UNAVAILABLE if n not in ours)]:
        rec: dict[str, float] = {}
        if name in ours:
            rec["ratio"] = statistics.fmean(summaries[k][name]["ratio"] for k in SMALLER)
            rec["E"] = statistics.fmean(summaries[k][name]["E"] for k in SMALLER)
        if all(name in SEED_TABLE[k] for k in SMALLER):
            rec["seed_ratio"] = statistics.fmean(SEED_TABLE[k][name][0] for k in SMALLER)
            rec["seed_E"] = statistics.fmean(SEED_TABLE[k][name][1] for k in SMALLER)
        if rec:
            out[name] = rec
    return out


def _summaries(results: Mapping[str, DatasetResult]) -> dict[str, dict[str, dict[str, float]]]:
    return {k: {n: c.summary(r.size) for n, c in r.codecs.items()} for k, r in results.items()}


def _fmt(value: float | None) -> str:
    return "" if value is None else f"{value:.3f}"


def _table(key: str, res: DatasetResult) -> Any:
    from rich.table import Table

    seed = SEED_TABLE.get(key, {})
    where = f", {res.info['resolution']:.4f} m cells" if "resolution" in res.info else ""
    t = Table(title=f"{key}: {res.width}×{res.height} = {res.size:,} bytes{where}, "
              f"{res.runs} runs; seed: {SEED_BYTES.get(key, 0):,} bytes"
              f"{' (seed E from R, T_c, T_d)' if key in SEED_E_DERIVED else ''}")
    for col in ("codec", "R", "E", "T_c ms", "σ_c", "T_d ms", "σ_d", "seed R", "seed E",
                "seed T_c", "seed T_d"):
        t.add_column(col, justify="left" if col == "codec" else "right")
    for name in [*res.codecs, *UNAVAILABLE]:
        ref = seed.get(name)
        refs = [_fmt(ref[i]) if ref else "" for i in (0, 1, 2, 4)]
        if name in res.codecs:
            s = res.codecs[name].summary(res.size)
            t.add_row(name, *(f"{s[c]:.3f}" for c in ("ratio", "E", "tc_ms", "sd_c", "td_ms",
                                                      "sd_d")), *refs)
        else:
            t.add_row(name, "unavailable", "", "", "", "", "", *refs)
    bound = res.entropy_bound_bytes
    t.add_row("entropy bound", f"{res.size / bound:.3f}" if bound else "inf",
              *([""] * 9), end_section=True)
    t.caption = (f"entropy bound: n·H(X | W,NW,N,NE,WW,NN) = {bound:,.0f} bytes; "
                 f"best mrgs ratio / bound ratio = "
                 f"{_best_mrgs_ratio(res) / (res.size / bound) if bound else 0:.3f}")
    return t


def _means_table(means: Mapping[str, Mapping[str, float]]) -> Any:
    from rich.table import Table

    t = Table(title="Fig. 3.5: means over the three smaller grids (intel, aces, csail)")
    for col in ("codec", "mean R", "mean E", "seed mean R", "seed mean E"):
        t.add_column(col, justify="left" if col == "codec" else "right")
    for name, m in means.items():
        t.add_row(name, *(_fmt(m.get(c)) for c in ("ratio", "E", "seed_ratio", "seed_E")))
    return t


def _best_mrgs_ratio(res: DatasetResult) -> float:
    return max((res.size / c.payload_bytes for n, c in res.codecs.items()
                if n.startswith("mrgs-")), default=0.0)


def targets(results: dict[str, DatasetResult]) -> dict[str, dict[str, Any]]:
    """Per grid: does one ``mrgs-*`` codec beat ``lzma-slow``'s R and ``lz4``'s E?"""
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
    """Figs. 3.4 and 3.5 of the seed to one PNG (see :func:`plot_json`)."""
    plot_json({k: r.to_json(k) for k, r in results.items()}, path)


def _style(i: int, name: str, colours: Any, ours: Any) -> dict[str, Any]:
    mine = name.startswith("mrgs-")
    return {"color": next(ours, "crimson") if mine else colours(i % 20),
            "marker": "o" if mine else ".", "linestyle": "-" if mine else "--",
            "linewidth": 2.5 if mine else 1.2}


def plot_json(datasets: dict[str, dict[str, Any]], path: Path) -> None:
    """Fig. 3.4 (E and R per codec against grid size, log scales) and Fig. 3.5 (means of
    E and R over the three smaller grids, ours beside the seed's) from the JSON's
    ``datasets``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    keys = sorted(datasets, key=lambda k: datasets[k]["bytes"])
    names = list(datasets[keys[0]]["codecs"]) if keys else []
    colours = plt.get_cmap("tab20")
    fig, axes = plt.subplots(2, 2, figsize=(16, 11))
    xs = [datasets[k]["bytes"] / 1e6 for k in keys]
    ours = iter(["crimson", "black", "darkviolet", "darkorange"])
    for i, name in enumerate(names):
        style = _style(i, name, colours, ours)
        axes[0, 0].plot(xs, [datasets[k]["codecs"][name]["E"] for k in keys], label=name,
                        **style)
        axes[0, 1].plot(xs, [datasets[k]["codecs"][name]["ratio"] for k in keys], label=name,
                        **style)
    axes[0, 1].plot(xs, [datasets[k]["entropy_bound_ratio"] for k in keys], "k:", linewidth=2,
                    label="entropy bound")
    for ax, ylabel, title in ((axes[0, 0], "E = R / (T_c + T_d)  [1/ms]",
                               "Fig. 3.4a: temporal efficiency"),
                              (axes[0, 1], "R", "Fig. 3.4b: compression ratio")):
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xticks(xs, [f"{k}\n{x:.2f} MB" for k, x in zip(keys, xs, strict=True)],
                      fontsize=7)
        ax.minorticks_off()
        ax.set_ylabel(ylabel)
        ax.set_title(title)
        ax.grid(True, which="both", alpha=0.3)
    axes[0, 1].legend(loc="center left", bbox_to_anchor=(1.0, 0.5), fontsize=8)
    means = smaller_means({k: d["codecs"] for k, d in datasets.items()})
    _bars(axes[1, 0], means, "E", "Fig. 3.5a: mean E, three smaller grids")
    _bars(axes[1, 1], means, "ratio", "Fig. 3.5b: mean R, three smaller grids")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _bars(ax: Any, means: Mapping[str, Mapping[str, float]], what: str, title: str) -> None:
    import numpy as np

    names = list(means)
    x = np.arange(len(names))
    ax.bar(x - 0.2, [means[n].get(what, 0.0) for n in names], 0.4, label="mrgs (this run)")
    ax.bar(x + 0.2, [means[n].get(f"seed_{what}", 0.0) for n in names], 0.4, label="seed")
    ax.set_xticks(x, names, rotation=60, fontsize=8)
    ax.set_yscale("log")
    ax.set_title(title)
    ax.legend(fontsize=8)
    ax.grid(True, axis="y", which="both", alpha=0.3)


def _codecs(wanted: Sequence[str] | None) -> dict[str, Codec]:
    if not wanted:
        return dict(CODECS)
    unknown = [n for n in wanted if n not in CODECS]
    if unknown:
        raise ConfigError(f"unknown codec(s) {', '.join(unknown)}; known: {', '.join(CODECS)}")
    return {n: CODECS[n] for n in wanted}


def _killian_targets(spec: str) -> dict[str, int]:
    parts = [p.strip() for p in spec.split(",") if p.strip()]
    if parts == ["none"]:
        return {}
    bad = [p for p in parts if f"killian-{p}" not in KILLIAN]
    if bad or not parts:
        raise ConfigError(f"--killian {spec!r}: give low, high, low,high or none")
    return {f"killian-{p}": KILLIAN[f"killian-{p}"] for p in parts}


def _inputs(args: argparse.Namespace) -> tuple[dict[str, GridInput], dict[str, int]]:
    data = Path(args.data) if args.data else default_data_dir()
    if not data.is_dir():
        raise ConfigError(f"--data {data}: no such folder (it must hold intel/aces/csail.pgm)")
    inputs = seed_grids(data)
    runs = dict.fromkeys(inputs, args.runs)
    wanted = _killian_targets(args.killian)
    if wanted:
        if args.killian_file:
            path = Path(args.killian_file)
        else:
            root = shared_data_dir()
            if root is None:
                raise ConfigError("shared data folder not found: set MRGS_DATA, pass "
                                  "--killian-file PATH or --killian none")
            path = root / KILLIAN_FILE
        killian = killian_inputs(path, wanted, args.killian_scans)
        inputs.update(killian)
        runs.update(dict.fromkeys(killian, args.killian_runs))
    return inputs, runs


def run(args: argparse.Namespace) -> int:
    """Entry point of ``mrgs bench compression``."""
    from rich.console import Console

    from mrgs.cli.args import output_file

    output_file(args.json, "--json")
    output_file(args.plot, "--plot")
    codecs = _codecs(args.codec)
    if args.runs < 1 or args.killian_runs < 1:
        raise ConfigError(f"--runs and --killian-runs must be at least 1, got {args.runs} "
                          f"and {args.killian_runs}")
    inputs, runs = _inputs(args)
    console = Console()
    if not console.is_terminal or console.width < 120:
        console = Console(width=140)
    warm = warm_up(codecs)
    results = measure(inputs, runs, codecs)
    for key, res in results.items():
        console.print(_table(key, res))
    means = smaller_means(_summaries(results))
    if means:
        console.print(_means_table(means))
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
        doc = {"runs": args.runs, "killian_runs": args.killian_runs, "first_call_ms": warm,
               "targets": tg, "smaller_means": means,
               "datasets": {k: r.to_json(k) for k, r in results.items()}}
        Path(args.json).write_text(json.dumps(doc, indent=2))
    if args.plot:
        plot(results, Path(args.plot))
    return 0


def register(sub: Any) -> None:
    """Add ``mrgs bench compression``."""
    p: argparse.ArgumentParser = sub.add_parser(
        "compression", help="grid codecs: the seed's Table 3.1, appendix Tables 1-2, "
                            "Figs. 3.4/3.5",
        description=__doc__.split("\n\n")[0] if __doc__ else None)
    p.add_argument("--data", metavar="DIR",
                   help="folder with intel.pgm, aces.pgm, csail.pgm "
                        "(default: <shared data>/seed_grids/mrgs_compression_benchmark)")
    p.add_argument("--runs", type=int, default=100,
                   help="timed runs per codec on intel, aces and csail")
    p.add_argument("--killian", default="low,high", metavar="low,high|none",
                   help="Killian Court grids to build and measure (default: low,high)")
    p.add_argument("--killian-file", metavar="G2O",
                   help=f"the Killian g2o file (default: <shared data>/{KILLIAN_FILE})")
    p.add_argument("--killian-runs", type=int, default=3,
                   help="timed runs per codec on the Killian grids (the high one is 50 MB: "
                        "one run of every codec takes minutes on 2 cores)")
    p.add_argument("--killian-scans", type=int, metavar="N",
                   help="build the Killian grids from the first N scans only (smoke tests)")
    p.add_argument("--codec", action="append", help="only this codec (repeatable)")
    p.add_argument("--json", metavar="PATH", help="write the results as JSON")
    p.add_argument("--plot", metavar="PATH.png", help="draw Figs. 3.4/3.5 to a PNG")
    p.set_defaults(func=run)
