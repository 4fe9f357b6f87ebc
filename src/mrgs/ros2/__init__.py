"""ROS 2 without ROS: a live SLAM node's map over Zenoh, and the team's result back.

- :mod:`~mrgs.ros2.keys`: ROS 2 names, rmw_zenoh and zenoh-bridge-ros2dds data keys.
- :mod:`~mrgs.ros2.typehash`: RIHS01 type hashes (``TypeHashNotSupported`` on Humble).
- :mod:`~mrgs.ros2.attachment`: the rmw_zenoh attachment (sequence, timestamp, GID).
- :mod:`~mrgs.ros2.liveliness`: ``@ros2_lv`` graph tokens, QoS strings, entity GIDs.
- :mod:`~mrgs.ros2.node`: an rmw_zenoh-compatible context, node, publisher, subscription.
- :mod:`~mrgs.ros2.source`: :class:`Ros2MapSource`, ``--source ros2:/robot1/map``.
- :mod:`~mrgs.ros2.publisher`: :class:`Ros2MapPublisher`, complete map and tf to ROS 2.

See ``docs/ros2.md`` for running mrgs next to a ROS 2 robot.
"""

from mrgs.ros2.attachment import Attachment, AttachmentFormat, decode_attachment
from mrgs.ros2.keys import (
    Distro,
    KeyStyle,
    bridge_key,
    dds_type_name,
    fully_qualified_name,
    topic_key,
)
from mrgs.ros2.liveliness import (
    MAP_QOS,
    TF_QOS,
    TF_STATIC_QOS,
    Entity,
    EntityKind,
    QosProfile,
    TopicInfo,
    entity_gid,
)
from mrgs.ros2.node import (
    Ros2Context,
    Ros2Message,
    Ros2Node,
    Ros2Publisher,
    Ros2Subscription,
    open_session,
)
from mrgs.ros2.publisher import Ros2MapPublisher, robot_frame
from mrgs.ros2.source import Ros2MapSource, open_ros2_source, parse_ros2_spec
from mrgs.ros2.typehash import TYPE_HASH_NOT_SUPPORTED, type_hash

__all__ = [
    "MAP_QOS",
    "TF_QOS",
    "TF_STATIC_QOS",
    "TYPE_HASH_NOT_SUPPORTED",
    "Attachment",
    "AttachmentFormat",
    "Distro",
    "Entity",
    "EntityKind",
    "KeyStyle",
    "QosProfile",
    "Ros2Context",
    "Ros2MapPublisher",
    "Ros2MapSource",
    "Ros2Message",
    "Ros2Node",
    "Ros2Publisher",
    "Ros2Subscription",
    "TopicInfo",
    "bridge_key",
    "dds_type_name",
    "decode_attachment",
    "entity_gid",
    "fully_qualified_name",
    "open_ros2_source",
    "open_session",
    "parse_ros2_spec",
    "robot_frame",
    "topic_key",
    "type_hash",
]
