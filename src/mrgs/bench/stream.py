"""``mrgs bench stream``: the seed's Table 5.1, for the seed's scheme and for mrgs.

Each bag's ``/map`` (with the ``/tf`` pose) is replayed through the map dam and
an encoder, three ways:

* **seed**: the dam publishes every map (as the seed's did); each is cropped and
  sent whole as one LZ4 block. ``L_s`` counts the LZ4 payload bytes, as the seed
  did (its log printed ``compressed_bytes``); ``seed_wire`` adds the 118 bytes a
  ROS 1 ``NetworkMap`` message carried around them (TCPROS length, MAC string,
  flags, stamps, ``MapMetaData``, lengths).
* **mrgs**: the same every-map dam, then :class:`~mrgs.wire.MapPublisher`; ``L_s``
  counts every byte of every message (headers, poses, digests, HMAC tags). A
  :class:`~mrgs.wire.TeamMaps` decodes each message and its map is compared to
  the sender's, cell for cell and origin for origin.
* **gated**: the default :class:`~mrgs.dam.DamPolicy`, then mrgs's protocol.

``T_p`` (total ms, as in Table 5.1) times the sender side: crop and dam, then
the encoder (LZ4 for the seed; tiles, codec, hashes and signing for mrgs).
``R̄`` is the mean over maps of cropped bytes / bytes sent for that map.
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mrgs.codec import get_codec
from mrgs.dam import DamPolicy, MapDam
from mrgs.datasets import shared_data_dir
from mrgs.errors import ConfigError
from mrgs.grid import OccupancyGrid
from mrgs.io.bag import StampedMap, read_maps
from mrgs.wire import Endpoint, MapPublisher, Request, RequestMode, StreamConfig, TeamMaps

__all__ = ["SEED_TABLE", "StreamResult", "default_bags", "register", "run_bag", "warm_up"]

#: Bytes a seed ``NetworkMap`` carried besides its LZ4 payload (see module docstring).
SEED_MESSAGE_OVERHEAD = 4 + (4 + 17) + 1 + 8 + 76 + 4 + 4

#: The seed's Table 5.1: (N, R̄, L_t, L_s, D_s, T_p ms), keyed by the bag it came from.
SEED_TABLE: dict[str, tuple[int, float, int, int, int, float]] = {
    "arena__arena_gmapping__2.bag": (21, 8.78, 169062, 19253, 149809, 2.77),
    "arena__arena_karto__2.bag": (6, 8.03, 48357, 6015, 42342, 0.82),
    "arena__arena_hector__2.bag": (75, 8.61, 606667, 70472, 536195, 9.61),
    "isr_small__isr_small_gmapping__1.bag": (21, 13.92, 930050, 66787, 863263, 7.68),
    "isr_small__isr_small_karto__1.bag": (6, 12.06, 209799, 17402, 192397, 2.64),
    "isr_small__isr_small_hector__1.bag": (76, 12.03, 3198376, 265883, 2932493, 14.99),
}

_KEY = b"mrgs-bench-stream-team-key"


@dataclass
class Column:
    """One scheme's figures on one bag."""

    n: int = 0
    ls: int = 0
    tp_s: float = 0.0
    times: list[float] = field(default_factory=list)
    ratios: list[float] = field(default_factory=list)
    identical: bool = True

    @property
    def r_mean(self) -> float:
        """Mean per-map ratio."""
        return sum(self.ratios) / len(self.ratios) if self.ratios else 0.0


@dataclass
class StreamResult:
    """The three columns for one bag."""

    name: str
    n: int
    lt: int
    seed: Column
    mrgs: Column
    gated: Column
    seed_wire: int
    mrgs_kinds: dict[str, int]
    gated_lt: int
    resync: dict[str, Any]
    seed_crop: dict[str, int]

    def to_json(self) -> dict[str, Any]:
        """The JSON record of one bag: the seed's Table 5.1 columns, plus extras."""
        def col(c: Column, lt: int) -> dict[str, Any]:
            return {"N": c.n, "Ls": c.ls, "R": round(c.r_mean, 3), "Ds": lt - c.ls,
                    "Tp_ms": round(c.tp_s * 1e3, 3),
                    "Tp_ms_per_map": round(c.tp_s * 1e3 / max(c.n, 1), 4)}

        return {"N": self.n, "Lt": self.lt,
                "seed": col(self.seed, self.lt) | {"wire_bytes": self.seed_wire},
                "mrgs": col(self.mrgs, self.lt) | {"identical": self.mrgs.identical,
                                                    "bytes_by_kind": self.mrgs_kinds},
                "gated": col(self.gated, self.gated_lt) | {
                    "Lt": self.gated_lt, "identical": self.gated.identical},
                "resync": self.resync, "seed_crop_lost_row_col": self.seed_crop}


def default_bags() -> list[Path]:
    """The 22 ``arena__*``, ``isr_small__*`` and ``prelim_*`` bags of the shared data.

    Raises:
        ConfigError: The shared data folder is not found.
    """
    root = shared_data_dir()
    if root is None:
        raise ConfigError("shared data not found: set MRGS_DATA or pass bag files")
    folder = root / "mrgs_multirobot" / "mapped_bags"
    bags = sorted(p for pat in ("arena__*.bag", "isr_small__*.bag", "prelim_*.bag")
                  for p in folder.glob(pat))
    if not bags:
        raise ConfigError(f"no mapped bags in {folder}")
    return bags


def _same(a: OccupancyGrid | None, b: OccupancyGrid) -> bool:
    return (a is not None and a.shape == b.shape and bool((a.data == b.data).all())
            and a.resolution == b.resolution and tuple(a.origin) == tuple(b.origin))


def _seed(maps: list[StampedMap]) -> tuple[Column, int, int, dict[str, int]]:
    lz4 = get_codec("lz4")
    dam = MapDam(DamPolicy.every_map())
    col, lt, wire = Column(), 0, 0
    lossy = {"Lt": 0, "Ls": 0}
    for m in maps:
        t0 = time.perf_counter()
        out = dam.offer(m.grid, m.pose, m.stamp)
        if out is not None:
            g = out.grid
            payload = lz4.encode(g.data.tobytes(), g.width)
        col.times.append(time.perf_counter() - t0)
        if out is None:
            continue
        col.n += 1
        lt += g.data.size
        col.ls += len(payload)
        wire += len(payload) + SEED_MESSAGE_OVERHEAD
        col.ratios.append(g.data.size / len(payload))
        short = g.data[:-1, :-1]
        lossy["Lt"] += short.size
        lossy["Ls"] += len(lz4.encode(short.tobytes(), short.shape[1]))
    col.tp_s = sum(col.times)
    return col, lt, wire, lossy


def _mrgs(maps: list[StampedMap], policy: DamPolicy, config: StreamConfig
          ) -> tuple[Column, int, dict[str, int]]:
    sender, peer = Endpoint("robot_0", _KEY, epoch=1), Endpoint("robot_1", _KEY, epoch=1)
    pub = MapPublisher(sender, config)
    team = TeamMaps(peer)
    dam = MapDam(policy)
    col, lt, kinds = Column(), 0, {"map": 0, "digest": 0}

    def send(msgs: list[bytes], kind: str, now: float) -> int:
        for data in msgs:
            kinds[kind] += len(data)
            if team.receive(data, now):
                col.identical = False
        return sum(len(d) for d in msgs)

    def emit(out: Any) -> None:
        nonlocal lt
        t0 = time.perf_counter()
        msgs = pub.publish(out.grid, out.stamp, out.pose, now=out.stamp)
        col.times[-1] += time.perf_counter() - t0
        sent = send(msgs, "map", out.stamp)
        col.n += 1
        col.ls += sent
        lt += out.grid.data.size
        col.ratios.append(out.grid.data.size / sent)
        state = team.get(sender.robot_id)
        col.identical &= state is not None and _same(state.map, out.grid)

    for m in maps:
        col.ls += send(pub.tick(m.stamp), "digest", m.stamp)
        t0 = time.perf_counter()
        out = dam.offer(m.grid, m.pose, m.stamp)
        col.times.append(time.perf_counter() - t0)
        if out is not None:
            emit(out)
    last = dam.flush()
    if last is not None:
        col.times.append(0.0)
        emit(last)
    col.tp_s = sum(col.times)
    col.identical &= not team.rejected
    return col, lt, kinds


def _resync(maps: list[StampedMap], config: StreamConfig, missed: int | None
            ) -> dict[str, Any]:
    """A partition: the receiver misses the last ``missed`` maps (default: half), then
    hears a digest.

    Returns the bytes of the digest, the receiver's tile request and the reply,
    next to a keyframe of the same map, and whether the map is then identical.
    """
    sender, peer = Endpoint("robot_0", _KEY, epoch=1), Endpoint("robot_1", _KEY, epoch=1)
    pub = MapPublisher(sender, config)
    team = TeamMaps(peer, request_interval=0.0)
    dam = MapDam(DamPolicy.every_map())
    outs = [o for m in maps if (o := dam.offer(m.grid, m.pose, m.stamp)) is not None]
    if len(outs) < 2:
        return {}
    heard = len(outs) - min(missed or len(outs) // 2, len(outs) - 1)
    for i, out in enumerate(outs):
        msgs = pub.publish(out.grid, out.stamp, out.pose, now=out.stamp)
        if i < heard:
            for d in msgs:
                team.receive(d, out.stamp)
    now = outs[-1].stamp + 1.0
    digest = pub.digest(now)
    requests = team.receive(digest, now)
    replies = [r for q in requests for r in TeamMaps(sender, pub).receive(q, now)]
    for r in replies:
        team.receive(r, now)
    state = team.get(sender.robot_id)
    keyframe = pub.handle(peer.open(peer.seal(0, now, Request(
        sender.robot_id, sender.epoch, RequestMode.KEYFRAME, 0, bytes(8)))), now)
    return {"missed": len(outs) - heard, "digest": len(digest),
            "request": sum(map(len, requests)), "reply": sum(map(len, replies)),
            "keyframe": sum(map(len, keyframe)),
            "identical": state is not None and _same(state.map, outs[-1].grid)}


def warm_up(config: StreamConfig) -> None:
    """Run every codec once, so that no JIT compilation or table set-up is timed."""
    from mrgs.codec.warm import warm_codecs, warm_grids

    warm_codecs()
    raw = warm_grids()[0].tobytes()
    for name in {"lz4", *config.codecs, *config.keyframe_codecs, *config.large_codecs}:
        codec = get_codec(name)
        codec.decode(codec.encode(raw, 64), 64, len(raw))


def _fastest(col: Column, again: Column) -> None:
    """Keep, map by map, the shorter of two timings of the same work."""
    col.times = [min(a, b) for a, b in zip(col.times, again.times, strict=True)]
    col.tp_s = sum(col.times)


def run_bag(path: Path, config: StreamConfig | None = None,
            gated: DamPolicy | None = None, repeat: int = 1) -> StreamResult:
    """Replay one bag through the three schemes (and a partition resync).

    ``T_p`` of the seed and mrgs columns sums, map by map, the least time of
    ``repeat`` runs (the bytes are the same every run), so that bursts of other
    load on the machine count less.
    """
    cfg = config or StreamConfig()
    warm_up(cfg)
    maps = read_maps(path)
    seed, lt, wire, lossy = _seed(maps)
    mrgs, _, kinds = _mrgs(maps, DamPolicy.every_map(), cfg)
    gcol, glt, _ = _mrgs(maps, gated or DamPolicy(), cfg)
    for _ in range(repeat - 1):
        _fastest(seed, _seed(maps)[0])
        _fastest(mrgs, _mrgs(maps, DamPolicy.every_map(), cfg)[0])
    resync = {"short": _resync(maps, cfg, 2), "long": _resync(maps, cfg, None)}
    return StreamResult(path.name, seed.n, lt, seed, mrgs, gcol, wire, kinds, glt, resync,
                        lossy)


def _table(results: list[StreamResult]) -> Any:
    from rich.table import Table

    t = Table(title="Table 5.1 side by side: seed (every map, crop, LZ4 block) vs mrgs "
                    "(every map, tiled deltas, signed) vs mrgs gated dam")
    for h in ("bag", "N", "L_t", "seed R̄", "seed L_s", "seed D_s", "seed T_p",
              "mrgs R̄", "mrgs L_s", "mrgs D_s", "mrgs T_p", "× fewer", "T_p ×", "ident",
              "gated N", "gated L_s", "gated ×"):
        t.add_column(h, justify="left" if h == "bag" else "right")
    for r in results:
        t.add_row(r.name.removesuffix(".bag"), str(r.n), f"{r.lt:,}",
                  f"{r.seed.r_mean:.2f}", f"{r.seed.ls:,}", f"{r.lt - r.seed.ls:,}",
                  f"{r.seed.tp_s * 1e3:.2f}", f"{r.mrgs.r_mean:.2f}", f"{r.mrgs.ls:,}",
                  f"{r.lt - r.mrgs.ls:,}", f"{r.mrgs.tp_s * 1e3:.2f}",
                  f"{r.seed.ls / max(r.mrgs.ls, 1):.2f}",
                  f"{r.mrgs.tp_s / max(r.seed.tp_s, 1e-12):.2f}",
                  "yes" if r.mrgs.identical and r.gated.identical else "NO",
                  str(r.gated.n), f"{r.gated.ls:,}", f"{r.seed.ls / max(r.gated.ls, 1):.2f}")
    lt = sum(r.lt for r in results)
    s, m, g = (sum(getattr(r, c).ls for r in results) for c in ("seed", "mrgs", "gated"))
    ts, tm = (sum(getattr(r, c).tp_s for r in results) for c in ("seed", "mrgs"))
    t.add_row("TOTAL", str(sum(r.n for r in results)), f"{lt:,}", "", f"{s:,}",
              f"{lt - s:,}", f"{ts * 1e3:.1f}", "", f"{m:,}", f"{lt - m:,}",
              f"{tm * 1e3:.1f}", f"{s / max(m, 1):.2f}", f"{tm / max(ts, 1e-12):.2f}",
              "yes" if all(r.mrgs.identical and r.gated.identical for r in results) else "NO",
              str(sum(r.gated.n for r in results)), f"{g:,}", f"{s / max(g, 1):.2f}")
    return t


def _seed_table(results: list[StreamResult]) -> Any:
    from rich.table import Table

    t = Table(title="Seed scheme here vs the seed's own Table 5.1 (\"seed crop\": the "
                    "seed's crop, which lost the last row and column)")
    for h in ("bag", "N", "N (5.1)", "L_t", "L_t seed crop", "L_t (5.1)", "L_s",
              "L_s seed crop", "L_s (5.1)", "ΔL_s %", "R̄", "R̄ (5.1)"):
        t.add_column(h, justify="left" if h == "bag" else "right")
    for r in results:
        ref = SEED_TABLE.get(r.name)
        if ref is None:
            continue
        t.add_row(r.name.removesuffix(".bag"), str(r.n), str(ref[0]), f"{r.lt:,}",
                  f"{r.seed_crop['Lt']:,}", f"{ref[2]:,}", f"{r.seed.ls:,}",
                  f"{r.seed_crop['Ls']:,}", f"{ref[3]:,}",
                  f"{100 * (r.seed.ls - ref[3]) / ref[3]:+.1f}", f"{r.seed.r_mean:.2f}",
                  f"{ref[1]:.2f}")
    return t


def _resync_table(results: list[StreamResult]) -> Any:
    from rich.table import Table

    t = Table(title="Partition resync: the receiver missed the last 2 maps (short) or the "
                    "second half (long); digest -> tile request -> reply (bytes)")
    for h in ("bag", "partition", "missed maps", "digest", "request", "reply", "total",
              "keyframe", "identical"):
        t.add_column(h, justify="left" if h in ("bag", "partition") else "right")
    for r in results:
        for kind, x in r.resync.items():
            if not x:
                continue
            t.add_row(r.name.removesuffix(".bag"), kind, str(x["missed"]), f"{x['digest']:,}",
                      f"{x['request']:,}", f"{x['reply']:,}",
                      f"{x['digest'] + x['request'] + x['reply']:,}", f"{x['keyframe']:,}",
                      "yes" if x["identical"] else "NO")
    return t


def run(args: argparse.Namespace) -> int:
    """Entry point of ``mrgs bench stream``."""
    from rich.console import Console

    from mrgs.cli.args import output_file

    output_file(args.json, "--json")

    bags = [Path(b) for b in args.bags] if args.bags else default_bags()
    cfg = StreamConfig(tile=args.tile, codecs=tuple(args.codec or ()),
                       keyframe_codecs=tuple(args.keyframe_codec or ()),
                       large_cells=args.large_cells, large_codecs=tuple(args.large_codec or ()))
    gated = DamPolicy(min_interval=args.gated_interval, min_changed_cells=args.gated_cells)
    console = Console(width=210)
    results = []
    for bag in bags:
        results.append(run_bag(bag, cfg, gated, max(1, args.repeat)))
    console.print(_table(results))
    if any(r.name in SEED_TABLE for r in results):
        console.print(_seed_table(results))
    console.print(_resync_table(results))
    if args.json:
        doc = {"bags": {r.name: r.to_json() for r in results},
               "total": {"Lt": sum(r.lt for r in results),
                         "seed_Ls": sum(r.seed.ls for r in results),
                         "mrgs_Ls": sum(r.mrgs.ls for r in results),
                         "gated_Ls": sum(r.gated.ls for r in results),
                         "seed_Tp_ms": round(sum(r.seed.tp_s for r in results) * 1e3, 3),
                         "mrgs_Tp_ms": round(sum(r.mrgs.tp_s for r in results) * 1e3, 3)},
               "config": {"tile": cfg.tile, "codecs": list(cfg.codecs),
                          "keyframe_codecs": list(cfg.keyframe_codecs),
                          "gated": {"min_interval": gated.min_interval,
                                    "min_changed_cells": gated.min_changed_cells}}}
        Path(args.json).write_text(json.dumps(doc, indent=2))
    ok = all(r.mrgs.identical and r.gated.identical
             and all(x.get("identical", True) for x in r.resync.values()) for r in results)
    return 0 if ok else 1


def register(sub: Any) -> None:
    """Add ``mrgs bench stream``."""
    p: argparse.ArgumentParser = sub.add_parser(
        "stream", help="map-stream bytes: seed scheme vs mrgs (Table 5.1)",
        description=__doc__.split("\n\n")[0] if __doc__ else None)
    p.add_argument("bags", nargs="*", metavar="BAG",
                   help="bags with /map and /tf (default: the 22 shared mapped bags)")
    p.add_argument("--json", metavar="PATH", help="write the results as JSON")
    p.add_argument("--repeat", type=int, default=5,
                   help="time each column this many times; T_p sums each map's least time")
    p.add_argument("--tile", type=int, default=StreamConfig.tile, help="tile edge in cells")
    p.add_argument("--codec", action="append", help="delta codec to try (repeatable)")
    p.add_argument("--keyframe-codec", action="append", help="keyframe codec (repeatable)")
    p.add_argument("--large-cells", type=int, default=StreamConfig.large_cells,
                   help="payloads of more cells use --large-codec (0: never; default: "
                        "%(default)s)")
    p.add_argument("--large-codec", action="append",
                   help="codec for large payloads (repeatable; default: mrgs-pack)")
    p.add_argument("--gated-interval", type=float, default=DamPolicy.min_interval,
                   help="gated column: dam min_interval in seconds")
    p.add_argument("--gated-cells", type=int, default=DamPolicy.min_changed_cells,
                   help="gated column: dam min_changed_cells")
    p.set_defaults(func=run)
