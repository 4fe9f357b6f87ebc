"""Robot nodes end to end over the in-memory hub, on the seed's real corridor bags.

The same nodes over real Zenoh sessions are exercised by ``tests/test_mission.py``
and the network-namespace fault tests.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest

from mrgs.dam import DamPolicy
from mrgs.datasets import bundled_dir
from mrgs.node.mission import RobotPlan, convergence
from mrgs.node.robot import NodeConfig, RobotNode
from mrgs.node.sources import load_source, parse_source
from mrgs.status import RobotStatus
from mrgs.transport import MemoryHub

KEY = b"team-key-for-tests-0123456789abcdef"


def bag(i: int) -> str:
    return str(bundled_dir() / "bags" / f"isr_small__isr_small_gmapping__{i}.bag")


def make_node(hub: MemoryHub, robot: str, mode: str, source: str | None, out: Path,
              key: bytes = KEY) -> RobotNode:
    src = None if source is None else load_source(parse_source(source), f"{robot}/map")
    cfg = NodeConfig(robot_id=robot, team="t", key=key, mode=mode, out=out / robot, speed=0,
                     dam=DamPolicy.every_map(), status_interval=0.3)
    return RobotNode(cfg, hub.connect(robot), src)


@contextmanager
def running(nodes: list[RobotNode]) -> Iterator[None]:
    threads = [threading.Thread(target=n.run, daemon=True) for n in nodes]
    for t in threads:
        t.start()
    try:
        yield
    finally:
        for n in nodes:
            n.stop()
        for t in threads:
            t.join(60)


def wait_for(pred: Callable[[], bool], timeout: float) -> bool:
    ev = threading.Event()
    waited = 0.0
    while waited < timeout:
        if pred():
            return True
        ev.wait(0.2)
        waited += 0.2
    return pred()


def converged(nodes: list[RobotNode], plans: list[RobotPlan]) -> Callable[[], bool]:
    def check() -> bool:
        statuses: dict[str, RobotStatus] = {n.cfg.robot_id: n.status() for n in nodes}
        return convergence(statuses, plans)[0]
    return check


@pytest.mark.slow
def test_three_distributed_robots_converge(tmp_path: Path) -> None:
    hub = MemoryHub()
    nodes = [make_node(hub, f"isr{i}", "distributed", bag(i), tmp_path) for i in (1, 2, 3)]
    plans = [RobotPlan(f"isr{i}", "distributed", bag(i)) for i in (1, 2, 3)]
    with running(nodes):
        assert wait_for(converged(nodes, plans), 240), [n.status().complete for n in nodes]
    for n in nodes:
        st = n.status()
        assert st.complete is not None
        assert sorted(st.complete.placed) == ["isr1", "isr2", "isr3"]
        assert st.compression.sent_bytes < st.compression.seed_bytes
        assert (tmp_path / n.cfg.robot_id / "complete.yaml").exists()
        assert (tmp_path / n.cfg.robot_id / "status.json").exists()


@pytest.mark.slow
def test_mappers_and_central_robot(tmp_path: Path) -> None:
    hub = MemoryHub()
    nodes = [make_node(hub, "m1", "mapper", bag(1), tmp_path),
             make_node(hub, "m2", "mapper", bag(2), tmp_path),
             make_node(hub, "c", "central", None, tmp_path)]
    plans = [RobotPlan("m1", "mapper", bag(1)), RobotPlan("m2", "mapper", bag(2)),
             RobotPlan("c", "central", None)]
    with running(nodes):
        assert wait_for(converged(nodes, plans), 240)
    central = nodes[2].status()
    assert central.map_version is None and central.complete is not None
    assert central.complete.reference == "m1"  # lowest id in central mode
    assert nodes[0].status().complete is None  # mappers fuse nothing


@pytest.mark.slow
def test_stranger_and_loss_do_not_break_the_team(tmp_path: Path) -> None:
    hub = MemoryHub(loss=0.3, seed=7)
    nodes = [make_node(hub, f"isr{i}", "distributed", bag(i), tmp_path) for i in (1, 2)]
    stranger = make_node(hub, "intruder", "mapper", bag(3), tmp_path,
                         key=b"not-the-team-key-0123456789abcdef")
    plans = [RobotPlan(f"isr{i}", "distributed", bag(i)) for i in (1, 2)]
    with running([*nodes, stranger]):
        assert wait_for(lambda: all(n.status().source_done for n in nodes), 60)
        assert wait_for(converged(nodes, plans), 240)
    for n in nodes:
        st = n.status()
        assert st.rejected.get("bad_signature", 0) > 0
        assert st.complete is not None and "intruder" not in st.complete.placed
        assert "intruder" not in st.versions_held
