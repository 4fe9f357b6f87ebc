"""The stand-in's traffic is the documented rmw_zenoh format, byte for byte."""

from __future__ import annotations

import struct
import threading
from collections.abc import Callable
from typing import Any

import numpy as np

import mrgs.ros2
from mrgs.geometry import Pose2
from mrgs.grid import OccupancyGrid
from mrgs.io.rosmsg import cdr_to_grid
from mrgs.ros2.liveliness import MAP_QOS, Entity, EntityKind, TopicInfo

from .standin import Ros2Standin

GRID_HASH = "RIHS01_8d348150c12913a31ee0ec170fbf25089e4745d17035792a1ba94d6f0bc0cfc7"


def test_standin_wire_format(sessions: Any, token_watch: Callable[..., Any]) -> None:
    got: list[Any] = []
    arrived = threading.Event()

    def on_sample(sample: Any) -> None:
        got.append(sample)
        arrived.set()

    observer = sessions.connect()
    sub = observer.declare_subscriber("0/robot1/**", on_sample)
    tokens = token_watch(observer)
    ready = observer.liveliness().declare_token("test/observer")
    token_watch(sessions.robot, "test/**").wait_for(lambda k: k == "test/observer")

    standin = Ros2Standin(sessions.robot, namespace="/robot1")
    grid = OccupancyGrid(np.zeros((3, 4), np.int8), 0.1, Pose2(1.0, 2.0, 0.0), "map", 5.0)
    standin.publish_map(grid)
    zid = str(sessions.robot.info.zid())
    assert standin.key("map") == f"0/robot1/map/nav_msgs::msg::dds_::OccupancyGrid_/{GRID_HASH}"
    assert standin.node_token == f"@ros2_lv/0/{zid}/0/0/NN/%/%robot1/slam_toolbox"
    token = standin.publisher_token("map")
    assert token == (f"@ros2_lv/0/{zid}/0/1/MP/%/%robot1/slam_toolbox/%robot1%map/"
                     f"nav_msgs::msg::dds_::OccupancyGrid_/{GRID_HASH}/:1:,1:,:,:,,")
    # mrgs.ros2 builds the same token independently.
    node = Entity(0, zid, 0, 0, EntityKind.NODE, "/", "/robot1", "slam_toolbox")
    topic = TopicInfo("/robot1/map", "nav_msgs::msg::dds_::OccupancyGrid_", GRID_HASH, MAP_QOS)
    assert node.key() == standin.node_token
    assert node.with_topic(EntityKind.PUBLISHER, 1, topic).key() == token
    assert tokens.wait_for(lambda k: k == token) == token

    assert arrived.wait(15.0)
    sample = got[0]
    payload = sample.payload.to_bytes()
    assert payload[:4] == b"\x00\x01\x00\x00"
    assert cdr_to_grid(payload).equals(grid)
    seq, _, length, gid = struct.unpack("<qqB16s", sample.attachment.to_bytes())
    assert (seq, length) == (1, 16)
    assert gid == node.with_topic(EntityKind.PUBLISHER, 1, topic).gid()
    standin.close()
    ready.undeclare()
    sub.undeclare()


def test_public_names() -> None:
    for name in mrgs.ros2.__all__:
        assert hasattr(mrgs.ros2, name), name
    assert sorted(mrgs.ros2.__all__) == sorted(set(mrgs.ros2.__all__))
