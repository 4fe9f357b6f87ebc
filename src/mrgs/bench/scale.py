"""``mrgs bench scale``: teams of 8 to 64 real robot nodes in one process, cost against n.

For each team size n, one corrected CARMEN log (default: Freiburg 079, 4,791 scans) is
split into n disjoint, contiguous robot runs (:func:`mrgs.mapping.runs.split_runs`, each
in its own frame). Each run feeds one real :class:`~mrgs.node.robot.RobotNode` in
``distributed`` mode (it maps, publishes and fuses; with ``--fusers K`` only the first K
do, the others are mappers) through the known-pose mapper, a map
every ``every`` scans; the nodes talk over one in-memory hub
(:class:`~mrgs.transport.MemoryHub`) with the real dam, wire, codecs, signatures, merge
tree, tracker and aligner. Every robot publishes every map (``DamPolicy.every_map``).

Two phases. **Start-up**: every robot publishes its first map at once, and the team
forms: it ends when every robot has placed every robot, or, if some cannot be placed,
when every robot holds every first map and the team agrees on its components
(:func:`agreed_components`) or every fusion thread is idle. **Steady state**:
the rest of each run is replayed, paced to last ``--replay-s`` seconds whatever n (so
the team publishes its ``n × (maps - 1)`` further updates in about the same time; a
fusion thread that falls behind merges only the newest map of each robot). The team has
converged as a mission has (:func:`mrgs.node.mission.convergence`: every robot placed
every robot, merged every final map, and all complete maps agree).

Measured per n (U = map updates the team published; bytes: means over robots; merge
work: means over fusing robots, see ``--fusers``):

* ``bytes_per_update``: bytes a robot sent (every channel) per map update it published;
  ``bytes_received_per_update``: bytes a fusing robot received per teammate update;
* ``global_alignments_per_update`` / ``trackings_per_update``: global alignments
  (searches) and trackings (ICP + verification of a known transform) a robot's merge
  tree ran, per team map update; ``team_…``: the whole team's, per map update (n times
  the per-robot figure: exact when every robot fuses, an estimate with ``--fusers``);
* at start-up (``startup``): global alignments and trackings per robot to form the team;
* the same after start-up (``steady``): from the end of start-up to convergence (the
  quiet-time refresh included), per map update published in that time;
* ``converged`` and ``wall_s`` (start to convergence; inflated by the machine's load);
* ``spread``: whether the complete maps are the same map, not only alike
  (:func:`mrgs.bench.spread.placement_spread`: placements that differ from the first
  robot's). With ``--json PATH``, ``PATH.n<N>.statuses.json`` keeps each robot's complete
  map, fusion decisions and shared-alignment counters.
"""

from __future__ import annotations

import argparse
import json
import math
import secrets
import shutil
import tempfile
import threading
import time
from collections.abc import Iterator
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from mrgs.bench.spread import placement_spread
from mrgs.errors import ConfigError

__all__ = ["LOGS", "ScaleConfig", "Tally", "agreed_components", "register", "run_team", "tally"]

#: Corrected logs of the shared collection (name -> relative path).
LOGS: dict[str, str] = {
    "fr079": "fr079/freiburg-079-corrected.log.gz",
    "intel": "intel/intel-corrected.log",
    "aces": "aces/aces-corrected.log",
}


@dataclass(frozen=True)
class ScaleConfig:
    """How each team runs."""

    log: Path
    maps: int = 3              # maps each robot publishes (sets ``every``)
    every: int | None = None   # scans per map (overrides ``maps``)
    resolution: float = 0.1
    replay_s: float = 20.0     # wall seconds each robot's replay lasts
    timeout: float = 900.0
    poll: float = 2.0
    fusers: int | None = None  # robots that fuse (the first ones); None: every robot
    share_deadline: float | None = None  # the nodes' (0: no shared alignments); None: default
    out: Path | None = None    # robots' output folders (None: a temporary one, maps only)
    progress: float = 30.0     # seconds between progress lines (0: none)
    statuses: Path | None = None  # where to write the final statuses (n<N> in the name)


@dataclass(frozen=True)
class Tally:
    """The team's counters at one moment (sums over robots)."""

    updates: int
    bytes_sent: int
    bytes_received: int
    alignments: int
    trackings: int


def work(st: Any) -> tuple[int, int]:
    """(global searches, trackings) one robot ran.

    With shared alignments the status counts them in ``alignments`` (``global``: searches
    run here; ``tracked``: every tracking, a teammate's alignment checked here included);
    otherwise the merge tree's counters (``fusions_total``, ``trackings_total``).
    """
    counts = getattr(st, "alignments", None) or {}
    if "global" in counts or "tracked" in counts:
        return int(counts.get("global", 0)), int(counts.get("tracked", 0))
    return st.fusions_total, st.trackings_total


def tally(statuses: dict[str, Any]) -> Tally:
    """Sum the counters of :class:`~mrgs.status.RobotStatus` values."""
    sts = list(statuses.values())
    done = [work(s) for s in sts]
    return Tally(sum(s.map_version or 0 for s in sts), sum(s.bytes_sent for s in sts),
                 sum(s.bytes_received for s in sts), sum(w[0] for w in done),
                 sum(w[1] for w in done))


class GatedRun:
    """One robot's run as a source: the first map at once, then, once ``gate`` opens, the
    rest paced so that it lasts ``replay_s`` wall seconds (poses stamped when replayed)."""

    def __init__(self, source: Any, gate: threading.Event, abort: threading.Event,
                 span: float, replay_s: float) -> None:
        self.source, self.gate, self.abort = source, gate, abort
        self.speed = span / replay_s if replay_s > 0 else 0.0

    def __iter__(self) -> Iterator[Any]:
        from mrgs.node.sources import SourceMap, SourcePose

        items = iter(self.source)
        for item in items:
            yield item
            if isinstance(item, SourceMap):
                break
        while not self.gate.wait(0.2):
            if self.abort.is_set():
                return
        t0, wall0 = None, time.monotonic()
        for item in items:
            t0 = item.stamp if t0 is None else t0
            if self.speed > 0:
                delay = wall0 + (item.stamp - t0) / self.speed - time.monotonic()
                if delay > 0 and self.abort.wait(delay):
                    return
            yield SourcePose(time.time(), item.pose) if isinstance(item, SourcePose) else item


def _read(log: Path) -> Any:
    from mrgs.io.carmen import read_scans

    return read_scans(log)


def _nodes(scans: Any, n: int, cfg: ScaleConfig, folder: Path, gate: threading.Event,
           abort: threading.Event) -> tuple[list[Any], dict[str, Any]]:
    """The n robot nodes over one hub, and what was run."""
    from mrgs.dam import DamPolicy
    from mrgs.mapping.runs import split_runs
    from mrgs.node.robot import NodeConfig, RobotNode
    from mrgs.node.sources import ScansSource
    from mrgs.transport import MemoryHub

    runs = split_runs(scans, n, names=[f"r{i:02d}" for i in range(n)])
    every = cfg.every or max(1, math.ceil(min(len(r.scans) for r in runs) / cfg.maps))
    hub, key = MemoryHub(), secrets.token_bytes(32)
    nodes = []
    fusers = n if cfg.fusers is None else min(n, cfg.fusers)
    if fusers < n and _shares(cfg):
        raise ConfigError("--fusers measures one robot's own work: use it with "
                          "--share-deadline 0 (shared alignments divide work across fusers)")
    for i, r in enumerate(runs):
        mode = "distributed" if i < fusers else "mapper"
        nc = NodeConfig(robot_id=r.name, team="scale", key=key, mode=mode,
                        out=folder / r.name, status_file=cfg.out is not None, speed=0.0,
                        dam=DamPolicy.every_map(),
                        write_interval=2.0, **_sharing(cfg))
        first = float(r.scans.stamps[min(every, len(r.scans)) - 1])
        span = float(r.scans.stamps[-1]) - first
        src = GatedRun(ScansSource(r.scans, every, cfg.resolution, f"{r.name}/map"),
                       gate, abort, span, cfg.replay_s)
        nodes.append(RobotNode(nc, hub.connect(r.name), src))
    info = {"every": every, "scans_per_robot": min(len(r.scans) for r in runs),
            "resolution": cfg.resolution, "replay_s": cfg.replay_s, "maps": cfg.maps,
            "fusers": fusers, "share_deadline": cfg.share_deadline}
    return nodes, info


def _sharing(cfg: ScaleConfig) -> dict[str, Any]:
    """The node option for shared alignments, if asked for (and the node has it)."""
    from dataclasses import fields

    from mrgs.node.config import NodeConfig

    if cfg.share_deadline is None:
        return {}
    if "share_deadline" not in {f.name for f in fields(NodeConfig)}:
        raise ConfigError("--share-deadline: this robot node has no shared alignments")
    return {"share_deadline": cfg.share_deadline}


def _shares(cfg: ScaleConfig) -> bool:
    """Whether the nodes will share alignments."""
    from mrgs.node.config import NodeConfig

    default = getattr(NodeConfig("x", "t", b"k"), "share_deadline", 0.0)
    deadline = default if cfg.share_deadline is None else cfg.share_deadline
    return bool(deadline and deadline > 0)


def _formed(nodes: list[Any], statuses: dict[str, Any]) -> bool:
    """Start-up is over: every fusing robot holds every robot's first map and either
    placed every robot, or has nothing left to fuse, or the fusers agree on who is
    placed with whom (:func:`agreed_components`) with no pair left waiting for a
    teammate's search."""
    robots = set(statuses)
    fusers = [nd for nd in nodes if nd.worker is not None]
    sts = {nd.cfg.robot_id: statuses[nd.cfg.robot_id] for nd in fusers}
    if all(s.complete is not None and robots <= set(s.complete.placed) for s in sts.values()):
        return True
    if not all(robots <= set(s.versions_held) for s in sts.values()):
        return False
    if all(nd.worker.idle() for nd in fusers):
        return True
    return not any(nd.worker.waiting() for nd in fusers) and agreed_components(sts, robots)


def agreed_components(statuses: dict[str, Any], robots: set[str]) -> bool:
    """Whether the fusing robots' complete maps were each built with every robot's map
    (placed or not) and partition the team the same way: each robot's map places exactly
    the robots whose maps place it.

    A robot whose first map aligns with nobody's (on Freiburg 079 split 64 ways, r21 and
    r61) can never be placed at start-up, and 64 fusion threads are almost never idle
    all at once; the team has still formed once it agrees on its components."""
    placed: dict[str, frozenset[str]] = {}
    for r, s in statuses.items():
        c = s.complete
        if c is None or not robots <= set(c.placed) | set(c.unplaced) or r not in c.placed:
            return False
        placed[r] = frozenset(c.placed)
    return all(placed.get(o, mine) == mine for mine in placed.values() for o in mine)


def _watch(nodes: list[Any], cfg: ScaleConfig, gate: threading.Event, t0: float
           ) -> tuple[bool, str, dict[str, Any], Tally | None, dict[str, float]]:
    """Open ``gate`` when start-up is over; poll until converged or timed out:
    (converged, reason, statuses, start-up tally, moments)."""
    from mrgs.node.mission import RobotPlan, convergence

    plans = [RobotPlan(n.cfg.robot_id, n.cfg.mode, "scans") for n in nodes]
    startup: Tally | None = None
    moments: dict[str, float] = {}
    wait = threading.Event()
    said = 0.0
    while True:
        statuses = {n.cfg.robot_id: n.status() for n in nodes}
        now = time.monotonic() - t0
        if cfg.progress > 0 and now - said >= cfg.progress:
            said = now
            print(progress_line(now, statuses), flush=True)
        if startup is None and _formed(nodes, statuses):
            startup, moments["startup_s"] = tally(statuses), now
            gate.set()
        if "replay_end_s" not in moments and gate.is_set() and all(
                s.source_done for s in statuses.values()):
            moments["replay_end_s"] = now
        ok, why = convergence(statuses, plans)
        if (ok and gate.is_set()) or now > cfg.timeout:
            return ok, why, statuses, startup, moments
        wait.wait(max(cfg.poll, len(nodes) / 16))   # a status of every robot is not free


def progress_line(now: float, statuses: dict[str, Any]) -> str:
    """One line on a running team: time, robots placed, maps and merge work so far."""
    t = tally(statuses)
    placed = [len(s.complete.placed) if s.complete is not None else 0
              for s in statuses.values()]
    n = len(statuses)
    done = sum(p == n for p in placed)
    return (f"  {now:6.0f} s: {done}/{n} robots place all (fewest placed {min(placed)}), "
            f"{t.updates} maps, {t.alignments} searches, {t.trackings} trackings")


def _per(a: float, b: float) -> float | None:
    return a / b if b > 0 else None


def _figures(n: int, fusers: int, statuses: dict[str, Any], startup: Tally | None
             ) -> dict[str, Any]:
    """Per-update figures from the final statuses (see the module docstring).

    Merge work is per fusing robot; the team's is ``n`` times that (measured exactly when
    every robot fuses; when only some do, an estimate: without shared alignments every
    robot's tree does the same work on the same maps)."""
    end = tally(statuses)
    sts = list(statuses.values())
    own = [_per(s.bytes_sent, s.map_version or 0) for s in sts]
    recv = [_per(s.bytes_received, end.updates - (s.map_version or 0)) for s in sts
            if s.mode != "mapper"]   # a mapper subscribes to no teammate's map
    out: dict[str, Any] = {
        "updates": end.updates,
        "bytes_per_update": _mean(own),
        "bytes_received_per_update": _mean(recv),
        "team_bytes_per_update": _per(end.bytes_sent, end.updates),
        "global_alignments_per_update": _per(end.alignments / fusers, end.updates),
        "trackings_per_update": _per(end.trackings / fusers, end.updates),
        "team_global_alignments_per_update": _per(end.alignments * n / fusers, end.updates),
        "team_trackings_per_update": _per(end.trackings * n / fusers, end.updates),
        "global_alignments": end.alignments, "trackings": end.trackings,
        "alignment_counts": _counts(sts),
        "log2_n": math.log2(n),
    }
    if startup is not None:
        out["startup"] = {"updates": startup.updates,
                          "global_alignments_per_robot": startup.alignments / fusers,
                          "trackings_per_robot": startup.trackings / fusers,
                          "bytes_sent_per_robot": startup.bytes_sent / n}
        du = end.updates - startup.updates
        da, dt = end.alignments - startup.alignments, end.trackings - startup.trackings
        out["steady"] = {
            "updates": du,
            "global_alignments_per_update": _per(da / fusers, du),
            "trackings_per_update": _per(dt / fusers, du),
            "team_global_alignments_per_update": _per(da * n / fusers, du),
            "team_trackings_per_update": _per(dt * n / fusers, du),
            "team_bytes_per_update": _per(end.bytes_sent - startup.bytes_sent, du),
        }
    return out


def _counts(sts: list[Any]) -> dict[str, int]:
    """The shared-alignment counters summed over the team (searches run here, fallbacks
    after the patience, speculative searches, teammates' results verified, ...)."""
    total: dict[str, int] = {}
    for s in sts:
        for k, v in (getattr(s, "alignments", None) or {}).items():
            total[k] = total.get(k, 0) + int(v)
    return dict(sorted(total.items()))


def _mean(values: list[float | None]) -> float | None:
    vals = [v for v in values if v is not None]
    return sum(vals) / len(vals) if vals else None


def run_team(scans: Any, n: int, cfg: ScaleConfig) -> dict[str, Any]:
    """Run one team of ``n`` robots until it converges or times out; its figures."""
    temp = tempfile.mkdtemp(prefix="mrgs-scale-") if cfg.out is None else None
    folder = (Path(temp) if temp is not None else cfg.out or Path()) / f"n{n}"
    shutil.rmtree(folder, ignore_errors=True)
    gate, abort = threading.Event(), threading.Event()
    nodes, info = _nodes(scans, n, cfg, folder, gate, abort)
    threads = [threading.Thread(target=nd.run, name=f"robot-{nd.cfg.robot_id}", daemon=True)
               for nd in nodes]
    t0 = time.monotonic()
    for t in threads:
        t.start()
    try:
        ok, why, statuses, startup, moments = _watch(nodes, cfg, gate, t0)
        wall = time.monotonic() - t0
    finally:
        abort.set()
        for nd in nodes:
            nd.stop(grace=1.0)
        for t in threads:
            t.join(30)
        for nd in nodes:   # a robot leaves its fusion thread to finish (a daemon); the
            if nd.worker is not None:   # interpreter must not exit under it (an abort)
                nd.worker.stop(timeout=120.0)
        if temp is not None:
            shutil.rmtree(temp, ignore_errors=True)
    fusers = [nd.cfg.robot_id for nd in nodes if nd.worker is not None]
    if cfg.statuses is not None:   # what each robot placed, and how it decided
        _write_statuses(cfg.statuses.with_name(f"{cfg.statuses.stem}.n{n}.json"), statuses)
    return {"n": n, "converged": ok, "reason": why, "wall_s": wall, **moments, **info,
            **_figures(n, info["fusers"], statuses, startup),
            "spread": placement_spread(statuses, fusers)}


def _write_statuses(path: Path, statuses: dict[str, Any]) -> None:
    """Each robot's complete map, fusion decisions and shared-alignment counters."""
    doc = {r: {"complete": None if s.complete is None else asdict(s.complete),
               "fusion": [asdict(f) for f in s.fusion], "alignments": s.alignments,
               "versions_held": s.versions_held}
           for r, s in sorted(statuses.items())}
    path.write_text(json.dumps(doc))


def _path(name: str) -> Path:
    from mrgs.datasets import named_log

    return named_log(name, LOGS)


def register(sub: Any) -> None:
    """Add ``mrgs bench scale``."""
    p: argparse.ArgumentParser = sub.add_parser(
        "scale", help="8 to 64 robot nodes in one process over the in-memory hub: cost "
                      "per map update against n",
        description=__doc__.splitlines()[0] if __doc__ else None,
    )
    p.add_argument("--robots", default="8,16,32,64", help="team sizes, comma-separated")
    p.add_argument("--log", default="fr079", help=f"log name ({', '.join(LOGS)}) or path")
    p.add_argument("--maps", type=int, default=3, help="maps each robot publishes")
    p.add_argument("--every", type=int, help="scans per map (overrides --maps)")
    p.add_argument("--resolution", type=float, default=0.1, help="map resolution (m)")
    p.add_argument("--replay-s", type=float, default=20.0,
                   help="wall seconds each robot's replay lasts (0: as fast as possible)")
    p.add_argument("--timeout", type=float, default=900.0, help="seconds per team")
    p.add_argument("--share-deadline", type=float,
                   help="the nodes' shared-alignment deadline in s (0: every robot searches "
                        "itself; default: the node's)")
    p.add_argument("--fusers", type=int,
                   help="only the first K robots fuse, the others only map (default: all; "
                        "needs --share-deadline 0)")
    p.add_argument("--out", type=Path,
                   help="robots' output folders, status.json included (default: a "
                        "temporary folder with the maps the convergence check reads, and no "
                        "status.json: every robot rewrites it at the pose rate, which costs "
                        "a large team's CPU)")
    p.add_argument("--json", type=Path, help="write the results as JSON")
    p.add_argument("--plot", type=Path, help="write a plot of cost against n (PNG)")
    p.set_defaults(func=_run)


def _sizes(spec: str) -> list[int]:
    try:
        sizes = [int(s) for s in spec.split(",") if s.strip()]
    except ValueError:
        raise ConfigError(f"--robots must be comma-separated integers, got {spec!r}") from None
    if not sizes or min(sizes) < 2:
        raise ConfigError(f"--robots needs team sizes >= 2, got {spec!r}")
    return sizes


def _run(args: argparse.Namespace) -> int:
    from rich.console import Console

    from mrgs.bench.scale_report import plot, table

    sizes = _sizes(args.robots)
    cfg = ScaleConfig(_path(args.log), args.maps, args.every, args.resolution, args.replay_s,
                      args.timeout, out=args.out, fusers=args.fusers,
                      share_deadline=args.share_deadline,
                      statuses=None if args.json is None else args.json.with_suffix(
                          ".statuses.json"))
    console = Console(width=200)
    scans = _read(cfg.log)
    rows = {}
    for n in sizes:
        console.print(f"team of {n} robots ...")
        rows[n] = run_team(scans, n, cfg)
        if args.json:   # written after every team: a long run keeps what it measured
            _write(args.json, cfg, rows)
    console.print(table(rows, cfg.log.name))
    if args.plot:
        plot(rows, args.plot)
    return 0 if all(r["converged"] for r in rows.values()) else 1


def _write(path: Path, cfg: ScaleConfig, rows: dict[int, dict[str, Any]]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    doc = {"log": str(cfg.log), "robots": {str(n): r for n, r in rows.items()}}
    path.write_text(json.dumps(doc, indent=2))
