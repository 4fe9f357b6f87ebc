"""Give the team's result back to the robot's ROS 2 graph, so RViz shows it.

:class:`Ros2MapPublisher` is a ROS 2 node (``/mrgs`` by default) with three
publishers, all visible to ``ros2 topic list`` through their rmw_zenoh tokens:

* the complete map, ``nav_msgs/msg/OccupancyGrid`` on ``/mrgs/complete_map`` in frame
  ``complete_map``, latched (reliable, transient local, depth 1) like map_server;
* ``/tf_static``: ``complete_map -> <robot>/map`` for every teammate whose map is merged
  (the alignment; it changes only when a merge does, and static transforms never go
  stale in RViz). Each message carries the whole set, as tf2's static broadcaster does;
* ``/tf``: ``<robot>/map -> <robot>/base_link``, each teammate's latest pose in its own
  map frame, stamped with the pose's own time (:class:`~mrgs.ros2.periodic.PeriodicTf`
  publishes them at the pose rate, not only when a fusion finishes).

Frame names follow REP 105 with one prefix per robot (``robot2/map``,
``robot2/base_link``), the usual multi-robot convention, so every teammate sits in
its own namespace of the tf tree under ``complete_map``.
"""

from __future__ import annotations

import re
import threading
import time
from collections.abc import Mapping
from typing import Any

from mrgs.errors import ConfigError
from mrgs.geometry import Pose2
from mrgs.grid import OccupancyGrid
from mrgs.io.rosmsg import GRID_MSGTYPE, TF_MSGTYPE, StampedTransform, grid_to_cdr, tf_to_cdr
from mrgs.ros2.attachment import AttachmentFormat
from mrgs.ros2.keys import Distro, KeyStyle
from mrgs.ros2.liveliness import MAP_QOS, TF_QOS, TF_STATIC_QOS
from mrgs.ros2.node import Ros2Client, Ros2Context

__all__ = ["Ros2MapPublisher", "robot_frame"]

_FRAME_TOKEN = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9_.-]*$")


def robot_frame(robot: str, frame: str) -> str:
    """``<robot>/<frame>``, e.g. ``robot2/map`` (REP 105 frame with a robot prefix).

    Raises:
        ConfigError: A robot id that cannot be a tf prefix (empty, ``/``, spaces...).
    """
    if not _FRAME_TOKEN.match(robot):
        raise ConfigError(f"robot id {robot!r} cannot prefix tf frames: use letters, digits, "
                          "'_', '-' or '.'")
    return f"{robot}/{frame}"


class Ros2MapPublisher(Ros2Client):
    """Publishes the complete map and the teammates' frames to ROS 2.

    Args:
        session: An open ``zenoh.Session``; it stays the caller's unless ``own_session``.
        topic: Complete map topic.
        tf_topic: Dynamic transforms topic.
        tf_static: Static transforms topic.
        frame: Frame of the complete map.
        domain_id: ``ROS_DOMAIN_ID``.
        style: ``rmw_zenoh`` or ``bridge`` keys.
        distro: ROS 2 distribution of the robot.
        namespace: Namespace of the node (relative topics resolve against it).
        node_name: Node name in the ROS graph.
        attachment_format: ``compact`` (rmw_zenoh since Humble 0.1.2 / Jazzy 0.2.4 /
            Rolling 0.6.0) or ``keyed`` (older 1.x releases).
        own_session: Close ``session`` with the publisher.
    """

    def __init__(
        self,
        session: Any,
        topic: str = "/mrgs/complete_map",
        tf_topic: str = "/tf",
        tf_static: str = "/tf_static",
        frame: str = "complete_map",
        domain_id: int = 0,
        style: KeyStyle | str = KeyStyle.RMW_ZENOH,
        distro: Distro | str = Distro.JAZZY,
        *,
        namespace: str = "/",
        node_name: str = "mrgs",
        attachment_format: AttachmentFormat | str = AttachmentFormat.COMPACT,
        own_session: bool = False,
    ) -> None:
        context = Ros2Context(session, domain_id, distro, style,
                              attachment_format=attachment_format)
        super().__init__(context, node_name, namespace, own_session)
        self.frame = frame
        self._lock = threading.Lock()
        self._alignments: dict[str, Pose2] = {}
        self.map_publisher = self.node.create_publisher(topic, GRID_MSGTYPE, MAP_QOS)
        self.tf_publisher = self.node.create_publisher(tf_topic, TF_MSGTYPE, TF_QOS)
        self.tf_static_publisher = self.node.create_publisher(tf_static, TF_MSGTYPE,
                                                              TF_STATIC_QOS)

    def publish_map(self, grid: OccupancyGrid, stamp: float | None = None) -> None:
        """Publish the complete map (latched) in :attr:`frame`; ``stamp`` defaults to now."""
        when = time.time() if stamp is None else stamp
        self.map_publisher.publish(grid_to_cdr(grid, self.frame, when))

    def publish_alignments(self, alignments: Mapping[str, Pose2],
                           stamp: float | None = None) -> list[StampedTransform]:
        """Latch ``complete_map -> <robot>/map`` for each robot (the whole set each time).

        Args:
            alignments: Robot id to the pose of its map frame in the complete map; robots
                absent keep their last alignment.
            stamp: Header stamp; defaults to now.

        Returns:
            The transforms sent.
        """
        when = time.time() if stamp is None else stamp
        with self._lock:
            for robot, pose in alignments.items():
                robot_frame(robot, "map")
                self._alignments[robot] = pose
            current = sorted(self._alignments.items())
        transforms = [StampedTransform(self.frame, robot_frame(r, "map"), when, pose)
                      for r, pose in current]
        self.tf_static_publisher.publish(tf_to_cdr(transforms))
        return transforms

    def publish_poses(self, poses: Mapping[str, Pose2 | None], stamp: float | None = None,
                      base_frame: str = "base_link",
                      stamps: Mapping[str, float] | None = None) -> list[StampedTransform]:
        """Publish ``<robot>/map -> <robot>/<base_frame>`` for each robot with a pose.

        Args:
            poses: Robot id to its pose in its own map frame.
            stamp: Header stamp of robots without their own in ``stamps``; default now.
            base_frame: The robot frame.
            stamps: Robot id to the time its pose was true.

        Returns:
            The transforms sent (nothing is sent when no robot has a pose).
        """
        when = time.time() if stamp is None else stamp
        own = stamps or {}
        transforms = [
            StampedTransform(robot_frame(r, "map"), robot_frame(r, base_frame),
                             own.get(r, when), pose)
            for r, pose in sorted(poses.items()) if pose is not None
        ]
        if transforms:
            self.tf_publisher.publish(tf_to_cdr(transforms))
        return transforms

    def publish_team(self, grid: OccupancyGrid | None, alignments: Mapping[str, Pose2],
                     poses: Mapping[str, Pose2 | None], stamp: float | None = None) -> None:
        """Publish map (if given), alignments and poses with one stamp."""
        when = time.time() if stamp is None else stamp
        if grid is not None:
            self.publish_map(grid, when)
        if alignments:
            self.publish_alignments(alignments, when)
        self.publish_poses(poses, when)
