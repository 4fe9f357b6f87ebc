"""What mrgs publishes to ROS 2, checked with rosbags and raw Zenoh (not mrgs.ros2)."""

from __future__ import annotations

import math
import struct
import threading
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest
import xxhash
from rosbags.typesys import Stores, get_typestore
from zenoh import ext

from mrgs.errors import ConfigError
from mrgs.geometry import Pose2
from mrgs.grid import OccupancyGrid
from mrgs.ros2.publisher import Ros2MapPublisher, robot_frame

TIMEOUT = 15.0
GRID_KEY = ("0/mrgs/complete_map/nav_msgs::msg::dds_::OccupancyGrid_/"
            "RIHS01_8d348150c12913a31ee0ec170fbf25089e4745d17035792a1ba94d6f0bc0cfc7")
TF_SUFFIX = ("tf2_msgs::msg::dds_::TFMessage_/"
             "RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087")


class Collector:
    """Raw Zenoh samples by key; wait for a count."""

    def __init__(self) -> None:
        self.samples: dict[str, list[tuple[bytes, bytes | None]]] = {}
        self.cond = threading.Condition()

    def __call__(self, sample: Any) -> None:
        att = None if sample.attachment is None else sample.attachment.to_bytes()
        with self.cond:
            self.samples.setdefault(str(sample.key_expr), []).append(
                (sample.payload.to_bytes(), att))
            self.cond.notify_all()

    def wait(self, key: str, count: int = 1) -> list[tuple[bytes, bytes | None]]:
        with self.cond:
            ok = self.cond.wait_for(lambda: len(self.samples.get(key, ())) >= count, TIMEOUT)
        assert ok, f"no {count} samples on {key}; got {list(self.samples)}"
        return self.samples[key]


def complete_map() -> OccupancyGrid:
    data = np.full((40, 60), -1, np.int8)
    data[5:30, 10:50] = 0
    data[5, 10:50] = 100
    return OccupancyGrid(data, 0.05, Pose2(-1.5, -1.0, 0.0), "map", 10.0)


def test_map_tf_keys_tokens_and_payloads(sessions: Any,
                                         token_watch: Callable[..., Any]) -> None:
    observer = sessions.connect()
    collector = Collector()
    sub = observer.declare_subscriber("0/**", collector)
    ready = observer.liveliness().declare_token("test/observer")
    tokens = token_watch(observer)
    token_watch(sessions.robot, "test/**").wait_for(lambda k: k == "test/observer", TIMEOUT)

    grid = complete_map()
    with Ros2MapPublisher(sessions.robot) as pub:
        zid = str(sessions.robot.info.zid())
        node = tokens.wait_for(lambda k: "/NN/" in k)
        assert node == f"@ros2_lv/0/{zid}/0/0/NN/%/%/mrgs"
        map_token = tokens.wait_for(lambda k: "%mrgs%complete_map" in k)
        assert map_token == (f"@ros2_lv/0/{zid}/0/1/MP/%/%/mrgs/%mrgs%complete_map/"
                             + GRID_KEY.split("/", 3)[3] + "/:1:,1:,:,:,,")
        tf_token = tokens.wait_for(lambda k: "/%tf/" in k)
        assert tf_token == f"@ros2_lv/0/{zid}/0/2/MP/%/%/mrgs/%tf/{TF_SUFFIX}/::,100:,:,:,,"
        static_token = tokens.wait_for(lambda k: "/%tf_static/" in k)
        assert static_token.endswith(f"/%tf_static/{TF_SUFFIX}/:1:,1:,:,:,,")

        pub.publish_team(grid, {"robot2": Pose2(3.0, -2.0, math.pi / 2)},
                         {"robot2": Pose2(1.0, 0.5, 0.25), "robot3": None}, stamp=42.5)
        pub.publish_map(grid, stamp=43.0)

        store = get_typestore(Stores.ROS2_JAZZY)
        samples = collector.wait(GRID_KEY, 2)
        for i, (payload, att) in enumerate(samples, start=1):
            assert payload[:4] == b"\x00\x01\x00\x00"  # CDR little-endian header
            msg = store.deserialize_cdr(payload, "nav_msgs/msg/OccupancyGrid")
            assert msg.header.frame_id == "complete_map"
            assert (msg.info.width, msg.info.height) == (60, 40)
            assert msg.info.resolution == pytest.approx(0.05)
            assert msg.info.origin.position.x == pytest.approx(-1.5)
            assert np.array_equal(np.asarray(msg.data).reshape(40, 60), grid.data)
            assert att is not None and len(att) == 33
            seq, stamp_ns, gid_len, gid = struct.unpack("<qqB16s", att)
            assert (seq, gid_len) == (i, 16)
            assert stamp_ns > 1_600_000_000 * 10**9
            assert gid == xxhash.xxh3_128_intdigest(map_token.encode()).to_bytes(16, "little")
        assert samples[0][0] != samples[1][0]  # the stamps differ

        (payload, _), = collector.wait(f"0/tf_static/{TF_SUFFIX}")
        msg = store.deserialize_cdr(payload, "tf2_msgs/msg/TFMessage")
        (tr,) = msg.transforms
        assert (tr.header.frame_id, tr.child_frame_id) == ("complete_map", "robot2/map")
        assert (tr.header.stamp.sec, tr.header.stamp.nanosec) == (42, 500_000_000)
        assert (tr.transform.translation.x, tr.transform.translation.y) == (3.0, -2.0)
        assert tr.transform.rotation.z == pytest.approx(math.sin(math.pi / 4))

        (payload, _), = collector.wait(f"0/tf/{TF_SUFFIX}")
        (tr,) = store.deserialize_cdr(payload, "tf2_msgs/msg/TFMessage").transforms
        assert (tr.header.frame_id, tr.child_frame_id) == ("robot2/map", "robot2/base_link")
        assert tr.transform.translation.x == 1.0

        # A late transient-local subscriber (RViz's map display) gets the latched map.
        late = Collector()
        late_sub = ext.declare_advanced_subscriber(
            sessions.connect(), GRID_KEY, late,
            history=ext.HistoryConfig(detect_late_publishers=True, max_samples=1))
        (payload, _), = late.wait(GRID_KEY)
        assert payload == samples[1][0]
        late_sub.undeclare()
    # Leaving the graph withdraws the tokens.
    for token in (node, map_token, tf_token, static_token):
        tokens.wait_gone(token, TIMEOUT)
    ready.undeclare()
    sub.undeclare()


def test_alignments_accumulate(sessions: Any) -> None:
    with Ros2MapPublisher(sessions.robot, node_name="mrgs_robot1", namespace="/robot1",
                          distro="humble", attachment_format="keyed") as pub:
        assert pub.map_publisher.key.endswith("/TypeHashNotSupported")
        assert pub.context.attachment_format == "keyed"
        assert pub.map_publisher.key.startswith("0/mrgs/complete_map/")
        first = pub.publish_alignments({"robot2": Pose2(1, 2, 0)}, stamp=1.0)
        second = pub.publish_alignments({"robot3": Pose2(0, 0, 1)}, stamp=2.0)
        assert [t.child for t in first] == ["robot2/map"]
        assert [t.child for t in second] == ["robot2/map", "robot3/map"]
        assert all(t.stamp == 2.0 for t in second)
        assert pub.publish_poses({"robot2": None}) == []
        assert "/%robot1/mrgs_robot1/" in pub.map_publisher.token


def test_robot_frame_names() -> None:
    assert robot_frame("robot2", "base_link") == "robot2/base_link"
    for bad in ("", "a b", "/r", "r/x"):
        with pytest.raises(ConfigError):
            robot_frame(bad, "map")


def test_periodic_tf_publishes_fresh_poses_with_their_own_stamps(sessions: Any) -> None:
    from mrgs.node.poses import StampedPose
    from mrgs.ros2.periodic import PeriodicTf

    observer = sessions.connect()
    collector = Collector()
    sub = observer.declare_subscriber(f"0/tf/{TF_SUFFIX}", collector)
    team = {"robot2": StampedPose(Pose2(1.0, 0.0, 0.0), 100.25)}
    with Ros2MapPublisher(sessions.robot) as pub:
        periodic = PeriodicTf(pub, lambda: dict(team), rate=50.0)
        # the subscription takes a moment to reach the publisher: tick until one arrives
        for _ in range(int(TIMEOUT / 0.1)):
            periodic._stamps.clear()
            periodic.tick()
            with collector.cond:
                if collector.cond.wait_for(lambda: bool(collector.samples), 0.1):
                    break
        assert periodic.tick() == []  # nothing newer: no repeated stamp for tf2
        team["robot3"] = StampedPose(Pose2(0.0, 2.0, 0.0), 101.5)
        team["robot2"] = StampedPose(Pose2(1.5, 0.0, 0.0), 101.0)
        sent = periodic.tick()
        assert [(t.child, t.stamp) for t in sent] == [("robot2/base_link", 101.0),
                                                       ("robot3/base_link", 101.5)]
        periodic.close()
        store = get_typestore(Stores.ROS2_JAZZY)
        payload, _ = collector.wait(f"0/tf/{TF_SUFFIX}", 2)[-1]
        msg = store.deserialize_cdr(payload, "tf2_msgs/msg/TFMessage")
        stamps = [(t.header.stamp.sec, t.header.stamp.nanosec) for t in msg.transforms]
        assert stamps == [(101, 0), (101, 500_000_000)]
        assert msg.transforms[1].transform.translation.y == 2.0
    sub.undeclare()
