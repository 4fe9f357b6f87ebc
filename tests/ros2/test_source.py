"""Ros2MapSource against the stand-in ROS 2 node, over real Zenoh sessions on loopback."""

from __future__ import annotations

from collections.abc import Callable
from functools import cache
from importlib.resources import files
from pathlib import Path
from typing import Any

import pytest

from mrgs.errors import ConfigError
from mrgs.geometry import Pose2
from mrgs.io.bag import StampedMap, read_maps, read_tf
from mrgs.io.rosmsg import StampedTransform
from mrgs.node.sources import SourceMap
from mrgs.ros2.source import Ros2MapSource, open_ros2_source, parse_ros2_spec

from .standin import Ros2Standin

TIMEOUT = 15.0


@cache
def bag() -> Path:
    return Path(str(files("mrgs") / "data" / "bags" / "isr_small__isr_small_gmapping__1.bag"))


@cache
def bag_maps() -> list[StampedMap]:
    maps = read_maps(bag())
    return [maps[0], maps[11], maps[-1]]


@cache
def bag_transforms() -> list[StampedTransform]:
    return list(read_tf(bag()).transforms())


def transforms_near(stamp: float, window: float = 1.0) -> list[StampedTransform]:
    return [tr for tr in bag_transforms() if abs(tr.stamp - stamp) <= window]


def wait_subscribed(watch: Any, source: Ros2MapSource) -> None:
    """Wait until the stand-in's session sees every subscription of ``source``."""
    for token in source.node.tokens():
        watch.wait_for(lambda k, t=token: k == t, TIMEOUT)


def assert_same(got: SourceMap | None, want: StampedMap) -> None:
    assert got is not None, "no map received"
    assert got.grid.equals(want.grid)
    assert got.grid.frame_id == want.grid.frame_id == "map"
    assert got.stamp == pytest.approx(want.stamp, abs=1e-9)
    assert got.pose is not None and want.pose is not None
    assert got.pose.distance(want.pose)[0] < 1e-9
    assert got.pose.distance(want.pose)[1] < 1e-9


def test_receives_bag_maps_and_poses(sessions: Any,
                                     token_watch: Callable[[Any], Any]) -> None:
    standin = Ros2Standin(sessions.robot, namespace="/robot1")
    with Ros2MapSource(sessions.connect(), "/robot1/map", "/tf", None,
                       pose_wait=TIMEOUT) as source:
        wait_subscribed(token_watch(sessions.robot), source)
        for want in bag_maps():
            standin.publish_tf(transforms_near(want.stamp))
            standin.publish_map(want.grid)
            assert_same(source.get(TIMEOUT), want)
        assert source.key == standin.key("map")
        assert source.rejected == 0 and source.map_subscription.rejected == 0
    standin.close()


def test_late_joiner_gets_latched_map_and_static_tf(
        sessions: Any, token_watch: Callable[[Any], Any]) -> None:
    standin = Ros2Standin(sessions.robot, namespace="/robot1")
    first, _, last = bag_maps()
    standin.publish_map(first.grid)
    standin.publish_map(last.grid)
    assert last.pose is not None
    standin.publish_tf_static([StampedTransform("map", "base_link", last.stamp, last.pose)])
    watch = token_watch(sessions.robot)
    watch.wait_for(lambda k: k == standin.publisher_token("/tf_static"), TIMEOUT)
    # The source starts after the SLAM node published: only the cache can deliver.
    with Ros2MapSource(sessions.connect(), "/robot1/map", "/tf", "/tf_static",
                       pose_wait=TIMEOUT) as source:
        got = source.get(TIMEOUT)
        assert got is not None and got.grid.equals(last.grid)
        # The static transform may land a moment after the map: wait for it.
        pose = source.wait_pose("map", last.stamp, TIMEOUT)
        assert pose == last.pose
        assert source.get(timeout=0.2) is None  # only the last sample is cached (depth 1)
    standin.close()


@pytest.mark.parametrize(("distro", "bridge"), [("humble", False), ("kilted", False),
                                                ("jazzy", True)])
def test_distros_and_bridge(sessions: Any, token_watch: Callable[[Any], Any],
                            distro: str, bridge: bool) -> None:
    want = bag_maps()[1]
    standin = Ros2Standin(sessions.robot, namespace="/robot1", distro=distro, bridge=bridge)
    standin.publish_map(want.grid)
    spec = f"ros2:/robot1/map?distro={distro}" + ("&style=bridge" if bridge else "")
    with open_ros2_source(spec, tf=None, session=sessions.connect()) as source:
        got = source.get(TIMEOUT)
        assert got is not None and got.grid.equals(want.grid)
        assert source.key == standin.key("map")
        assert ("TypeHashNotSupported" in source.key) == (distro == "humble" and not bridge)
        assert got.pose is None
    standin.close()


def test_bad_messages_are_dropped_and_counted(
        sessions: Any, token_watch: Callable[[Any], Any]) -> None:
    standin = Ros2Standin(sessions.robot, namespace="/robot1")
    want = bag_maps()[0]
    with Ros2MapSource(sessions.connect(), "/robot1/map", None, None) as source:
        wait_subscribed(token_watch(sessions.robot), source)
        standin.publish_map(want.grid)
        assert source.get(TIMEOUT) is not None
        sessions.robot.put(source.key, b"\x00\x01\x00\x00")  # no attachment
        standin._topics["/robot1/map"].put(b"\x00\x01\x00\x00garbage")  # not a grid
        standin.publish_map(want.grid)
        got = source.get(TIMEOUT)
        assert got is not None and got.grid.equals(want.grid)
        assert source.map_subscription.rejected == 1
        assert source.rejected == 1
    standin.close()


def test_parse_spec() -> None:
    assert parse_ros2_spec("ros2:/robot1/map") == ("/robot1/map", {})
    assert parse_ros2_spec("ros2:/map?domain=3&distro=humble") == (
        "/map", {"domain": "3", "distro": "humble"})
    for bad in ("bag:/x", "ros2:", "ros2:/map?colour=red", "/map"):
        with pytest.raises(ConfigError):
            parse_ros2_spec(bad)
    for bad in ("ros2:/map?domain=x", "ros2:/map?distro=iron_man", "ros2:/map?style=dds"):
        with pytest.raises(ConfigError):
            open_ros2_source(bad, session=object())
    with pytest.raises(ConfigError, match="--tf"):
        open_ros2_source("ros2:/map", tf="ros2:/tf?domain=1", session=object())


def test_pose_is_none_without_tf(sessions: Any) -> None:
    with Ros2MapSource(sessions.connect(), "/robot1/map") as source:
        assert source.pose_at("map", 0.0) is None
        assert source.get(timeout=0.05) is None
    assert Pose2() == Pose2(0.0, 0.0, 0.0)


def test_iterate_stops_on_event(sessions: Any) -> None:
    import threading

    stop = threading.Event()
    stop.set()
    with Ros2MapSource(sessions.connect(), "/robot1/map", None, None) as source:
        assert list(source.iterate(stop)) == []
    assert list(source) == []  # closed: iteration ends at once


def test_bad_source_options(sessions: Any) -> None:
    session = sessions.connect()
    with pytest.raises(ConfigError, match="tf_window"):
        Ros2MapSource(session, tf_window=-1.0)
    with pytest.raises(ConfigError, match="invalid ROS 2 name"):
        Ros2MapSource(session, "/robot 1/map")


def test_keyed_attachment_of_older_rmw_zenoh(sessions: Any) -> None:
    from mrgs.io.rosmsg import GRID_MSGTYPE, grid_to_cdr
    from mrgs.ros2.liveliness import MAP_QOS
    from mrgs.ros2.node import Ros2Context

    want = bag_maps()[0]
    node = Ros2Context(sessions.robot, attachment_format="keyed").node("old_slam", "/robot1")
    pub = node.create_publisher("map", GRID_MSGTYPE, MAP_QOS)
    pub.publish(grid_to_cdr(want.grid, "map", want.stamp), source_timestamp_ns=123)
    with Ros2MapSource(sessions.connect(), "/robot1/map", None, None) as source:
        got = source.get(TIMEOUT)
        assert got is not None and got.grid.equals(want.grid)
    node.close()


def test_live_tf_becomes_a_pose_stream(sessions: Any,
                                       token_watch: Callable[[Any], Any]) -> None:
    from mrgs.node.sources import SourcePose

    want = bag_maps()[1]
    standin = Ros2Standin(sessions.robot, namespace="/robot1")
    with Ros2MapSource(sessions.connect(), "/robot1/map", "/tf", None, map_frame="map",
                       pose_wait=TIMEOUT) as source:
        wait_subscribed(token_watch(sessions.robot), source)
        assert source.latest_pose() is None
        later = [tr for tr in bag_transforms() if want.stamp <= tr.stamp <= want.stamp + 3.0]
        standin.publish_tf(transforms_near(want.stamp) + later)
        got: list[SourcePose] = []
        stop = __import__("threading").Event()
        for item in source.iterate(stop, poll=0.1, pose_period=0.05):
            if isinstance(item, SourcePose):
                got.append(item)
                stop.set()
        (pose,) = got
        newest = max(tr.stamp for tr in later if tr.child.endswith("base_link"))
        assert pose.stamp == pytest.approx(newest)
        ref = read_tf(bag()).lookup("map", "base_link", newest)
        assert ref is not None and pose.pose.distance(ref)[0] < 1e-6
        assert source.latest_pose() is None  # yielded once per new stamp
    standin.close()
