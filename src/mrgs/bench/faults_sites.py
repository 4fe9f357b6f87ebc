"""The ``two-site`` scenario of ``mrgs bench faults``: two sites linked by Zenoh routers.

Layout (network namespaces, :class:`~mrgs.netlab.NetLab`): segment ``sitea`` holds
robots ``a1 a2 a3`` and router ``ra``; segment ``siteb`` holds ``b1 b2 b3`` and ``rb``;
segment ``wan`` holds only the two routers. No host forwards IP, so the only way
between the sites is the two ``mrgs router`` processes. The routers' inter-site link
(``ra``'s interface on ``wan``) is shaped to 1 Mbit/s (``tc tbf``) and drops 10 % of
the packets in each direction (nftables ``numgen random mod 100 < 10 drop``).

Robots are Zenoh peers that listen on their own address and ``--connect`` only to
their site's router; they find the peers of their site through the router's gossip
and connect to them directly. Their sources are a real log split in six disjoint runs
(the Intel lab's corrected log, ``--run i/6``; runs 0-2 at site A, 3-5 at site B).

Steps: every robot holds a map of every robot of both sites; the inter-site link goes
down (``ip link set DEV down``); each site's robots see the other site's leave, finish
their replay and converge among themselves (the other site's maps held from before the
cut); the link comes back up; all six converge on the same complete map.

Figures: convergence times (site-only while cut, team after the heal, team from the
start), the inter-site bytes on the wire (interface counters of the router's link:
every frame both ways, headers and retransmissions included) in total, while cut and
after the heal, per map update, against the TCP payload the router counted for the
other router and against the cross-site bytes the robots received (each remote robot
gets its own copy from its router); that each site's peers talk directly; load average.
"""

from __future__ import annotations

import functools
import json
import os
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from mrgs.bench.faults import PORT, FaultResult, Team
from mrgs.datasets import shared_data_dir
from mrgs.errors import ConfigError
from mrgs.netlab import NetLab
from mrgs.node.mission import convergence

__all__ = ["LABS", "RUNNERS", "SCENARIOS", "SITES", "summary", "two_site_lab"]

SCENARIOS: tuple[str, ...] = ("two-site",)
#: Site name -> (router host, robot hosts).
SITES: dict[str, tuple[str, tuple[str, ...]]] = {
    "sitea": ("ra", ("a1", "a2", "a3")),
    "siteb": ("rb", ("b1", "b2", "b3")),
}
WAN = "wan"
WAN_RATE = "1mbit"
WAN_LOSS = 10
#: The real log split between the six robots, relative to the shared data folder.
LOG = "intel/intel-corrected.log"
EVERY = 10
#: The link is cut once every robot holds this map version (or later) of every other.
HELD_BEFORE_CUT = 2


def two_site_lab() -> NetLab:
    """The two sites' segments and hosts, plus the routers' ``wan`` segment."""
    lab = NetLab()
    try:
        for site in (*SITES, WAN):
            lab.add_segment(site)
        for site, (router, robots) in SITES.items():
            for robot in robots:
                lab.add_host(robot, [site])
            lab.add_host(router, [site, WAN])
    except BaseException:
        lab.close()
        raise
    return lab


def _log() -> Path:
    root = shared_data_dir()
    path = None if root is None else root / LOG
    if path is None or not path.is_file():
        raise ConfigError(f"the two-site scenario needs the shared data's {LOG} "
                          "(set MRGS_DATA)")
    return path


def _router_argv(team: Team, router: str, listen: Sequence[str],
                 connect: Sequence[str]) -> list[str]:
    out = team.root / router
    out.mkdir(parents=True, exist_ok=True)
    argv = [sys.executable, "-m", "mrgs", "-v", "router", "--status",
            str(out / "status.json"), "--status-interval", "2"]
    for ep in listen:
        argv += ["--listen", ep]
    for ep in connect:
        argv += ["--connect", ep]
    return argv


def _start(lab: NetLab, team: Team, log: Path) -> None:
    """Both routers (``rb`` connects to ``ra``), then the six robots."""
    ra, rb = (lab.host(SITES[s][0]) for s in SITES)
    wan = {h.name: h.endpoint(PORT, h.segments.index(WAN)) for h in (ra, rb)}
    for h in (ra, rb):
        connect = [wan[ra.name]] if h is rb else []
        argv = _router_argv(team, h.name, [h.endpoint(PORT, 0), wan[h.name]], connect)
        team.launcher.start(h.name, argv, functools.partial(lab.run, h.name))
    i = 0
    for router, robots in SITES.values():
        for robot in robots:
            team.start(robot, robot, f"log:{log}", connect=[lab.host(router).endpoint(PORT)],
                       extra=["--run", f"{i}/6", "--every", str(EVERY)])
            i += 1


def _site_converged(team: Team, site: str) -> tuple[bool, str]:
    robots = set(SITES[site][1])
    plans = [p for p in team.plans if p.robot_id in robots]
    sts = {r: st for r, st in team.statuses().items() if r in robots}
    return convergence(sts, plans)


def _sites_converge(team: Team, timeout: float) -> dict[str, float]:
    """Wait for every site to converge on its own; the seconds each took (polled
    together, so a slow site does not delay the other's figure)."""
    t0 = time.monotonic()
    done: dict[str, float] = {}

    def cond() -> tuple[bool, str]:
        why = ""
        for site in SITES:
            if site not in done:
                ok, why = _site_converged(team, site)
                if ok:
                    done[site] = time.monotonic() - t0
        return len(done) == len(SITES), why

    team.wait("each site converges on its own (link down)", cond, timeout)
    return done


def _not_alive(team: Team) -> dict[str, list[str]]:
    """For each robot, the teammates it does not see alive (liveliness)."""
    out: dict[str, list[str]] = {}
    for r, st in team.statuses().items():
        gone = sorted(q for q, p in st.peers.items() if not p.alive)
        if gone:
            out[r] = gone
    return out


def _holds_everyone(team: Team) -> tuple[bool, str]:
    everyone = {p.robot_id for p in team.plans}
    for r, st in team.statuses().items():
        missing = {q for q in everyone - {r} if st.versions_held.get(q, -1) < HELD_BEFORE_CUT}
        if missing:
            return False, f"{r} holds no map version {HELD_BEFORE_CUT} of {sorted(missing)} yet"
    if len(team.statuses()) < len(everyone):
        return False, "not every robot has reported"
    return True, ""


def _other_site_gone(team: Team) -> tuple[bool, str]:
    for site, (_, robots) in SITES.items():
        others = [r for s, (_, rs) in SITES.items() if s != site for r in rs]
        for r in robots:
            st = team.status(r)
            seen = [] if st is None else [o for o in others if o in st.peers
                                          and st.peers[o].alive]
            if st is None or seen:
                return False, f"{r} still sees {seen or 'nothing yet'}"
    return True, ""


def _wan_bytes(lab: NetLab) -> int:
    counters = lab.link_bytes(SITES["sitea"][0], WAN)
    return counters["tx_bytes"] + counters["rx_bytes"]


def _direct_site_links(lab: NetLab) -> dict[str, list[str]]:
    """For each robot, the site robots it holds an established TCP connection with."""
    out: dict[str, list[str]] = {}
    for _, robots in SITES.values():
        addresses = {lab.host(r).address: r for r in robots}
        for r in robots:
            text = lab.exec(r, ["ss", "-tnH", "state", "established"]).stdout
            remotes = {line.split()[3].rpartition(":")[0].strip("[]").removeprefix("::ffff:")
                       for line in text.splitlines() if len(line.split()) >= 4}
            out[r] = sorted(addresses[a] for a in remotes if a in addresses)
    return out


def _cross_site_received(team: Team) -> int:
    """Bytes each robot received from the robots of the other site, summed."""
    total = 0
    sts = team.statuses()
    for site, (_, robots) in SITES.items():
        others = {r for s, (_, rs) in SITES.items() if s != site for r in rs}
        for r in robots:
            if r in sts:
                total += sum(p.bytes_received for q, p in sts[r].peers.items() if q in others)
    return total


def _two_site(lab: NetLab, team: Team, res: FaultResult) -> None:
    log = _log()
    ra = SITES["sitea"][0]
    lab.set_rate(ra, WAN_RATE, segment=WAN)
    lab.set_loss(ra, WAN_LOSS, "both", segment=WAN)
    t0 = time.monotonic()
    _start(lab, team, log)
    t_start = team.wait("every robot holds a recent map of all six", lambda: _holds_everyone(team),
                        300)
    at_cut = _wan_bytes(lab)
    replaying = [p.robot_id for p in team.plans
                 if (st := team.status(p.robot_id)) is not None and not st.source_done]
    lab.partition(ra, WAN)
    lost_s = team.wait("each site sees the other leave", lambda: _other_site_gone(team), 60)
    team.wait("every robot finishes its replay (link down)", team.replay_done, 300)
    site_s = _sites_converge(team, 240)
    at_heal = _wan_bytes(lab)
    lab.heal(ra, WAN)
    heal_s = team.wait("all six converge after the heal", team.converged, 300)
    res.converge_s, res.converged = heal_s, True
    res.extra["start_to_converged_s"] = round(time.monotonic() - t0, 1)
    res.extra["not_alive_at_end"] = _not_alive(team)
    _figures(lab, team, res, at_cut=at_cut, at_heal=at_heal)
    res.extra.update(
        wan=f"{WAN_RATE} tbf, {WAN_LOSS} % loss each way", log=str(log), every=EVERY,
        sites={s: list(r) for s, (_, r) in SITES.items()},
        all_held_s=round(t_start, 1), replaying_at_cut=replaying, sees_cut_s=round(lost_s, 1),
        site_converge_while_cut_s={s: round(v, 1) for s, v in site_s.items()},
        heal_converge_s=round(heal_s, 1), loadavg=list(os.getloadavg()))


def _figures(lab: NetLab, team: Team, res: FaultResult, *, at_cut: int, at_heal: int) -> None:
    """The byte figures, after convergence."""
    end = _wan_bytes(lab)
    sts = team.statuses()
    # versions count from 0: a robot at version v has published v + 1 maps
    updates = sum(st.map_version + 1 for st in sts.values() if st.map_version is not None)
    map_sent = sum(st.compression.sent_bytes for st in sts.values())
    routers = {name: team.launcher.out(name) / "status.json" for name, _ in SITES.values()}
    router_payload = {}
    for name, path in routers.items():
        try:
            doc = json.loads(path.read_text())
            router_payload[name] = doc.get("tcp_bytes_by_kind", {}).get("router", {})
            res.extra.setdefault("router_sessions", {})[name] = doc.get("connected", {})
        except (OSError, ValueError):
            router_payload[name] = {}
    res.extra.update(
        wan_bytes=end, wan_bytes_before_cut=at_cut, wan_bytes_while_cut=at_heal - at_cut,
        wan_bytes_after_heal=end - at_heal, map_updates=updates,
        wan_bytes_per_update=round(end / updates, 1) if updates else None,
        map_stream_bytes=map_sent, router_tcp_payload=router_payload,
        cross_site_received_bytes=(received := _cross_site_received(team)),
        # > 1: the robots got more from the other site than crossed the link (every frame,
        # headers included): the remote router fanned each message out to its site
        fanout=round(received / end, 2) if end else None,
        direct_site_links=_direct_site_links(lab))
    res.bytes_after_heal = end - at_heal


def summary(res: FaultResult) -> str:
    """The two-site figures as a few lines of text."""
    x = res.extra
    if "wan_bytes" not in x:
        return f"{res.scenario}: {res.reason or 'no figures'}"
    return (f"{res.scenario}: link {x['wan']}; all maps held after {x['all_held_s']} s; "
            f"cut: sites saw it in {x['sees_cut_s']} s and converged alone in "
            f"{x['site_converge_while_cut_s']}; after the heal all six converged in "
            f"{x['heal_converge_s']} s ({x['start_to_converged_s']} s from the start)\n"
            f"  inter-site wire bytes {x['wan_bytes']:,} (before cut "
            f"{x['wan_bytes_before_cut']:,}, while cut {x['wan_bytes_while_cut']:,}, after "
            f"heal {x['wan_bytes_after_heal']:,}); {x['map_updates']} map updates -> "
            f"{x['wan_bytes_per_update']} B per update; map stream of all robots "
            f"{x['map_stream_bytes']:,} B; cross-site bytes received by robots "
            f"{x['cross_site_received_bytes']:,} ({x['fanout']} x the link's bytes)\n"
            f"  router-to-router TCP payload per the kernel (retransmissions and sends into "
            f"the cut link included) {x['router_tcp_payload']}\n"
            f"  direct site links {x['direct_site_links']}; not seen alive at the end "
            f"{x['not_alive_at_end'] or 'none'}; load {x['loadavg']}")


RUNNERS = {"two-site": _two_site}
#: Scenarios that need a lab other than the three-host star.
LABS = {"two-site": two_site_lab}
