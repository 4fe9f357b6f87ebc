"""End to end: a stand-in ROS 2 SLAM node drives an mrgs mapper robot over Zenoh.

The stand-in publishes a bag's map and tf as rmw_zenoh would; the robot takes them
through :class:`Ros2MapSource`, and a teammate on the team bus rebuilds the map it
shares (wire layer), with the pose read from ``/tf``.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from functools import cache
from importlib.resources import files
from pathlib import Path
from typing import Any

import pytest

from mrgs.io.bag import StampedMap, read_maps, read_tf
from mrgs.node.poses import PosePolicy
from mrgs.node.robot import NodeConfig, RobotNode
from mrgs.ros2.source import Ros2MapSource
from mrgs.transport import MemoryHub, Sample
from mrgs.wire import Endpoint, TeamMaps

from .standin import Ros2Standin

TIMEOUT = 30.0
KEY = b"k" * 32


@cache
def bag() -> Path:
    return Path(str(files("mrgs") / "data" / "bags" / "isr_small__isr_small_gmapping__1.bag"))


@cache
def last_map() -> StampedMap:
    return read_maps(bag())[-1]


class Teammate:
    """Receives the team bus like a fusing robot would, and signals robot1's map."""

    def __init__(self, hub: MemoryHub) -> None:
        self.transport = hub.connect("observer")
        self.team = TeamMaps(Endpoint("observer", KEY))
        self.got = threading.Event()
        self.lock = threading.Lock()
        self.handle = self.transport.subscribe("mrgs/team/robot1/*", self.on_sample)

    def on_sample(self, sample: Sample) -> None:
        with self.lock:
            self.team.receive(sample.payload)
            state = self.team.get("robot1")
            if state is not None and state.map is not None and state.pose is not None:
                self.got.set()


def test_standin_drives_mapper_robot(sessions: Any,
                                     token_watch: Callable[..., Any]) -> None:
    want = last_map()
    assert want.pose is not None
    hub = MemoryHub()
    mate = Teammate(hub)
    # The tf is published before the map; wait for it however loaded the machine is.
    source = Ros2MapSource(sessions.connect(), "/robot1/map", "/tf", "/tf_static",
                           pose_wait=TIMEOUT)
    watch = token_watch(sessions.robot)
    for token in source.node.tokens():
        watch.wait_for(lambda k, t=token: k == t, TIMEOUT)
    cfg = NodeConfig("robot1", "team", KEY, mode="mapper", speed=0.0,
                     poses=PosePolicy(rate=20.0))
    robot = RobotNode(cfg, hub.connect("robot1"), source)
    runner = threading.Thread(target=robot.run, daemon=True)
    runner.start()
    standin = Ros2Standin(sessions.robot, namespace="/robot1")
    try:
        standin.publish_tf([tr for tr in read_tf(bag()).transforms()
                            if abs(tr.stamp - want.stamp) <= 1.0])
        standin.publish_map(want.grid)
        assert mate.got.wait(TIMEOUT), f"teammate never rebuilt robot1's map: {mate.team.rejected}"
    finally:
        source.close()
        robot.stop()
        runner.join(TIMEOUT)
        standin.close()
    with mate.lock:
        state = mate.team.get("robot1")
    assert state is not None and state.map is not None and state.pose is not None
    cropped = want.grid.crop()
    assert state.map.shape == cropped.shape
    assert (state.map.data == cropped.data).all()
    assert state.pose.distance(want.pose)[0] == pytest.approx(0.0, abs=1e-3)
    assert robot.status().map_version == 1
