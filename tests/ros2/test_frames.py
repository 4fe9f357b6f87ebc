"""Choosing the robot's tf frame when nobody named it: REP 105 and namespaced frames."""

from __future__ import annotations

import logging
from collections.abc import Callable
from typing import Any

import pytest

from mrgs.io.rosmsg import StampedTransform
from mrgs.ros2.frames import choose_base_frame, topic_namespace
from mrgs.ros2.source import Ros2MapSource

from .standin import Ros2Standin
from .test_source import TIMEOUT, bag_maps, transforms_near, wait_subscribed

REP105 = [("map", "odom"), ("odom", "base_link"), ("base_link", "laser")]


def prefixed(prefix: str, edges: list[tuple[str, str]]) -> list[tuple[str, str]]:
    """The robot's frames under a prefix, the map frame shared (``map -> robot1/odom``)."""
    def name(f: str) -> str:
        return f if f == "map" else f"{prefix}/{f}"
    return [(name(p), name(c)) for p, c in edges]


def test_base_link_itself_wins() -> None:
    assert choose_base_frame(REP105, "map").frame == "base_link"


def test_the_one_base_link_under_the_map() -> None:
    choice = choose_base_frame(prefixed("robot1", REP105), "map")
    assert choice.frame == "robot1/base_link"   # not the laser, although it is the leaf
    assert "robot1/laser" in choice.seen


def test_the_one_leaf_without_a_base_link() -> None:
    edges = [("map", "r/odom"), ("r/odom", "r/base_footprint")]
    assert choose_base_frame(edges, "map").frame == "r/base_footprint"


def test_several_robots_are_told_apart_by_the_topic_namespace() -> None:
    edges = prefixed("robot1", REP105) + prefixed("robot2", REP105)
    assert choose_base_frame(edges, "map", "robot2").frame == "robot2/base_link"
    ambiguous = choose_base_frame(edges, "map", "")
    assert ambiguous.frame is None and "several base_link" in ambiguous.reason
    leaves = choose_base_frame([("map", "a"), ("map", "b")], "map")
    assert leaves.frame is None and "several leaf" in leaves.reason


def test_nothing_under_the_map_frame() -> None:
    assert "not on /tf" in choose_base_frame([], "map").reason
    other = choose_base_frame([("world", "robot1/odom")], "map")
    assert other.frame is None and other.seen == ["robot1/odom", "world"]
    assert "no frame under it" in choose_base_frame([("odom", "map")], "map").reason


def test_topic_namespace() -> None:
    assert topic_namespace("/robot1/map") == "robot1"
    assert topic_namespace("/map") == ""
    assert topic_namespace("/a/b/map") == "a/b"


def _renamed(prefix: str, transforms: list[StampedTransform]) -> list[StampedTransform]:
    def name(f: str) -> str:
        return f if f == "map" else f"{prefix}/{f}"
    return [StampedTransform(name(t.parent), name(t.child), t.stamp, t.pose) for t in transforms]


def test_namespaced_frames_give_the_pose_without_any_option(
        sessions: Any, token_watch: Callable[[Any], Any], caplog: pytest.LogCaptureFixture
) -> None:
    """A third-party robot: ``map -> robot1/odom -> robot1/base_link -> robot1/laser``."""
    standin = Ros2Standin(sessions.robot, namespace="/robot1")
    caplog.set_level(logging.INFO, logger="mrgs.ros2.source")
    with Ros2MapSource(sessions.connect(), "/robot1/map", "/tf", None,
                       pose_wait=TIMEOUT) as source:
        wait_subscribed(token_watch(sessions.robot), source)
        for want in bag_maps():
            standin.publish_tf(_renamed("robot1", transforms_near(want.stamp)))
            standin.publish_map(want.grid)
            got = source.get(TIMEOUT)
            assert got is not None and got.pose is not None and want.pose is not None
            assert got.pose.distance(want.pose)[0] < 1e-9
    standin.close()
    chosen = [r.getMessage() for r in caplog.records if "robot pose from tf frame" in r.message]
    assert chosen == ["ROS 2 /robot1/map: robot pose from tf frame robot1/base_link "
                      "(the base_link under map)"]


def test_one_warning_names_the_frames_when_ambiguous(
        sessions: Any, token_watch: Callable[[Any], Any], caplog: pytest.LogCaptureFixture
) -> None:
    standin = Ros2Standin(sessions.robot, namespace="/")
    with Ros2MapSource(sessions.connect(), "/map", "/tf", None, pose_wait=0.5) as source:
        wait_subscribed(token_watch(sessions.robot), source)
        for want in bag_maps()[:2]:
            near = transforms_near(want.stamp)
            standin.publish_tf(_renamed("robot1", near) + _renamed("robot2", near))
            standin.publish_map(want.grid, topic="/map")
            got = source.get(TIMEOUT)
            assert got is not None and got.pose is None
    standin.close()
    warnings = [r.getMessage() for r in caplog.records if r.levelno == logging.WARNING
                and r.name == "mrgs.ros2.source"]
    assert len(warnings) == 1, warnings
    assert "several base_link frames" in warnings[0]
    assert "robot1/base_link" in warnings[0] and "robot2/laser" in warnings[0]
    assert "?base_frame=" in warnings[0]
