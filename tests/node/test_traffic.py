"""Traffic by channel, and status pulled by observers, over real Zenoh sessions."""

from __future__ import annotations

import socket
import threading
from collections.abc import Callable
from pathlib import Path

import numpy as np

from mrgs.dam import DamPolicy
from mrgs.dashboard.sources import signed_status_decoder
from mrgs.datasets import bundled_dir
from mrgs.geometry import Pose2
from mrgs.grid import OccupancyGrid
from mrgs.node.robot import NodeConfig, RobotNode
from mrgs.node.sources import load_source, parse_source
from mrgs.node.status_service import pull_statuses
from mrgs.node.traffic import CHANNELS, TrafficMeter, channel_of
from mrgs.transport import Sample, ZenohOptions, ZenohTransport
from mrgs.wire import Endpoint, MapPublisher, Request, RequestMode, StatusBody, TeamMaps

KEY = b"team-key-for-tests-0123456789abcdef"


def _eventually(check: Callable[[], bool], timeout: float = 20.0) -> bool:
    tick = threading.Event()
    for _ in range(int(timeout / 0.1)):
        if check():
            return True
        tick.wait(0.1)
    return check()


def test_channels_follow_the_message_kind() -> None:
    me = Endpoint("alpha", KEY)
    pub = MapPublisher(me)
    grid = OccupancyGrid(np.zeros((64, 64), np.int8), 0.05, Pose2())
    kf = pub.publish(grid, 0.0)[0]
    req = Endpoint("bravo", KEY).seal(0, 0.0, Request("alpha", me.epoch, RequestMode.KEYFRAME,
                                                      0, bytes(8)))
    reply = TeamMaps(me, pub).receive(req)[0]
    kinds = {"map": kf, "repair": reply, "digest": pub.digest(1.0),
             "pose": pub.pose_message(Pose2(), 1.0),
             "status": me.seal(0, 1.0, StatusBody(b"{}"))}
    assert {c: channel_of(d) for c, d in kinds.items()} == {c: c for c in kinds}
    assert channel_of(req) == "repair" and channel_of(b"garbage") == "other"
    meter = TrafficMeter()
    for d in kinds.values():
        meter.count(d)
    total = sum(len(d) for d in kinds.values())
    by = meter.by_channel(total + 100)
    assert list(by) == list(CHANNELS) and sum(by.values()) == total + 100
    assert by["other"] == 100
    assert 0 < meter.overhead < total


def _port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def test_status_is_pulled_not_pushed_and_every_byte_has_a_channel(tmp_path: Path) -> None:
    endpoint = f"tcp/127.0.0.1:{_port()}"
    opts = {"multicast_scouting": False, "gossip_scouting": False}
    bag = str(bundled_dir() / "bags" / "isr_small__isr_small_gmapping__1.bag")
    with ZenohTransport(ZenohOptions(listen=(endpoint,), **opts)) as robot_t, \
            ZenohTransport(ZenohOptions(connect=(endpoint,), **opts)) as observer:
        assert _eventually(lambda: bool(robot_t.peers()) and bool(observer.peers()))
        heard: dict[str, int] = {}

        def on(sample: Sample) -> None:
            channel = sample.key.split("/")[-1]
            heard[channel] = heard.get(channel, 0) + 1

        observer.subscribe("mrgs/t/*/status", on)
        observer.subscribe("mrgs/t/*/pose", on)
        cfg = NodeConfig(robot_id="r1", team="t", key=KEY, mode="mapper", out=tmp_path,
                         speed=0, dam=DamPolicy.every_map(), status_interval=0.2)
        node = RobotNode(cfg, robot_t, load_source(parse_source(bag), "r1/map"))
        runner = threading.Thread(target=node.run, daemon=True)
        runner.start()
        try:
            assert _eventually(lambda: node.status().source_done and heard.get("pose", 0) > 0)
            before = node.status().bytes_sent_by_channel
            assert before["status"] == 0 and before["map"] > 0 and before["pose"] > 0
            answers: list[bytes] = []
            assert _eventually(lambda: bool(answers.extend(pull_statuses(observer, "mrgs/t"))
                                            or answers))
            st = signed_status_decoder(KEY)(answers[0])
            assert st.robot == "r1" and st.map_version == node.status().map_version
            assert st.history == []  # the lean document; the history stays on disk
        finally:
            node.stop()
            runner.join(30)
        final = node.status()
        assert final.bytes_sent_by_channel["status"] >= len(answers[0])
        assert sum(final.bytes_sent_by_channel.values()) == final.bytes_sent
        assert 0 < final.overhead_bytes < final.bytes_sent
        assert "status" not in heard  # nothing was ever published on a status key


def test_status_queries_are_rate_limited() -> None:
    from mrgs.node.status_service import StatusService
    from mrgs.transport import MemoryHub, Query

    hub = MemoryHub()
    built: list[int] = []

    def build() -> bytes:
        built.append(1)
        return b"status"

    svc = StatusService(hub.connect("r1"), "mrgs/t/r1/status", build, min_interval=60.0,
                        burst=3)
    answers = [svc._answer(Query("mrgs/t/*/status", b"")) for _ in range(10)]
    assert [len(a) for a in answers] == [1, 1, 1] + [0] * 7
    assert svc.answered == 3 and svc.refused == 7 and len(built) == 1  # built once, cached
