"""Shared alignments between robot nodes over the in-memory hub, on the seed's real bags.

The same over real Zenoh sessions: ``tests/node/test_mission.py``.
"""

from __future__ import annotations

import hashlib
import hmac
import threading
from pathlib import Path

import pytest

from mrgs.dam import DamPolicy
from mrgs.datasets import bundled_dir
from mrgs.geometry import Pose2
from mrgs.node.mission import RobotPlan, convergence, maps_agree
from mrgs.node.robot import NodeConfig, RobotNode
from mrgs.node.sources import load_source, parse_source
from mrgs.transport import MemoryHub
from mrgs.wire import Endpoint
from mrgs.wire.alignment import Member, SharedAlignment, pack_alignment

from .test_robot import running, wait_for

KEY = b"team-key-for-tests-0123456789abcdef"
ROBOTS = [f"isr{i}" for i in (1, 2, 3)]


def bag(i: int) -> str:
    return str(bundled_dir() / "bags" / f"isr_small__isr_small_gmapping__{i}.bag")


def team(hub: MemoryHub, out: Path, deadline: float) -> list[RobotNode]:
    nodes = []
    for i, r in enumerate(ROBOTS, start=1):
        src = load_source(parse_source(bag(i)), f"{r}/map")
        cfg = NodeConfig(robot_id=r, team="t", key=KEY, mode="distributed", out=out / r,
                         speed=0, dam=DamPolicy.every_map(), status_interval=0.3,
                         share_deadline=deadline)
        nodes.append(RobotNode(cfg, hub.connect(r), src))
    return nodes


def resigned(data: bytes, at: int, value: int) -> bytes:
    """``data`` with byte ``at`` set to ``value``, signed again with the team key."""
    raw = bytearray(data[:-16])
    raw[at] = value
    return bytes(raw) + hmac.new(KEY, bytes(raw), hashlib.sha256).digest()[:16]


def forge(hub: MemoryHub, stop: threading.Event) -> None:
    """On ``align``: a stranger's alignments (another key), a tampered one, and one
    signed with the team key whose body has an unknown version."""
    stranger = Endpoint("isr9", b"not-the-team-key-0123456789abcdef")
    insider = Endpoint("mallory", KEY)
    body = SharedAlignment(bytes(8), (Member("isr1", 1, 1),), (Member("isr2", 1, 1),),
                           Pose2(3.0, 1.0, 2.0), True, 1.0, 1.0, 1.0)
    body_len = len(pack_alignment(body))
    t = hub.connect("forger")
    while not stop.wait(0.2):
        t.publish("mrgs/t/isr9/align", stranger.seal(0, 0.0, body))
        good = insider.seal(0, 0.0, body)
        t.publish("mrgs/t/mallory/align", good[:-1] + bytes([good[-1] ^ 1]))
        later = insider.seal(0, 0.0, body)   # its body's first byte: the body version
        t.publish("mrgs/t/mallory/align", resigned(later, len(later) - 16 - body_len, 9))
    t.close()


def run_team(out: Path, deadline: float, forged: bool) -> list[RobotNode]:
    hub = MemoryHub()
    nodes = team(hub, out, deadline)
    plans = [RobotPlan(r, "distributed", bag(i)) for i, r in enumerate(ROBOTS, start=1)]
    stop = threading.Event()
    forger = threading.Thread(target=forge, args=(hub, stop), daemon=True)
    with running(nodes):
        if forged:
            forger.start()
        def done() -> bool:
            return convergence({n.cfg.robot_id: n.status() for n in nodes}, plans)[0]
        assert wait_for(done, 300), (deadline, [n.status().complete for n in nodes],
                                     [n.status().alignments for n in nodes])
        stop.set()
        if forged:
            forger.join(5)
    return nodes


@pytest.mark.slow
def test_robots_converge_with_fewer_global_searches_when_sharing(tmp_path: Path) -> None:
    alone = run_team(tmp_path / "alone", 0.0, forged=False)
    shared = run_team(tmp_path / "shared", 8.0, forged=True)
    searches = {name: sum(n.status().alignments.get("global", 0) for n in nodes)
                for name, nodes in (("alone", alone), ("shared", shared))}
    assert searches["shared"] < searches["alone"], searches
    statuses = {n.cfg.robot_id: n.status() for n in shared}
    assert maps_agree(statuses, ROBOTS)[0]
    used = 0
    for n in shared:
        st = statuses[n.cfg.robot_id]
        assert st.complete is not None and sorted(st.complete.placed) == ROBOTS
        counts = st.alignments
        assert counts.get("published", 0) == (counts.get("global", 0)
                                              + counts.get("refresh_tracked", 0))
        used += (counts.get("shared_accepted", 0) + counts.get("shared_tracked", 0)
                 + counts.get("shared_rejection", 0))
        # forged alignments are counted rejections and make nobody a member
        assert st.rejected.get("bad_signature", 0) > 0
        assert st.rejected.get("bad_version", 0) > 0
        assert n.alignments is not None
        assert "isr9" not in n.alignments.membership
        assert "mallory" not in n.alignments.membership
        assert st.bytes_sent_by_channel["align"] > 0
        assert not st.rejected.get("alignment_unverified")
    assert used > 0
    for n in alone:
        assert n.status().bytes_sent_by_channel["align"] == 0
