"""The catch-up puller: asked after the grace, once per wanted robot, known ones first."""

from __future__ import annotations

import queue
import threading
import time

from mrgs.node.pull import Puller

Asked = queue.Queue[tuple[str, float]]


def _puller(grace: float, known: set[str]
            ) -> tuple[Puller, Asked, threading.Event, queue.Queue[str]]:
    asked: Asked = queue.Queue()
    started: queue.Queue[str] = queue.Queue()
    gate = threading.Event()

    def pull(robot: str) -> None:
        started.put(robot)
        gate.wait(5.0)
        asked.put((robot, time.monotonic()))

    return Puller(pull, known.__contains__, workers=1, grace=grace), asked, gate, started


def test_a_robot_is_asked_only_after_the_grace() -> None:
    p, asked, gate, _ = _puller(0.3, set())
    gate.set()
    t0 = time.monotonic()
    p.want("r1")
    robot, at = asked.get(timeout=5.0)
    p.close()
    assert robot == "r1"
    assert at - t0 >= 0.3


def test_wanted_twice_is_asked_once_and_known_robots_first() -> None:
    p, asked, gate, started = _puller(0.0, {"known"})
    p.want("busy")          # the single worker blocks on this one
    assert started.get(timeout=5.0) == "busy"
    for r in ("stranger", "known", "stranger", "known"):
        p.want(r)
    gate.set()
    order = [asked.get(timeout=5.0)[0] for _ in range(3)]
    p.close()
    assert order == ["busy", "known", "stranger"]
    assert asked.empty()


def test_close_stops_a_worker_waiting_for_a_grace() -> None:
    p, asked, gate, _ = _puller(30.0, set())
    gate.set()
    p.want("r1")
    p.close()
    for t in p._threads:
        t.join(timeout=2.0)
        assert not t.is_alive()
    assert asked.empty()
