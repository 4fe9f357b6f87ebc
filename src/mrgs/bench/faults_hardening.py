"""Hardening scenarios of ``mrgs bench faults``: a clock set back, an unsigned flood, a soak.

Each runs three ``mrgs robot`` processes in network namespaces, as the other fault
scenarios (:mod:`mrgs.bench.faults`), and checks that the team converges, that nothing
an unsigned sender did left state in any robot, and that memory stays flat:

- ``clock-back``: ``kill -9`` of one robot, restarted with the same ``--out`` and its
  wall clock ten years back (``time.time`` shifted in the process). Its epoch must
  still grow (the counter in its state folder), its teammates must take its new
  messages (no ``stale_epoch``), and it must hold its teammates' maps again at once.
- ``flood``: while the robots replay, a raw Zenoh session publishes at least 10,000
  messages under at least 100 invented robot names (random bytes, and well-formed
  messages signed with another key) on every channel, and declares a liveliness token
  per name. No invented name may appear anywhere in any robot's status.
- ``soak``: every robot replays its bag in a loop (``loop<N>:`` sources) for
  ``--soak-minutes`` (30 by default) at the bench's speed; every robot's RSS and
  ``status.json`` size are sampled throughout. "Flat" compares the last quarter's
  median with the third quarter's (the first half is warm-up: maps grow and the
  status's bounded tables fill); the status must also stay under
  :data:`STATUS_BOUND` throughout.
"""

from __future__ import annotations

import json
import math
import statistics
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Sequence
from typing import Any

from mrgs.bench.faults import (
    ROBOTS,
    FaultResult,
    FaultRunError,
    Team,
    _converge,
    bag,
    kill_placed,
    restart_until_new_epoch,
    star,
)
from mrgs.netlab import NetLab

__all__ = ["RUNNERS", "SCENARIOS", "flood_main", "rss_kb"]

SCENARIOS: tuple[str, ...] = ("clock-back", "flood", "soak")
GHOST = "ghost"
CLOCK_BACK_S = -10 * 365 * 86400.0
#: Growth of the last quarter's median over the third quarter's still called flat.
FLAT = 1.15
#: Largest ``status.json`` a robot may write (its tables are bounded).
STATUS_BOUND = 512 << 10
_WRAP_CLOCK = ("import sys, time; off = float(sys.argv.pop(1)); real = time.time; "
               "time.time = lambda: real() + off; "
               "from mrgs.cli.main import main; sys.exit(main(sys.argv[1:]))")
_FLOOD = ("import sys; from mrgs.bench.faults_hardening import flood_main; "
          "sys.exit(flood_main())")


def rss_kb(pid: int) -> int | None:
    """Resident set size of a process in KiB (``None`` once it is gone)."""
    try:
        with open(f"/proc/{pid}/status") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1])
    except OSError:
        return None
    return None


class Sampler:
    """Samples every member's RSS and ``status.json`` size on a thread."""

    def __init__(self, team: Team, every: float) -> None:
        self.team = team
        self.every = every
        self.points: list[dict[str, Any]] = []
        self._stop = threading.Event()
        self._t0 = time.monotonic()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def __enter__(self) -> Sampler:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join(5)

    def sample(self) -> None:
        """Take one point now."""
        point: dict[str, Any] = {"t": round(time.monotonic() - self._t0, 1)}
        for r in (p.robot_id for p in self.team.plans):
            proc = self.team.procs.get(r)
            path = self.team.root / r / "status.json"
            point[r] = {"rss_kb": None if proc is None else rss_kb(proc.pid),
                        "status_bytes": path.stat().st_size if path.exists() else None}
        self.points.append(point)

    def _run(self) -> None:
        while not self._stop.is_set():
            self.sample()
            self._stop.wait(self.every)

    def flatness(self, what: str) -> dict[str, float | None]:
        """Per robot: median of the last quarter / median of the third quarter."""
        out: dict[str, float | None] = {}
        for r in (p.robot_id for p in self.team.plans):
            series = [p[r][what] for p in self.points if p.get(r, {}).get(what)]
            q = len(series) // 4
            if q < 1:
                out[r] = None
                continue
            early, late = statistics.median(series[-2 * q:-q]), statistics.median(series[-q:])
            out[r] = round(late / early, 3) if early else None
        return out


def _flat(ratios: dict[str, float | None]) -> bool:
    return all(v is not None and v <= FLAT for v in ratios.values())


def _ghost_free(team: Team) -> tuple[bool, str]:
    """No invented name anywhere in any member's status file."""
    for p in team.plans:
        path = team.root / p.robot_id / "status.json"
        try:
            text = path.read_text()
        except OSError:
            return False, f"{p.robot_id} has no status"
        if GHOST in text:
            return False, f"{p.robot_id}'s status names an invented robot"
    return True, ""


# ---------------------------------------------------------------------- clock-back


def _clock_back(lab: NetLab, team: Team, res: FaultResult) -> None:
    victim, others = ROBOTS[-1], list(ROBOTS[:-1])
    old = kill_placed(lab, team, victim, others)
    stale_before = {r: st.rejected.get("stale_epoch", 0) for r, st in team.statuses().items()
                    if r in others}
    argv = team.argv[victim]
    assert argv[1:3] == ["-m", "mrgs"]
    team.argv[victim] = [argv[0], "-c", _WRAP_CLOCK, str(CLOCK_BACK_S), *argv[3:]]
    first = restart_until_new_epoch(team, res, victim, others, 120)
    sts = team.statuses()
    res.extra.update(
        clock_offset_s=CLOCK_BACK_S, old_epoch=old.epoch, new_epoch=first.epoch,
        epoch_grew=first.epoch > old.epoch,
        status_time_behind_s=round(old.time - first.time),
        held_at_restart=sorted(r for r in first.versions_held if r != victim),
        stale_epoch_after=sum(sts[r].rejected.get("stale_epoch", 0) - stale_before.get(r, 0)
                              for r in others))
    if not res.extra["epoch_grew"] or res.extra["stale_epoch_after"]:
        res.converged = False
        res.reason = "the restarted robot's epoch did not grow or was rejected"


# ---------------------------------------------------------------------- flood


def _flood(lab: NetLab, team: Team, res: FaultResult) -> None:
    lab.add_host("x", ["lan"])
    star(lab, team)
    team.wait("everyone reports", lambda: (len(team.statuses()) == len(ROBOTS), "no status"),
              60)
    with Sampler(team, 2.0) as sampler:
        res.extra["flood"] = _run_flood(team, "x", lab.host("r1").endpoint(7447),
                                        messages=12_000, names=120)
        team.wait("replay end", team.replay_done, 240)
        _converge(team, res, 90)
    ok, why = _ghost_free(team)
    sts = team.statuses()
    res.extra.update(
        ghost_free=ok, why=why,
        peers={r: sorted(st.peers) for r, st in sts.items()},
        rejected_total=sum(sum(st.rejected.values()) for st in sts.values()),
        rejection_reasons=max(len(st.rejected) for st in sts.values()),
        dropped={r: st.dropped for r, st in sts.items()},
        rss_kb=_series(sampler, "rss_kb"), status_bytes=_series(sampler, "status_bytes"))
    if not ok:
        res.converged = False  # state from an unsigned sender is a failure
        res.reason = why


def _series(sampler: Sampler, what: str) -> dict[str, list[int | None]]:
    robots = [k for k in (sampler.points[0] if sampler.points else {}) if k != "t"]
    return {r: [p[r][what] for p in sampler.points] for r in robots}


def _run_flood(team: Team, host: str, connect: str, messages: int, names: int
               ) -> dict[str, Any]:
    argv = [sys.executable, "-c", _FLOOD, "--team", team.team, "--connect", connect,
            "--messages", str(messages), "--names", str(names)]
    proc = team.lab.run(host, argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        out, err = proc.communicate(timeout=300)
    except subprocess.TimeoutExpired:
        proc.kill()
        raise FaultRunError("flood injector did not finish") from None
    if proc.returncode != 0:
        raise FaultRunError(f"flood injector failed: {err.decode(errors='replace')[-800:]}")
    summary: dict[str, Any] = json.loads(out.decode().strip().splitlines()[-1])
    return summary


def flood_main(argv: Sequence[str] | None = None) -> int:
    """A raw Zenoh session flooding a team under invented names; prints a JSON summary.

    Every name gets a liveliness token; messages cycle over the names and the channels
    (map, pose, digest, status, req, and the map queryable's key): random bytes, and
    well-formed messages signed with a key that is not the team's.
    """
    import argparse
    import random

    import zenoh

    from mrgs.transport.zenoh_config import ZenohOptions, build_config
    from mrgs.wire import Endpoint, StatusBody
    from mrgs.wire.message import PoseUpdate

    ap = argparse.ArgumentParser(prog="mrgs-flood")
    ap.add_argument("--team", required=True)
    ap.add_argument("--connect", required=True)
    ap.add_argument("--messages", type=int, default=10_000)
    ap.add_argument("--names", type=int, default=100)
    ap.add_argument("--rate", type=float, default=800.0, help="messages per second")
    args = ap.parse_args(argv)
    rng = random.Random(11)
    names = [f"{GHOST}{i}" for i in range(args.names)]
    forgers = {n: Endpoint(n, b"an-invented-robot-key-0123456789") for n in names}
    from mrgs.geometry import Pose2

    options = ZenohOptions(connect=(args.connect,), multicast_scouting=False, lease_ms=3000)
    session: Any = zenoh.open(build_config(options))
    tokens = [session.liveliness().declare_token(f"mrgs/{args.team}/alive/{n}") for n in names]
    channels = ("map", "pose", "digest", "status", "req", "map/sync")
    pace = threading.Event()
    t0 = time.monotonic()
    try:
        for k in range(args.messages):
            name = names[k % len(names)]
            if k % 3 == 0:
                body = StatusBody(b'{"robot": "%s"}' % name.encode()) if k % 2 else \
                    PoseUpdate(Pose2(rng.random(), rng.random(), 0.0))
                payload = forgers[name].seal(k, time.time(), body)
            else:
                payload = rng.randbytes(rng.randrange(0, 1500))
            session.put(f"mrgs/{args.team}/{name}/{channels[k % len(channels)]}", payload)
            pace.wait(1.0 / args.rate)
    finally:
        for tok in tokens:
            tok.undeclare()
        session.close()
    print(json.dumps({"sent": args.messages, "names": len(names),
                      "seconds": round(time.monotonic() - t0, 1)}), flush=True)
    return 0


# ---------------------------------------------------------------------- soak


def _bag_span(i: int) -> float:
    from mrgs.io.bag import iter_maps

    stamps = [m.stamp for m in iter_maps(bag(i), with_pose=False)]
    return max(1.0, stamps[-1] - stamps[0])


def _soak(lab: NetLab, team: Team, res: FaultResult) -> None:
    minutes = float(team.options.get("soak_minutes", 30.0))
    loops = {i: max(1, math.ceil(minutes * 60 * team.speed / _bag_span(i)))
             for i in (1, 2, 3)}
    for i, name in enumerate(ROBOTS):
        earlier = [lab.host(n).endpoint(7447) for n in ROBOTS[:i]]
        team.start(name, name, f"loop{loops[i + 1]}:{bag(i + 1)}",
                   connect=earlier)
    every = max(2.0, minutes * 60 / 90)
    with Sampler(team, every) as sampler:
        team.wait("looped replay end", team.replay_done, minutes * 60 * 1.5 + 300)
        _converge(team, res, 240)
        sampler.sample()
    rss, size = sampler.flatness("rss_kb"), sampler.flatness("status_bytes")
    largest = max((p[r]["status_bytes"] or 0) for p in sampler.points for r in ROBOTS)
    sts = team.statuses()
    res.extra.update(
        minutes=minutes, loops=loops, samples=len(sampler.points),
        rss_growth=rss, status_growth=size, status_max_bytes=largest,
        flat=_flat(rss) and _flat(size) and largest <= STATUS_BOUND,
        map_versions={r: st.map_version for r, st in sts.items()},
        rss_kb=_series(sampler, "rss_kb"), status_bytes=_series(sampler, "status_bytes"),
        t=[p["t"] for p in sampler.points])
    if not res.extra["flat"]:
        res.reason = f"memory or status not flat: rss {rss}, status {size}, largest {largest}"


RUNNERS: dict[str, Callable[[NetLab, Team, FaultResult], None]] = {
    "clock-back": _clock_back, "flood": _flood, "soak": _soak,
}
