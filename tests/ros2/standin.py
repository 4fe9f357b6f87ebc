"""A stand-in for a ROS 2 SLAM node on ``rmw_zenoh_cpp``, for tests without ROS.

It produces the traffic a real node would, written down *directly from rmw_zenoh's
documentation* (docs/design.md and ``liveliness_utils.cpp``) rather than through the
rest of :mod:`mrgs.ros2`, so that tests of :class:`~mrgs.ros2.source.Ros2MapSource`
check mrgs against the documented format, not against itself:

* data key ``<domain>/<topic>/<pkg>::msg::dds_::<Type>_/<hash>``, with the published
  RIHS01 hashes (``TypeHashNotSupported`` for Humble);
* CDR payload with its 4-byte encapsulation header (rosbags' serializer);
* the 33-byte attachment ``<q q`` + ``0x10`` + GID, sequence numbers from 1;
* ``@ros2_lv`` tokens for the node and each publisher, GID = XXH3-128 of the token;
* transient local topics (``/map``, ``/tf_static``) on an advanced publisher with a
  cache of depth 1 and publisher detection, as rmw_zenoh declares them.

With ``bridge=True`` it behaves like zenoh-bridge-ros2dds instead (key = topic name
without the leading ``/``, raw CDR, no attachment, no tokens).
"""

from __future__ import annotations

import itertools
import struct
import time
from collections.abc import Sequence
from typing import Any

from mrgs.grid import OccupancyGrid
from mrgs.io.rosmsg import StampedTransform, grid_to_cdr, tf_to_cdr

__all__ = ["PUBLISHED_HASHES", "Ros2Standin"]

PUBLISHED_HASHES = {
    "nav_msgs/msg/OccupancyGrid":
        "RIHS01_8d348150c12913a31ee0ec170fbf25089e4745d17035792a1ba94d6f0bc0cfc7",
    "tf2_msgs/msg/TFMessage":
        "RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087",
    "std_msgs/msg/String":
        "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18",
}
"""Type hashes as published by ROS 2 Jazzy (``ros2 topic info -v``, rmw_zenoh docs)."""

_DDS_TYPES = {
    "nav_msgs/msg/OccupancyGrid": "nav_msgs::msg::dds_::OccupancyGrid_",
    "tf2_msgs/msg/TFMessage": "tf2_msgs::msg::dds_::TFMessage_",
    "std_msgs/msg/String": "std_msgs::msg::dds_::String_",
}
_LATCHED_QOS = ":1:,1:,:,:,,"  # reliable, transient local, keep last 1
_TF_QOS = "::,100:,:,:,,"  # reliable, volatile, keep last 100


class _Topic:
    def __init__(self, standin: Ros2Standin, topic: str, msgtype: str, latched: bool) -> None:
        import xxhash
        import zenoh
        from zenoh import ext

        self.standin = standin
        self.seq = itertools.count(1)
        if standin.bridge:
            self.key = topic.lstrip("/")
            self.token = None
        else:
            hash_ = "TypeHashNotSupported" if standin.distro == "humble" else \
                PUBLISHED_HASHES[msgtype]
            self.key = f"{standin.domain_id}/{topic.lstrip('/')}/{_DDS_TYPES[msgtype]}/{hash_}"
            self.token = (
                f"@ros2_lv/{standin.domain_id}/{standin.zid}/{standin.node_id}/"
                f"{standin.next_id()}/MP/%/{standin.namespace.replace('/', '%')}/"
                f"{standin.node_name}/{topic.replace('/', '%')}/{_DDS_TYPES[msgtype]}/{hash_}/"
                f"{_LATCHED_QOS if latched else _TF_QOS}"
            )
        options: dict[str, Any] = {"reliability": zenoh.Reliability.RELIABLE}
        if latched:
            options.update(cache=ext.CacheConfig(1), publisher_detection=True,
                           sample_miss_detection=ext.MissDetectionConfig(
                               heartbeat=None, sporadic_heartbeat=0.5))
        self.publisher = ext.declare_advanced_publisher(standin.session, self.key, **options)
        self.liveliness = None
        self.gid = b""
        if self.token is not None:
            self.liveliness = standin.session.liveliness().declare_token(self.token)
            self.gid = xxhash.xxh3_128_intdigest(self.token.encode()).to_bytes(16, "little")

    def put(self, payload: bytes) -> None:
        attachment = None
        if not self.standin.bridge:
            attachment = struct.pack("<qqB16s", next(self.seq), time.time_ns(), 16, self.gid)
        self.publisher.put(payload, attachment=attachment)

    def close(self) -> None:
        for entity in (self.liveliness, self.publisher):
            if entity is not None:
                entity.undeclare()


class Ros2Standin:
    """A fake ROS 2 node publishing ``map``, ``/tf`` and ``/tf_static`` like rmw_zenoh.

    Args:
        session: An open ``zenoh.Session``.
        node_name: The node name (``slam_toolbox``).
        namespace: The node namespace (``/robot1``); relative topics join it.
        domain_id: ``ROS_DOMAIN_ID``.
        distro: ``humble`` (no type hash) or a later distribution.
        bridge: Emulate zenoh-bridge-ros2dds instead of rmw_zenoh.
    """

    def __init__(self, session: Any, node_name: str = "slam_toolbox",
                 namespace: str = "/robot1", domain_id: int = 0, distro: str = "jazzy",
                 bridge: bool = False) -> None:
        self.session = session
        self.namespace = namespace
        self.domain_id = domain_id
        self.distro = distro
        self.bridge = bridge
        self._ids = itertools.count()
        self.node_id = self.next_id()
        self.node_name = node_name
        self.zid = str(session.info.zid())
        self.node_token = (f"@ros2_lv/{domain_id}/{self.zid}/{self.node_id}/{self.node_id}/NN/%/"
                           f"{namespace.replace('/', '%')}/{node_name}")
        self._node_liveliness = None if bridge else \
            session.liveliness().declare_token(self.node_token)
        self._topics: dict[str, _Topic] = {}

    def next_id(self) -> int:
        """Next entity id of this context."""
        return next(self._ids)

    def _topic(self, topic: str, msgtype: str, latched: bool) -> _Topic:
        name = topic if topic.startswith("/") else f"{self.namespace.rstrip('/')}/{topic}"
        if name not in self._topics:
            self._topics[name] = _Topic(self, name, msgtype, latched)
        return self._topics[name]

    def publisher_token(self, topic: str) -> str | None:
        """The liveliness token of an already advertised topic."""
        name = topic if topic.startswith("/") else f"{self.namespace.rstrip('/')}/{topic}"
        return self._topics[name].token

    def key(self, topic: str) -> str:
        """The Zenoh key of an already advertised topic."""
        name = topic if topic.startswith("/") else f"{self.namespace.rstrip('/')}/{topic}"
        return self._topics[name].key

    def publish_map(self, grid: OccupancyGrid, topic: str = "map", frame_id: str = "map",
                    stamp: float | None = None) -> None:
        """Publish a latched ``nav_msgs/msg/OccupancyGrid``."""
        payload = grid_to_cdr(grid, frame_id, grid.stamp if stamp is None else stamp)
        self._topic(topic, "nav_msgs/msg/OccupancyGrid", latched=True).put(payload)

    def publish_tf(self, transforms: Sequence[StampedTransform], topic: str = "/tf") -> None:
        """Publish a ``tf2_msgs/msg/TFMessage`` on ``/tf`` (volatile, depth 100)."""
        self._topic(topic, "tf2_msgs/msg/TFMessage", latched=False).put(
            tf_to_cdr(list(transforms)))

    def publish_tf_static(self, transforms: Sequence[StampedTransform],
                          topic: str = "/tf_static") -> None:
        """Publish a latched ``tf2_msgs/msg/TFMessage`` on ``/tf_static``."""
        self._topic(topic, "tf2_msgs/msg/TFMessage", latched=True).put(
            tf_to_cdr(list(transforms)))

    def close(self) -> None:
        """Undeclare every publisher and token."""
        for topic in self._topics.values():
            topic.close()
        self._topics.clear()
        if self._node_liveliness is not None:
            self._node_liveliness.undeclare()
            self._node_liveliness = None
