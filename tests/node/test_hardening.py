"""Hardened robot nodes over the in-memory hub: unsigned floods, the dam's tick, a
blocked network, bounded status, epoch-aware bookkeeping and restarts that resume."""

from __future__ import annotations

import json
import threading
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from mrgs.dam import DamPolicy
from mrgs.grid import OccupancyGrid
from mrgs.node.mission import RobotPlan, convergence, update_latencies
from mrgs.node.robot import NodeConfig, RobotNode
from mrgs.node.sources import SourceMap, load_source, parse_source
from mrgs.status import MAX_TAGS, CompleteStatus, RobotStatus
from mrgs.transport import MemoryHub, MemoryTransport, QoS
from mrgs.wire import Endpoint, Kind, StatusBody

from .test_robot import KEY, bag, converged, running, wait_for


class Live:
    """A live source: the given maps (paced by their stamps), then silence until stop."""

    def __init__(self, maps: list[SourceMap], stop: threading.Event) -> None:
        self.maps, self.stop = maps, stop

    def __iter__(self) -> Iterator[SourceMap]:
        yield from self.maps
        self.stop.wait()


def _cfg(robot: str, out: Path, **kw: object) -> NodeConfig:
    base: dict[str, object] = dict(robot_id=robot, team="t", key=KEY, out=out / robot,
                                   speed=0, dam=DamPolicy.every_map(), status_interval=0.3)
    base.update(kw)
    return NodeConfig(**base)  # type: ignore[arg-type]


def _maps(i: int) -> list[SourceMap]:
    return [m for m in load_source(parse_source(bag(i)), f"isr{i}/map") if isinstance(m, SourceMap)]


# ---------------------------------------------------------------------- 1: unsigned flood


def _flood(hub: MemoryHub, n: int, names: int) -> None:
    x = hub.connect("x")
    tokens = [x.declare_token(f"mrgs/t/alive/ghost{i}") for i in range(names)]
    rng = np.random.default_rng(3)
    forger = Endpoint("ghost0", b"not-the-team-key-0123456789abcdef")
    channels = ("map", "pose", "digest", "status", "req")
    for k in range(n):
        name = f"ghost{k % names}"
        data = rng.bytes(int(rng.integers(0, 300))) if k % 2 else forger.seal(
            0, 0.0, StatusBody(b"{}"))
        x.publish(f"mrgs/t/{name}/{channels[k % len(channels)]}", data)
    for t in tokens:
        t.close()


@pytest.mark.slow
def test_an_unsigned_flood_leaves_no_state_and_the_team_converges(tmp_path: Path) -> None:
    hub = MemoryHub()
    nodes = [RobotNode(_cfg(f"isr{i}", tmp_path), hub.connect(f"isr{i}"),
                       load_source(parse_source(bag(i)), f"isr{i}/map")) for i in (1, 2)]
    plans = [RobotPlan(f"isr{i}", "distributed", bag(i)) for i in (1, 2)]
    with running(nodes):
        _flood(hub, 12_000, 120)
        assert wait_for(converged(nodes, plans), 240)
    for n in nodes:
        st = n.status()
        ghosts = [r for r in (*st.peers, *st.versions_held) if r.startswith("ghost")]
        assert ghosts == [], ghosts
        # robots no longer subscribe to status (observers pull it): 4 channels of 5 reach
        assert sum(st.rejected.values()) >= 12_000 * 4 // 5
        assert len(st.rejected) <= n.team.rejected.max_reasons
        assert all(not k.startswith("ghost") for k in st.received_by_channel)
        assert n.team.receivers.keys() <= {"isr1", "isr2"}
        assert len(n.team._guard._w) <= 1
        text = (tmp_path / n.cfg.robot_id / "status.json").read_text()
        assert "ghost" not in text


# ---------------------------------------------------------------------- 4: dam tick


def test_a_live_sources_last_map_leaves_the_dam(tmp_path: Path) -> None:
    """The second map is held back by the interval; with no third map to carry it, the
    node's tick must publish it."""
    stop = threading.Event()
    first, second = _maps(1)[5:7]
    maps = [first, SourceMap(first.stamp + 1.0, second.grid, second.pose)]
    cfg = _cfg("live", tmp_path, speed=4.0,
               dam=DamPolicy(min_interval=2.0, min_changed_cells=1))
    node = RobotNode(cfg, MemoryHub().connect("live"), Live(maps, stop))
    try:
        with running([node]):
            assert wait_for(lambda: node.publisher is not None
                            and node.publisher.version == 2, 10)
            assert not node.status().source_done
    finally:
        stop.set()


# ---------------------------------------------------------------------- 5: sender thread


class _Blocking(MemoryTransport):
    """Map publications block (a partitioned peer under BLOCK) until released."""

    release = threading.Event()

    def _put(self, key: str, payload: bytes, qos: QoS) -> None:
        if key.endswith("/map"):
            self.release.wait(30)
        super()._put(key, payload, qos)


def test_a_blocked_map_publication_does_not_stall_the_loop(tmp_path: Path) -> None:
    hub = MemoryHub()
    t = _Blocking(hub, "b")
    hub._endpoints["b"] = t
    node = RobotNode(_cfg("b", tmp_path), t, _maps(1)[:4])
    try:
        with running([node]):
            # The loop takes every local map and the source's end while maps wait.
            assert wait_for(lambda: node.status().source_done, 10)
            assert node.status().map_version == 4
            assert (tmp_path / "b" / "status.json").exists()
            _Blocking.release.set()
    finally:
        _Blocking.release.set()


# ---------------------------------------------------------------------- 6: bounded status


def _tiny(i: int) -> SourceMap:
    g = np.full((24, 24), -1, np.int8)
    g[2:20, 2:20] = 0
    g[2 + i % 18, 2 + (i // 18) % 18] = 100
    return SourceMap(float(i), OccupancyGrid(g, 0.05), None)


def test_status_stays_bounded_over_many_maps(tmp_path: Path) -> None:
    n = MAX_TAGS + 300
    node = RobotNode(_cfg("solo", tmp_path), MemoryHub().connect("solo"),
                     [_tiny(i) for i in range(n)])
    with running([node]):
        assert wait_for(lambda: node.status().source_done
                        and node.status().map_version == n, 120)
        assert node.worker is not None and node.worker.wait_idle(60)
        node._report()
    st = RobotStatus.read(tmp_path / "solo" / "status.json")
    assert st.map_version == n
    assert len(st.published) == MAX_TAGS
    assert all(len(v) <= MAX_TAGS for v in st.included_at.values())
    assert len(json.dumps(st.to_dict())) < 200_000


def test_status_reading_adds_no_history(tmp_path: Path) -> None:
    node = RobotNode(_cfg("quiet", tmp_path), MemoryHub().connect("quiet"), [])
    for _ in range(20):
        node.status()
    assert node.status().history == []


# ---------------------------------------------------------------------- 7: epochs


def _st(robot: str, epoch: int, version: int, included: dict[str, tuple[int, int]],
        published: dict[str, float] | None = None,
        included_at: dict[str, dict[str, float]] | None = None) -> RobotStatus:
    c = CompleteStatus(placed=sorted(included), included={r: v for r, (_, v) in
                                                          included.items()},
                       included_epochs={r: e for r, (e, _) in included.items()})
    return RobotStatus(robot=robot, epoch=epoch, map_version=version, source_done=True,
                       complete=c, published=published or {}, included_at=included_at or {})


def test_version_5_of_a_new_epoch_is_not_version_5_of_the_old() -> None:
    plans = [RobotPlan("a", "distributed", "x"), RobotPlan("b", "distributed", "y")]
    # b restarted (epoch 2) and is at version 5 again; a still holds b's version 5 of epoch 1.
    sts = {"a": _st("a", 1, 3, {"a": (1, 3), "b": (1, 5)}),
           "b": _st("b", 2, 5, {"a": (1, 3), "b": (2, 5)})}
    ok, why = convergence(sts, plans, check_maps=False)
    assert not ok and "b" in why
    sts["a"] = _st("a", 1, 3, {"a": (1, 3), "b": (2, 5)})
    assert convergence(sts, plans, check_maps=False)[0]


def test_latency_matches_versions_of_the_same_epoch_only() -> None:
    plans = [RobotPlan("a", "distributed", "x"), RobotPlan("b", "distributed", "y")]
    sts = {"b": _st("b", 2, 5, {}, published={"2:5": 100.0}),
           "a": _st("a", 1, 1, {}, included_at={"b": {"1:5": 50.0, "1:9": 60.0}})}
    assert update_latencies(sts, plans) == []
    sts["a"] = _st("a", 1, 1, {}, included_at={"b": {"1:9": 60.0, "2:5": 101.5}})
    assert update_latencies(sts, plans) == [1.5]


# ---------------------------------------------------------------------- 9: restart


def _spy(hub: MemoryHub, robot: str) -> list[Kind]:
    kinds: list[Kind] = []
    reader = Endpoint("spy", KEY)
    hub.connect("spy").subscribe(f"mrgs/t/{robot}/map", lambda s: kinds.append(
        reader.open(s.payload).kind))
    return kinds


@pytest.mark.slow
def test_a_restarted_robot_resumes_with_its_clock_set_back(tmp_path: Path) -> None:
    """Same ``--out``: the last maps are back at once, the epoch still grows, and the
    restarted robot sends only what changed since."""
    hub = MemoryHub()
    m1, m2 = _maps(1), _maps(2)
    a = RobotNode(_cfg("isr1", tmp_path), hub.connect("isr1"), m1)
    b = RobotNode(_cfg("isr2", tmp_path), hub.connect("isr2"), m2[:-1])
    plans = [RobotPlan("isr1", "distributed", "x"), RobotPlan("isr2", "distributed", "y")]
    with running([a, b]):
        assert wait_for(converged([a, b], plans), 240)
    old_epoch, old_version = b.endpoint.epoch, b.status().map_version
    # Restart b alone, its clock in 1970: the complete map comes back from its state.
    stop = threading.Event()
    alone = MemoryHub()
    b2 = RobotNode(_cfg("isr2", tmp_path), alone.connect("isr2"), Live([], stop),
                   clock=lambda: 0.0)
    assert b2.endpoint.epoch > old_epoch
    try:
        with running([b2]):
            assert wait_for(lambda: (c := b2.status().complete) is not None
                            and sorted(c.placed) == ["isr1", "isr2"], 60)
            st = b2.status()
            assert st.versions_held["isr1"] == a.status().map_version
            assert st.map_version == old_version
    finally:
        stop.set()
    # Restart b again beside a, with one more map: a gets a digest and a delta, no keyframe.
    hub2 = MemoryHub()
    a2 = RobotNode(_cfg("isr1", tmp_path), hub2.connect("isr1"), [])
    kinds = _spy(hub2, "isr2")
    b3 = RobotNode(_cfg("isr2", tmp_path), hub2.connect("isr2"), [m2[-1]],
                   clock=lambda: 1.0)
    assert b3.endpoint.epoch > b2.endpoint.epoch
    with running([a2, b3]):
        assert wait_for(lambda: (s := a2.status().peers.get("isr2")) is not None
                        and s.epoch == b3.endpoint.epoch
                        and s.map_version == (old_version or 0) + 1, 60)
        assert wait_for(converged([a2, b3], plans), 120)
    assert Kind.KEYFRAME not in kinds and Kind.DELTA in kinds
    assert a2.status().rejected.get("stale_epoch", 0) == 0
