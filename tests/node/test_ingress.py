"""The node loop's inputs: apart by trust, bounded per sender, ``done`` never dropped."""

from __future__ import annotations

import threading

import numpy as np

from mrgs.grid import OccupancyGrid
from mrgs.node.ingress import Ingress
from mrgs.node.sources import SourceMap
from mrgs.wire import Endpoint, StatusBody
from mrgs.wire.message import Verified

KEY = b"team-key-for-tests-0123456789abcdef"


def _verified(robot: str, n: int) -> list[Verified]:
    me, reader = Endpoint(robot, KEY), Endpoint("reader", KEY)
    return [reader.verify(me.seal(0, 0.0, StatusBody(b"x"))) for _ in range(n)]


def _local(i: int) -> SourceMap:
    return SourceMap(float(i), OccupancyGrid(np.zeros((4, 4), np.int8), 0.05), None)


def test_done_survives_a_flood_and_comes_after_the_last_local_map() -> None:
    ing = Ingress(per_sender=64)
    stop = threading.Event()
    assert ing.local(_local(0), stop)
    for v in _verified("chatty", 10_000):
        ing.remote(v)
    ing.done()
    kinds = []
    while (ev := ing.get(0.0)) is not None:
        kinds.append(ev.kind)
    # done right after the last local map, not behind the teammate's queue
    assert kinds[:2] == ["local", "done"]
    assert kinds.count("done") == 1
    assert kinds.count("local") == 1 and kinds.count("remote") == 64
    assert ing.dropped["remote"] == 10_000 - 64


def test_one_sender_cannot_starve_another() -> None:
    ing = Ingress(per_sender=1000)
    for v in _verified("chatty", 500):
        ing.remote(v)
    for v in _verified("quiet", 3):
        ing.remote(v)
    first = [ing.get(0.0) for _ in range(6)]
    assert sum(1 for ev in first if ev is not None and ev.key == "quiet") == 3


def test_local_maps_wait_for_room_instead_of_being_dropped() -> None:
    ing = Ingress(local_max=2)
    stop = threading.Event()
    got: list[float] = []
    producer = threading.Thread(
        target=lambda: [ing.local(_local(i), stop) for i in range(50)] and ing.done())
    producer.start()
    while True:
        ev = ing.get(2.0)
        assert ev is not None
        if ev.kind == "done":
            break
        assert ev.local is not None
        got.append(ev.local.stamp)
    producer.join(5)
    assert got == [float(i) for i in range(50)]
    assert ing.dropped.total() == 0


def test_liveliness_events_are_a_bounded_latest_per_key_table() -> None:
    ing = Ingress(control_max=8)
    for i in range(100):
        ing.control("join", f"mrgs/t/alive/ghost{i}")
        ing.control("leave", f"mrgs/t/alive/ghost{i}")
    assert ing.pending() == 8
    assert ing.dropped["control"] == 92 * 2
