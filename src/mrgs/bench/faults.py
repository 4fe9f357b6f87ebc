"""``mrgs bench faults``: real robot processes on real sockets under network faults.

Every scenario starts three ``mrgs robot`` processes (the seed's ISR corridor bags),
each in its own network-namespace host of a :class:`~mrgs.netlab.NetLab`, in peer
mode with explicit TCP endpoints, multicast scouting off and a 3 s lease, then
injects one fault and waits (bounded) for the team to converge
(:func:`mrgs.node.mission.convergence`):

- ``loss``: 30 % of every robot's packets dropped (nftables) for the whole run.
- ``rate``: every robot's link shaped to 1 Mbit/s (tc tbf) for the whole run.
- ``partition``: one robot's link down mid-replay until the others finish, then up.
- ``chain``: A-B-C on two segments, A and C without a path; B's Zenoh session is
  a gateway (``gateway.south`` per interface), Zenoh peers do not relay otherwise.
- ``restart``: ``kill -9`` of one robot, then the same ``--robot-id`` again (new epoch).
- ``stranger``: a robot with another team key, plus a raw Zenoh session that
  impersonates a teammate with a wrong key.
- ``garbage``: a raw Zenoh session capturing real messages and publishing random
  bytes, bit-flipped, truncated and replayed copies on the team's keys.
- ``clock-back``, ``flood``, ``soak`` (not in the default set): a restart with the clock
  set back, an unsigned flood under invented names, a looped 30-minute replay; see
  :mod:`mrgs.bench.faults_hardening`.
- ``two-site`` (not in the default set): six robots at two sites linked by two
  ``mrgs router`` processes over a 1 Mbit/s link with 10 % loss, which goes down and
  comes back; see :mod:`mrgs.bench.faults_sites`.

Figures per scenario: time to converge after the fault (or replay) ends; for the
partition, every byte the healed robot received until convergence (status and pose
chatter included) vs the map bytes its teammates streamed while it was cut off
("missed stream", what resending every missed message would cost) and vs one keyframe
of every teammate's final map; rejections counted; whether every process stayed
alive. Needs root.
"""

from __future__ import annotations

import argparse
import contextlib
import functools
import json
import subprocess
import sys
import threading
import time
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from mrgs.datasets import bundled_dir
from mrgs.errors import ConfigError, MrgsError
from mrgs.netlab import NetLab
from mrgs.node.launch import RobotSpec, TeamLauncher, robot_argv
from mrgs.node.mission import RobotPlan, convergence
from mrgs.status import RobotStatus

__all__ = ["SCENARIOS", "FaultResult", "Team", "register", "run_scenario"]

SCENARIOS: tuple[str, ...] = ("loss", "rate", "partition", "chain", "restart", "stranger",
                              "garbage")
PORT = 7447
ROBOTS = ("r1", "r2", "r3")
_INJECT = ("import sys; from mrgs.bench.faults_inject import inject_main; "
           "sys.exit(inject_main())")


class FaultRunError(MrgsError):
    """A scenario step did not happen in time (names the step and the team's state)."""


@dataclass
class FaultResult:
    """The figures of one scenario run."""

    scenario: str
    converged: bool = False
    reason: str = ""
    converge_s: float | None = None        # from the end of the fault / replay
    alive: bool = True                     # no robot process died on its own
    rejected: dict[str, int] = field(default_factory=dict)   # summed over the team
    bytes_after_heal: int | None = None
    full_resend_bytes: int | None = None
    extra: dict[str, Any] = field(default_factory=dict)
    duration_s: float = 0.0


def bag(i: int) -> Path:
    """Bundled ISR corridor bag ``i`` (1-3)."""
    return bundled_dir() / "bags" / f"isr_small__isr_small_gmapping__{i}.bag"


class Team:
    """``mrgs robot`` processes inside the hosts of a lab, and what they report.

    The processes are a :class:`~mrgs.node.launch.TeamLauncher`'s, each started
    through ``lab.run`` in its host's namespace.

    Args:
        lab: The lab whose hosts run the robots.
        root: Folder for the key files and every robot's ``--out``.
        speed: Replay speed factor.
    """

    def __init__(self, lab: NetLab, root: Path, speed: float = 8.0,
                 options: dict[str, Any] | None = None) -> None:
        self.lab = lab
        self.root = root
        self.speed = speed
        self.options = options or {}
        self.launcher = TeamLauncher(root, prefix="faults")
        self.team = self.launcher.team
        self.key_file = self._key("team.key")
        self.plans: list[RobotPlan] = []

    @property
    def procs(self) -> dict[str, subprocess.Popen[bytes]]:
        """The robot processes by robot id."""
        return self.launcher.procs

    @property
    def argv(self) -> dict[str, list[str]]:
        """The last command line of each robot."""
        return self.launcher.argv

    def _key(self, name: str) -> Path:
        return self.launcher.key(name)

    def start(self, robot: str, host: str, source: Path | str, *, listen: Sequence[str] = (),
              connect: Sequence[str] = (), key_file: Path | None = None,
              extra: Sequence[str] = (), member: bool = True) -> subprocess.Popen[bytes]:
        """Start one robot; ``member=False`` keeps it out of the convergence check."""
        argv = robot_argv(self.team, RobotSpec(
            robot, self.root / robot, key_file or self.key_file, source=str(source),
            listen=list(listen) or [self.lab.host(host).endpoint(PORT)], connect=connect,
            speed=self.speed, extra=["--lease", "3", *extra], verbose=True))
        if member:
            self.plans.append(RobotPlan(robot, "distributed", str(source)))
        return self.launcher.start(robot, argv, functools.partial(self.lab.run, host))

    def kill9(self, robot: str) -> None:
        """``kill -9`` one robot and reap it."""
        self.launcher.kill9(robot)

    def restart(self, robot: str, host: str) -> None:
        """Start ``robot`` again with its last command line (a new epoch)."""
        self.launcher.restart(robot)

    def dead(self) -> list[str]:
        """Robots whose process has exited."""
        return self.launcher.dead()

    def status(self, robot: str) -> RobotStatus | None:
        """The latest ``status.json`` of one robot."""
        return self.launcher.status(robot)

    def statuses(self) -> dict[str, RobotStatus]:
        """The latest status of every member."""
        return self.launcher.statuses([p.robot_id for p in self.plans])

    def converged(self) -> tuple[bool, str]:
        """:func:`mrgs.node.mission.convergence` over the members."""
        return convergence(self.statuses(), self.plans)

    def all_placed(self) -> tuple[bool, str]:
        """Every member has placed every member (maps still growing)."""
        sts = self.statuses()
        for p in self.plans:
            st = sts.get(p.robot_id)
            c = None if st is None else st.complete
            if c is None or set(c.placed) < {q.robot_id for q in self.plans}:
                return False, f"{p.robot_id} has not placed everyone yet"
        return True, ""

    def replay_done(self, robots: Sequence[str] | None = None) -> tuple[bool, str]:
        """The named members (all by default) have finished their replay."""
        sts = self.statuses()
        for r in robots or [p.robot_id for p in self.plans]:
            st = sts.get(r)
            if st is None or not st.source_done:
                return False, f"{r} is still replaying"
        return True, ""

    def wait(self, what: str, cond: Callable[[], tuple[bool, str]], timeout: float,
             allow_dead: Sequence[str] = ()) -> float:
        """Poll ``cond`` until true; returns the seconds it took.

        Raises:
            FaultRunError: ``timeout`` passed, or a robot process died meanwhile.
        """
        t0 = time.monotonic()
        why = ""
        tick = threading.Event()
        while True:
            dead = [r for r in self.dead() if r not in allow_dead]
            if dead:
                raise FaultRunError(f"{what}: robot process(es) died: {dead}; "
                                    f"{self.log_tail(dead[0])}")
            ok, why = cond()
            if ok:
                return time.monotonic() - t0
            if time.monotonic() - t0 > timeout:
                raise FaultRunError(f"{what}: not within {timeout:.0f} s: {why}")
            tick.wait(0.25)

    def log_tail(self, robot: str, n: int = 1500) -> str:
        """The end of one robot's log."""
        return self.launcher.log_tail(robot, n)

    def rejected(self) -> dict[str, int]:
        """Rejections counted by the members, summed by reason."""
        total: Counter[str] = Counter()
        for st in self.statuses().values():
            total.update(st.rejected)
        return dict(total)

    def close(self) -> None:
        """Stop the robots (SIGTERM, then SIGKILL), close the logs and lifelines."""
        self.launcher.stop(5)


def star(lab: NetLab, team: Team, names: Sequence[str] = ROBOTS) -> None:
    """Start one robot per host; each connects to every earlier one."""
    for i, name in enumerate(names):
        earlier = [lab.host(n).endpoint(PORT) for n in names[:i]]
        team.start(name, name, bag(i + 1), connect=earlier)


def full_resend_bytes(team: Team, robot: str) -> int:
    """Bytes of one keyframe of every teammate's final map, as ``robot`` holds it."""
    from mrgs.io.mapfile import load_map
    from mrgs.wire import Endpoint, MapPublisher

    total = 0
    key = team.key_file.read_bytes().strip()
    for p in team.plans:
        if p.robot_id == robot:
            continue
        grid = load_map(team.root / robot / "maps" / f"{p.robot_id}.yaml")
        total += sum(len(m) for m in MapPublisher(Endpoint(p.robot_id, key)).publish(grid, 0.0))
    return total


def _inject(team: Team, host: str, mode: str, seconds: float, robots: Sequence[str],
            connect: str, key_file: Path | None = None) -> dict[str, Any]:
    """Run :func:`inject_main` in ``host`` to the end; returns its JSON summary."""
    argv = [sys.executable, "-c", _INJECT, "--team", team.team, "--mode", mode,
            "--seconds", str(seconds), "--connect", connect, "--robots", ",".join(robots)]
    if key_file is not None:
        argv += ["--key-file", str(key_file), "--source", str(bag(1))]
    proc = team.lab.run(host, argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        out, err = proc.communicate(timeout=seconds + 60)
    except subprocess.TimeoutExpired:
        proc.kill()
        raise FaultRunError(f"injector ({mode}) did not finish") from None
    if proc.returncode != 0:
        raise FaultRunError(f"injector ({mode}) failed: {err.decode(errors='replace')[-800:]}")
    summary: dict[str, Any] = json.loads(out.decode().strip().splitlines()[-1])
    return summary


# ---------------------------------------------------------------------- scenarios


def _converge(team: Team, res: FaultResult, timeout: float) -> None:
    res.converge_s = team.wait("convergence", team.converged, timeout)
    res.converged = True


def _loss(lab: NetLab, team: Team, res: FaultResult) -> None:
    for name in ROBOTS:
        lab.set_loss(name, 30)
    star(lab, team)
    team.wait("replay end under 30% loss", team.replay_done, 240)
    _converge(team, res, 60)
    res.extra["loss_percent"] = 30


def _rate(lab: NetLab, team: Team, res: FaultResult) -> None:
    for name in ROBOTS:
        lab.set_rate(name, "1mbit")
    star(lab, team)
    team.wait("replay end at 1 Mbit/s", team.replay_done, 240)
    _converge(team, res, 60)
    res.extra["rate"] = "1mbit"


def _partition(lab: NetLab, team: Team, res: FaultResult) -> None:
    star(lab, team)
    cut = ROBOTS[-1]
    others = ROBOTS[:-1]
    team.wait("everyone placed before the cut", team.all_placed, 120)
    lab.partition(cut)
    at_cut = team.statuses()
    team.wait("teammates see the cut", lambda: _sees(team, others, cut, alive=False), 30)
    team.wait("teammates finish their replay", lambda: team.replay_done(others), 120)
    st = team.status(cut)
    assert st is not None
    received_at_heal = st.bytes_received
    at_heal = team.statuses()
    lab.heal(cut)
    _converge(team, res, 90)
    after = team.status(cut)
    assert after is not None
    res.bytes_after_heal = after.bytes_received - received_at_heal
    res.extra["after_heal_by_channel"] = {
        k: n - st.received_by_channel.get(k, 0) for k, n in after.received_by_channel.items()
        if n - st.received_by_channel.get(k, 0)}
    res.full_resend_bytes = full_resend_bytes(team, cut)
    res.extra["versions_missed"] = {
        r: (at_heal[r].map_version or 0) - (at_cut[r].map_version or 0) for r in others}
    # What the teammates streamed while it was cut off: a resend of every missed message.
    res.extra["missed_stream_bytes"] = sum(
        at_heal[r].compression.sent_bytes - at_cut[r].compression.sent_bytes for r in others)


def _sees(team: Team, watchers: Sequence[str], robot: str, alive: bool) -> tuple[bool, str]:
    sts = team.statuses()
    for w in watchers:
        st = sts.get(w)
        peer = None if st is None else st.peers.get(robot)
        if peer is None or peer.alive != alive:
            return False, f"{w} does not yet see {robot} {'up' if alive else 'down'}"
    return True, ""


def _chain(lab: NetLab, team: Team, res: FaultResult) -> None:
    a, b, c = (lab.host(n) for n in ROBOTS)
    gateway = {"south": [{"filters": [{"interfaces": ["eth0"]}]},
                         {"filters": [{"interfaces": ["eth1"]}]}]}
    team.start("r2", "r2", bag(2), listen=[b.endpoint(PORT, 0), b.endpoint(PORT, 1)],
               extra=["--zenoh-config", f"gateway={json.dumps(gateway)}"])
    team.start("r1", "r1", bag(1), connect=[b.endpoint(PORT, 0)])
    team.start("r3", "r3", bag(3), connect=[b.endpoint(PORT, 1)])
    no_route = lab.exec("r1", ["ip", "route", "get", c.address]).returncode != 0
    team.wait("replay end on the chain", team.replay_done, 240)
    _converge(team, res, 60)
    st = team.statuses()
    res.extra.update(a_c_no_route=no_route, relay="zenoh gateway on B (gateway.south)",
                     c_holds_a=st["r3"].versions_held.get("r1"),
                     a_holds_c=st["r1"].versions_held.get("r3"), a=a.address, c=c.address)


def _restart(lab: NetLab, team: Team, res: FaultResult) -> None:
    victim, others = ROBOTS[-1], list(ROBOTS[:-1])
    old = kill_placed(lab, team, victim, others)
    sts = team.statuses()
    kept = {r: victim in _placed(sts[r]) and victim in sts[r].versions_held
            and (team.root / r / "maps" / f"{victim}.yaml").exists() for r in others}
    new = restart_until_new_epoch(team, res, victim, others, 90)
    res.extra.update(kept_while_down=kept, old_epoch=old.epoch, new_epoch=new.epoch)


def kill_placed(lab: NetLab, team: Team, victim: str, others: Sequence[str]) -> RobotStatus:
    """A star team, everyone placed, then ``kill -9`` of ``victim`` until its teammates see
    it gone; returns its last status before the kill."""
    star(lab, team)
    team.wait("everyone placed before the kill", team.all_placed, 120)
    # the state folder is written every write interval: kill once it holds every teammate
    maps = team.root / victim / "state" / "maps"
    team.wait("teammates' maps in the victim's state folder", lambda: (
        all((maps / f"{r}.npz").is_file() for r in others), f"{maps} lacks a teammate"), 60)
    # and the teammates' map outputs (written every write interval) hold the victim's
    written = [team.root / r / "maps" / f"{victim}.yaml" for r in others]
    team.wait("the victim's map written by every teammate", lambda: (
        all(p.is_file() for p in written), f"not all of {[str(p) for p in written]}"), 60)
    old = team.status(victim)
    assert old is not None
    team.kill9(victim)
    team.wait("teammates see the kill", lambda: _sees(team, others, victim, alive=False), 30,
              allow_dead=[victim])
    return old


def restart_until_new_epoch(team: Team, res: FaultResult, victim: str, others: Sequence[str],
                            timeout: float) -> RobotStatus:
    """Restart ``victim`` (its ``team.argv``), wait for its replay and for every teammate
    to hold its new epoch; returns its first status after the restart."""
    (team.root / victim / "status.json").unlink()
    team.restart(victim, victim)
    team.wait("restarted robot reports", lambda: (team.status(victim) is not None, "no status"),
              60)
    first = team.status(victim)
    assert first is not None
    team.wait("replay end after restart", team.replay_done, 240)

    def new_epoch_everywhere() -> tuple[bool, str]:
        ok, why = team.converged()
        if not ok:
            return ok, why
        sts = team.statuses()
        stale = [r for r in others if sts[r].peers[victim].epoch != first.epoch]
        return not stale, f"{stale} still hold the old epoch of {victim}"

    res.converge_s = team.wait("convergence with the new epoch", new_epoch_everywhere, timeout)
    res.converged = True
    return first


def _placed(st: RobotStatus) -> list[str]:
    return [] if st.complete is None else st.complete.placed


def _no_stranger(team: Team, names: Sequence[str]) -> tuple[bool, str]:
    for r, st in team.statuses().items():
        bad = (set(st.versions_held) | set(_placed(st))) & set(names)
        if bad:
            return False, f"{r} applied {sorted(bad)}"
    return True, ""


def _stranger(lab: NetLab, team: Team, res: FaultResult) -> None:
    lab.add_host("x", ["lan"])
    star(lab, team)
    hub = lab.host("r1").endpoint(PORT)
    team.start("stranger", "x", bag(1), connect=[hub], key_file=team._key("stranger.key"),
               member=False)
    team.wait("everyone placed", team.all_placed, 120)
    res.extra["impersonator"] = _inject(team, "x", "impersonate", 8, ROBOTS, hub,
                                        team._key("forger.key"))
    team.wait("replay end", team.replay_done, 240)
    _converge(team, res, 60)
    ok, why = _no_stranger(team, ["stranger"])
    res.extra.update(nothing_applied=ok, why=why, rejected_by_robot={
        r: dict(st.rejected) for r, st in team.statuses().items()})
    st = team.status("stranger")
    res.extra["stranger_rejected"] = {} if st is None else dict(st.rejected)
    res.extra["stranger_holds"] = [] if st is None else sorted(st.versions_held)


def _garbage(lab: NetLab, team: Team, res: FaultResult) -> None:
    lab.add_host("x", ["lan"])
    star(lab, team)
    team.wait("everyone placed", team.all_placed, 120)
    before = team.statuses()
    res.extra["injector"] = _inject(team, "x", "garbage", 8, ROBOTS,
                                    lab.host("r1").endpoint(PORT))
    after = team.statuses()
    res.extra["good_maps_kept"] = all(
        set(before[r].versions_held) <= set(after[r].versions_held) for r in ROBOTS)
    team.wait("replay end", team.replay_done, 240)
    _converge(team, res, 60)


_RUNNERS: dict[str, Callable[[NetLab, Team, FaultResult], None]] = {
    "loss": _loss, "rate": _rate, "partition": _partition, "chain": _chain,
    "restart": _restart, "stranger": _stranger, "garbage": _garbage,
}


def _runners() -> dict[str, Callable[[NetLab, Team, FaultResult], None]]:
    """Every scenario: these and :mod:`mrgs.bench.faults_hardening`'s."""
    from mrgs.bench import faults_hardening, faults_sites

    return {**_RUNNERS, **faults_hardening.RUNNERS, **faults_sites.RUNNERS}


def _lab(name: str) -> NetLab:
    """The lab a scenario runs in: a chain, two sites, or a star of three hosts."""
    from mrgs.bench.faults_sites import LABS

    if name in LABS:
        return LABS[name]()
    return NetLab.chain(list(ROBOTS)) if name == "chain" else NetLab.star(list(ROBOTS))


def run_scenario(name: str, root: Path, speed: float = 8.0, **options: Any) -> FaultResult:
    """Run one scenario in a fresh lab under ``root``; the lab is torn down on return.

    A step that does not happen in time ends the run with ``converged=False`` and the
    step in ``reason``.

    Raises:
        ConfigError: Unknown scenario.
        NetLabError: No lab can be built here.
    """
    runners = _runners()
    if name not in runners:
        raise ConfigError(f"unknown fault scenario {name!r}: {', '.join(runners)}")
    res = FaultResult(name)
    t0 = time.monotonic()
    lab = _lab(name)
    team = Team(lab, root / name, speed, options)
    try:
        with lab:
            try:
                runners[name](lab, team, res)
            except FaultRunError as exc:
                res.reason = str(exc)
            res.alive = not team.dead()
            res.rejected = team.rejected()
    finally:
        team.close()
    res.duration_s = time.monotonic() - t0
    return res


# ---------------------------------------------------------------------- command


def register(sub: Any) -> None:
    """Add ``mrgs bench faults``."""
    p: argparse.ArgumentParser = sub.add_parser(
        "faults", help="robot processes in network namespaces under loss, rate limits, "
                       "partitions, a chain, kill -9, strangers and garbage (root)",
        description=__doc__)
    p.add_argument("--scenarios", default=",".join(SCENARIOS),
                   help=f"comma-separated subset of {','.join(_runners())} "
                        f"(default: {','.join(SCENARIOS)})")
    p.add_argument("--speed", type=float, default=8.0, help="replay speed (default: 8)")
    p.add_argument("--out", type=Path, help="folder for the robots' outputs (default: temp)")
    p.add_argument("--json", type=Path, help="write the figures as JSON")
    p.add_argument("--soak-minutes", type=float, default=30.0,
                   help="length of the soak scenario's looped replay (default: 30)")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    import tempfile

    from rich.console import Console
    from rich.table import Table

    names = [n for n in args.scenarios.split(",") if n]
    for n in names:
        if n not in _runners():
            raise ConfigError(f"--scenarios: unknown {n!r} (use {', '.join(_runners())})")
    results = []
    with contextlib.ExitStack() as stack:
        root = args.out or Path(stack.enter_context(tempfile.TemporaryDirectory()))
        for n in names:
            results.append(run_scenario(n, root, args.speed, soak_minutes=args.soak_minutes))
            r = results[-1]
            print(f"{n}: converged={r.converged} in {_s(r.converge_s)} {r.reason}", flush=True)
    table = Table(title="mrgs bench faults (3 robot processes, network namespaces)")
    for col in ("scenario", "converged", "converge after fault", "bytes after heal",
                "missed stream", "keyframe resend", "rejected", "all alive", "run"):
        table.add_column(col)
    for r in results:
        table.add_row(
            r.scenario, "yes" if r.converged else f"NO: {r.reason[:50]}", _s(r.converge_s),
            "-" if r.bytes_after_heal is None else f"{r.bytes_after_heal:,}",
            f"{r.extra['missed_stream_bytes']:,}" if "missed_stream_bytes" in r.extra else "-",
            "-" if r.full_resend_bytes is None else f"{r.full_resend_bytes:,}",
            ", ".join(f"{k} {v}" for k, v in sorted(r.rejected.items())) or "0",
            "yes" if r.alive else "NO", f"{r.duration_s:.0f} s")
    Console(width=200).print(table)
    from mrgs.bench.faults_sites import RUNNERS as SITE_RUNNERS
    from mrgs.bench.faults_sites import summary

    for r in results:
        if r.scenario in SITE_RUNNERS:
            print(summary(r))
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps([asdict(r) for r in results], indent=2, default=str))
    return 0 if all(r.converged and r.alive and r.extra.get("flat", True) for r in results) \
        else 1


def _s(v: float | None) -> str:
    return "-" if v is None else f"{v:.1f} s"

