"""``mrgs mission``: a whole team of robot processes on this machine, and its report.

Each robot is a separate ``mrgs robot`` process with its own Zenoh session (peer mode,
explicit loopback endpoints, multicast scouting off), so the mission exercises the same
code and the same network stack as robots on separate computers.

A mission has *converged* when every fusing robot (distributed or central) has placed
every robot that produces maps, holds its final map version, and the complete maps of
any two fusing robots agree: acceptance index ≥ 0.98 after aligning them by the
transforms they report.
"""

from __future__ import annotations

import logging
import math
import shutil
import socket
import subprocess
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mrgs.datasets import bundled, bundled_dir, shared_data_dir
from mrgs.errors import ConfigError, DataError
from mrgs.node import launch
from mrgs.node.launch import TeamLauncher
from mrgs.status import RobotStatus, parse_tag, pose_from_dict

__all__ = [
    "DATASETS",
    "MissionConfig",
    "MissionReport",
    "RobotPlan",
    "clear_previous",
    "convergence",
    "idle_rates",
    "plan_mission",
    "pose_latencies",
    "update_latencies",
]

log = logging.getLogger(__name__)

#: Named datasets: name -> (folder relative to the shared data, bag stems). ``None``
#: folder = bundled in the package.
DATASETS: dict[str, tuple[str | None, tuple[str, ...]]] = {
    "isr_small": (None, tuple(f"isr_small__isr_small_gmapping__{i}" for i in (1, 2, 3))),
    "arena": (None, tuple(f"arena__arena_gmapping__{i}" for i in (1, 2))),
    **{
        f"isr_small-{m}": ("mrgs_multirobot/mapped_bags",
                           tuple(f"isr_small__isr_small_{m}__{i}" for i in (1, 2, 3)))
        for m in ("gmapping", "hector", "karto")
    },
    **{
        f"arena-{m}": ("mrgs_multirobot/mapped_bags",
                       tuple(f"arena__arena_{m}__{i}" for i in (1, 2)))
        for m in ("gmapping", "hector", "karto")
    },
}

AGREEMENT = 0.98


@dataclass(frozen=True)
class RobotPlan:
    """One robot process of a mission."""

    robot_id: str
    mode: str
    source: str | None
    run: tuple[int, int] | None = None


@dataclass(frozen=True)
class MissionConfig:
    """What ``mrgs mission`` was asked to do."""

    dataset: str = "isr_small"
    robots: int | None = None
    mode: str = "distributed"
    speed: float = 1.0
    out: Path = Path("mission")
    timeout: float = 120.0
    every: int = 25
    dashboard: bool = False
    port: int = 0
    method: str = "auto"
    #: Extra ``mrgs robot`` flags for every robot (the mission's dam and stream options).
    robot_args: tuple[str, ...] = ()


@dataclass
class MissionReport:
    """The outcome of a mission."""

    converged: bool
    robots: dict[str, dict[str, Any]] = field(default_factory=dict)
    latency_s: dict[str, float | None] = field(default_factory=dict)
    duration_s: float = 0.0
    reason: str = ""
    signal: str | None = None   # the signal that interrupted the mission
    replay_end_s: float | None = None   # seconds from the start to the last source's end
    pose_latency_s: dict[str, float | None] = field(default_factory=dict)
    traffic: dict[str, Any] = field(default_factory=dict)
    idle_s: float = 0.0

    def to_dict(self) -> dict[str, Any]:
        """The ``--json`` document."""
        return {"converged": self.converged, "robots": self.robots,
                "latency_s": self.latency_s, "pose_latency_s": self.pose_latency_s,
                "traffic": self.traffic, "idle_s": self.idle_s,
                "duration_s": self.duration_s, "reason": self.reason,
                "signal": self.signal, "replay_end_s": self.replay_end_s}


def _sources(dataset: str, robots: int | None, every: int) -> list[tuple[str, str, tuple[int, int]
                                                                         | None]]:
    """(robot id, source spec, run) for each map-producing robot of a dataset."""
    if dataset in DATASETS:
        folder, stems = DATASETS[dataset]
        if folder is None:
            base = bundled_dir() / "bags"
        else:
            root = shared_data_dir()
            if root is None:
                raise ConfigError(f"dataset {dataset!r} needs the shared data folder "
                                  "(set MRGS_DATA)")
            base = root / folder
        paths = [base / f"{s}.bag" for s in stems]
        missing = [str(p) for p in paths if not p.exists()]
        if missing:
            raise ConfigError(f"dataset {dataset!r} is missing files: {missing}")
        n = len(paths) if robots is None else robots
        if not 1 <= n <= len(paths):
            raise ConfigError(f"dataset {dataset!r} has {len(paths)} robots; asked for {n}")
        prefix = dataset.split("-", maxsplit=1)[0]
        return [(f"{prefix}{i + 1}", str(p), None) for i, p in enumerate(paths[:n])]
    path = Path(dataset)
    if dataset.endswith(".gz") and not path.exists():
        path = bundled(dataset)
    if not path.exists():
        raise ConfigError(f"unknown dataset {dataset!r}: use one of {sorted(DATASETS)} or a "
                          "path to a CARMEN log or a folder of bags")
    if path.is_dir():
        bags = sorted(p for p in path.iterdir() if p.suffix in {".bag", ".db3", ".mcap"})
        if not bags:
            raise ConfigError(f"no bags in {path}")
        if robots is not None and robots > len(bags):
            raise ConfigError(f"{path} holds {len(bags)} bags; asked for {robots} robots")
        bags = bags[: robots or len(bags)]
        return [(f"robot{i + 1}", str(p), None) for i, p in enumerate(bags)]
    n = robots or 3
    return [(f"robot{i + 1}", f"log:{path}", (i, n)) for i in range(n)]


def plan_mission(cfg: MissionConfig) -> list[RobotPlan]:
    """The robot processes of a mission.

    ``distributed``: every robot maps and fuses. ``central``: every robot is a mapper,
    plus one central robot that fuses. ``mixed``: robots alternate distributed and
    mapper (the first is distributed), plus one central robot (seed Fig. 4.3c).

    Raises:
        ConfigError: Unknown mode or dataset.
    """
    if cfg.mode not in {"distributed", "central", "mixed"}:
        raise ConfigError(f"unknown mission mode {cfg.mode!r}: distributed, central or mixed")
    if cfg.robots is not None and cfg.robots < 1:
        raise ConfigError(f"a mission needs at least one robot, asked for {cfg.robots}")
    plans = []
    for i, (rid, src, run) in enumerate(_sources(cfg.dataset, cfg.robots, cfg.every)):
        if cfg.mode == "distributed":
            mode = "distributed"
        elif cfg.mode == "central":
            mode = "mapper"
        else:
            mode = "distributed" if i % 2 == 0 else "mapper"
        plans.append(RobotPlan(rid, mode, src, run))
    if cfg.mode in {"central", "mixed"}:
        plans.append(RobotPlan("central", "central", None))
    return plans


def _free_ports(n: int) -> list[int]:
    socks = []
    try:
        for _ in range(n):
            s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
            s.bind(("127.0.0.1", 0))
            socks.append(s)
        return [s.getsockname()[1] for s in socks]
    finally:
        for s in socks:
            s.close()


def clear_previous(out: Path, robots: Sequence[str]) -> list[str]:
    """Forget what an earlier mission left in ``out`` for ``robots``: each robot's
    ``status.json`` and stored maps (``state/maps``), which a robot started there would
    resume and a mission would read as its own robots' progress. The epoch counter is
    kept (a new epoch each start, as for a restart). Returns the robots cleared."""
    cleared = []
    for robot in robots:
        folder = out / robot
        status, maps = folder / "status.json", folder / "state" / "maps"
        if status.exists() or maps.exists():
            status.unlink(missing_ok=True)
            shutil.rmtree(maps, ignore_errors=True)
            cleared.append(robot)
    if cleared:
        log.info("cleared an earlier mission's state of %s in %s", ", ".join(cleared), out)
    return cleared


def robot_argv(plan: RobotPlan, cfg: MissionConfig, team: str, key_file: Path, port: int,
               connect: Sequence[int]) -> list[str]:
    """The command line of one robot process."""
    extra = ["--every", str(cfg.every), "--method", cfg.method]
    if plan.run is not None:
        extra += ["--run", f"{plan.run[0]}/{plan.run[1]}"]
    extra += list(cfg.robot_args)
    return launch.robot_argv(team, launch.RobotSpec(
        plan.robot_id, cfg.out / plan.robot_id, key_file, plan.mode, plan.source,
        listen=[f"tcp/127.0.0.1:{port}"], connect=[f"tcp/127.0.0.1:{p}" for p in connect],
        speed=cfg.speed, extra=extra))


def convergence(statuses: dict[str, RobotStatus], plans: Sequence[RobotPlan],
                check_maps: bool = True) -> tuple[bool, str]:
    """Whether the team has converged, and if not, why."""
    producers = [p.robot_id for p in plans if p.mode != "central"]
    fusers = [p.robot_id for p in plans if p.mode != "mapper"]
    for p in plans:
        st = statuses.get(p.robot_id)
        if st is None:
            return False, f"{p.robot_id} has not reported yet"
        if p.source is not None and not st.source_done:
            return False, f"{p.robot_id} is still replaying"
    final = {r: statuses[r].map_version for r in producers}
    for r in fusers:
        c = statuses[r].complete
        if c is None:
            return False, f"{r} has no complete map yet"
        missing = [q for q in producers if q not in c.placed]
        if missing:
            return False, f"{r} has not placed {', '.join(missing)}"
        stale = [q for q in producers if c.included.get(q) != final[q]
                 or c.included_epochs.get(q, statuses[q].epoch) != statuses[q].epoch]
        if stale:
            return False, f"{r} has not merged the last map of {', '.join(stale)}"
    if check_maps and len(fusers) > 1:
        ok, why = maps_agree(statuses, fusers)
        if not ok:
            return False, why
    return True, ""


def maps_agree(statuses: dict[str, RobotStatus], fusers: Sequence[str],
               out: Path | None = None) -> tuple[bool, str]:
    """Acceptance index ≥ :data:`AGREEMENT` between every two fusing robots' complete maps.

    Robot ``r``'s complete map is compared with the complete map the first fusing robot
    would show in ``r``'s frame: the robots' local maps (``<out>/<r>/maps/``) rendered
    with the first robot's transforms, carried into ``r``'s frame by the transform ``r``
    reports for the first robot. Both are rendered from the same originals into the same
    frame, so the comparison measures disagreement in placement, not resampling noise.
    """
    from mrgs.complete.mosaic import render_mosaic
    from mrgs.fusion import score
    from mrgs.io.mapfile import load_map

    first = fusers[0]
    ca = statuses[first].complete
    assert ca is not None
    for r in fusers[1:]:
        cb = statuses[r].complete
        if cb is None or not cb.path or not Path(cb.path).exists():
            return False, f"{r} has not written its complete map yet"
        if first not in cb.transforms:
            return False, f"{r} has not placed {first}"
        folder = Path(cb.path).parent / "maps"
        robots = sorted(ca.transforms)
        try:
            grids = [load_map(folder / f"{q}.yaml") for q in robots]
        except DataError as exc:
            return False, f"{r}'s local maps are not all written yet ({exc})"
        to_r = pose_from_dict(cb.transforms[first])
        view = render_mosaic(grids, [to_r @ pose_from_dict(ca.transforms[q]) for q in robots],
                             resolution=grids[0].resolution)
        acceptance, _ = score(load_map(cb.path), view, _identity())
        if acceptance < AGREEMENT:
            return False, (f"complete maps of {first} and {r} agree only "
                           f"{acceptance:.3f} < {AGREEMENT}")
    return True, ""


def _identity() -> Any:
    from mrgs.geometry import Pose2

    return Pose2()


def update_latencies(statuses: dict[str, RobotStatus], plans: Sequence[RobotPlan]
                     ) -> list[float]:
    """Seconds from each map version's publication to its inclusion in each teammate's map.

    A version counts as included when the teammate first merged that version or a newer
    one of the same robot (versions are ``(epoch, version)``: epochs only grow).
    """
    fusers = [p.robot_id for p in plans if p.mode != "mapper"]
    out: list[float] = []
    for sender, st in statuses.items():
        for v_str, t_pub in st.published.items():
            v = parse_tag(v_str)
            for r in fusers:
                if r == sender or r not in statuses:
                    continue
                times = statuses[r].included_at.get(sender, {})
                later = [t for vv, t in times.items() if parse_tag(vv) >= v]
                if later:
                    out.append(max(0.0, min(later) - t_pub))
    return out


def pose_latencies(statuses: dict[str, RobotStatus]) -> list[float]:
    """Seconds from each teammate pose at its source to its arrival, over all robots."""
    return [v for st in statuses.values() for v in st.pose_latency]


def idle_rates(before: dict[str, RobotStatus], after: dict[str, RobotStatus]
               ) -> dict[str, float | None]:
    """Bytes per second each robot sent between two statuses (``None``: not both known)."""
    out: dict[str, float | None] = {}
    for robot, b in before.items():
        a = after.get(robot)
        dt = None if a is None else a.time - b.time
        out[robot] = None if a is None or not dt or dt <= 0 else (
            (a.bytes_sent - b.bytes_sent) / dt)
    return out


def _summary(values: Sequence[float]) -> dict[str, float | None]:
    return {"p50": percentile(values, 50), "p95": percentile(values, 95),
            "max": max(values) if values else None, "n": float(len(values))}


def _traffic(robots: dict[str, dict[str, Any]]) -> dict[str, Any]:
    """Team totals: every channel sent against the seed's crop+LZ4 bytes of the same maps."""
    rows = [r for r in robots.values() if r.get("reported", True)]
    sent = sum(r["bytes_sent"] for r in rows)
    seed = sum(r["map_bytes_seed_lz4"] for r in rows)
    channels: dict[str, int] = {}
    for r in rows:
        for c, n in r["bytes_sent_by_channel"].items():
            channels[c] = channels.get(c, 0) + n
    return {"bytes_sent": sent, "map_bytes_seed_lz4": seed,
            "seed_over_sent": _ratio(seed, sent), "bytes_sent_by_channel": channels,
            "overhead_bytes": sum(r["overhead_bytes"] for r in rows)}


def percentile(values: Sequence[float], q: float) -> float | None:
    """The q-th percentile (nearest rank), or None when empty."""
    if not values:
        return None
    s = sorted(values)
    k = max(0, min(len(s) - 1, math.ceil(q / 100 * len(s)) - 1))
    return s[k]


class Mission:
    """Launch, watch and stop a team of robot processes (a :class:`TeamLauncher`)."""

    def __init__(self, cfg: MissionConfig) -> None:
        self.cfg = cfg
        self.plans = plan_mission(cfg)
        self.launcher = TeamLauncher(cfg.out, prefix="mission")
        self.team = self.launcher.team
        self.ports: dict[str, int] = {}

    @property
    def procs(self) -> dict[str, subprocess.Popen[bytes]]:
        """The robot processes by robot id."""
        return self.launcher.procs

    def start(self) -> None:
        """Write the team key and start every robot process (a fresh mission: what an
        earlier one left in the folder is cleared, :func:`clear_previous`)."""
        clear_previous(self.cfg.out, [p.robot_id for p in self.plans])
        key_file = self.launcher.key()
        from mrgs.codec.warm import warm_codecs

        warm_codecs()  # one compilation into the on-disk cache, not one per robot at once
        ports = _free_ports(len(self.plans))
        for i, plan in enumerate(self.plans):
            self.ports[plan.robot_id] = ports[i]
            self.launcher.start(plan.robot_id, robot_argv(
                plan, self.cfg, self.team, key_file, ports[i], ports[:i]))

    def dead(self) -> list[str]:
        """Robots whose process has exited."""
        return self.launcher.dead()

    def stop(self, timeout: float = 10.0) -> None:
        """Ask every robot to stop (SIGTERM), then kill what remains after ``timeout`` s."""
        self.launcher.stop(timeout)

    def statuses(self) -> dict[str, RobotStatus]:
        """The latest status of every robot."""
        return self.launcher.statuses([p.robot_id for p in self.plans])

    def report(self, converged: bool, reason: str, duration: float,
               idle: tuple[dict[str, RobotStatus], dict[str, RobotStatus]] | None = None
               ) -> MissionReport:
        """Build the report from the robots' final statuses.

        Args:
            idle: Statuses at convergence and at the end of the idle time, if any.
        """
        statuses = self.statuses()
        lat = update_latencies(statuses, self.plans)
        rates = {} if idle is None else idle_rates(*idle)
        robots: dict[str, dict[str, Any]] = {}
        for plan in self.plans:
            st = statuses.get(plan.robot_id)
            if st is None:
                robots[plan.robot_id] = {"mode": plan.mode, "reported": False}
                continue
            c = st.complete
            acc = sum(1 for f in st.fusion if f.accepted)
            robots[plan.robot_id] = {
                "mode": plan.mode,
                "bytes_sent": st.bytes_sent,
                "bytes_received": st.bytes_received,
                "map_bytes_raw": st.compression.raw_bytes,
                "map_bytes_seed_lz4": st.compression.seed_bytes,
                "map_bytes_sent": st.compression.sent_bytes,
                "bytes_sent_by_channel": dict(st.bytes_sent_by_channel),
                "overhead_bytes": st.overhead_bytes,
                "idle_bytes_per_s": rates.get(plan.robot_id),
                "saving_vs_raw": _ratio(st.compression.raw_bytes, st.compression.sent_bytes),
                "saving_vs_seed": _ratio(st.compression.seed_bytes, st.compression.sent_bytes),
                "fusions": st.fusions_total,
                "alignments": dict(st.alignments),
                "fusions_accepted": acc,
                "fusions_rejected": len(st.fusion) - acc,
                "rejected_messages": dict(st.rejected),
                "placed": [] if c is None else sorted(c.placed),
                "unplaced": [] if c is None else sorted(c.unplaced),
                "complete_map": "" if c is None else c.path,
                "map_version": st.map_version,
            }
        idle_s = 0.0 if idle is None else _span(idle)
        return MissionReport(converged, robots, _summary(lat), duration, reason,
                             pose_latency_s=_summary(pose_latencies(statuses)),
                             traffic=_traffic(robots), idle_s=idle_s)


def _span(idle: tuple[dict[str, RobotStatus], dict[str, RobotStatus]]) -> float:
    spans = [idle[1][r].time - b.time for r, b in idle[0].items() if r in idle[1]]
    return min(spans) if spans else 0.0


def _ratio(a: int, b: int) -> float | None:
    return None if b <= 0 else a / b
