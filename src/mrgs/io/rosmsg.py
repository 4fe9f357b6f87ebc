"""``nav_msgs/OccupancyGrid`` and ``tf2_msgs/TFMessage`` through the ``rosbags`` typestores.

Grids convert to and from message objects of the ROS 2 (Humble) or ROS 1 (Noetic)
typestore, and to and from CDR (ROS 2 wire) or ROS 1 bytes. Message readers are
duck-typed, so they also accept messages deserialised by ``AnyReader`` from a bag's
own definitions (for example ROS 1 ``tf/tfMessage``). Frame names lose a leading
``/`` (ROS 1 ``/map`` and ROS 2 ``map`` are the same frame).
"""

from __future__ import annotations

import math
from enum import StrEnum
from functools import cache
from typing import Any, NamedTuple

import numpy as np

from mrgs.errors import BagError, ConfigError, GeometryError, GridError
from mrgs.geometry import Pose2
from mrgs.grid import OccupancyGrid

__all__ = [
    "GRID_MSGTYPE",
    "TF_MSGTYPE",
    "RosVersion",
    "StampedTransform",
    "cdr_to_grid",
    "cdr_to_tf",
    "clean_frame",
    "grid_to_cdr",
    "grid_to_msg",
    "grid_to_ros1",
    "msg_to_grid",
    "msg_to_transforms",
    "quaternion_to_yaw",
    "ros1_to_grid",
    "split_stamp",
    "stamp_seconds",
    "tf_to_cdr",
    "transforms_to_msg",
    "typestore",
    "yaw_to_quaternion",
]

GRID_MSGTYPE = "nav_msgs/msg/OccupancyGrid"
TF_MSGTYPE = "tf2_msgs/msg/TFMessage"
_TF2_MSG = "geometry_msgs/TransformStamped[] transforms\n"


class RosVersion(StrEnum):
    """Which typestore (and byte format) to use."""

    ROS1 = "ros1"
    ROS2 = "ros2"


class StampedTransform(NamedTuple):
    """One transform: ``pose`` maps ``child`` coordinates into ``parent`` at ``stamp``."""

    parent: str
    child: str
    stamp: float
    pose: Pose2


@cache
def typestore(ros: RosVersion | str = RosVersion.ROS2) -> Any:
    """The rosbags typestore for ROS 2 Humble or ROS 1 Noetic (with ``tf2_msgs`` added).

    Raises:
        ConfigError: Unknown version.
    """
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    try:
        version = RosVersion(ros)
    except ValueError:
        raise ConfigError(f"unknown ROS version {ros!r} (expected ros1 or ros2)") from None
    if version is RosVersion.ROS2:
        return get_typestore(Stores.ROS2_HUMBLE)
    store = get_typestore(Stores.ROS1_NOETIC)
    if TF_MSGTYPE not in store.types:
        store.register(get_types_from_msg(_TF2_MSG, TF_MSGTYPE))
    return store


def clean_frame(frame: str) -> str:
    """A frame name without its leading ``/`` (ROS 1 style)."""
    return frame.lstrip("/")


def split_stamp(stamp: float) -> tuple[int, int]:
    """Seconds as ``(sec, nanosec)`` with ``0 <= nanosec < 1e9``.

    Raises:
        GeometryError: The stamp is not finite.
    """
    if not math.isfinite(stamp):
        raise GeometryError(f"time stamp is not finite: {stamp!r}")
    sec = math.floor(stamp)
    nsec = round((stamp - sec) * 1e9)
    if nsec >= 1_000_000_000:
        sec, nsec = sec + 1, nsec - 1_000_000_000
    return int(sec), int(nsec)


def stamp_seconds(time: Any) -> float:
    """Seconds of a ``Time`` message (``sec`` + ``nanosec``; ROS 1 stores agree)."""
    return float(time.sec) + float(time.nanosec) * 1e-9


def yaw_to_quaternion(theta: float) -> tuple[float, float, float, float]:
    """``(x, y, z, w)`` of a rotation by ``theta`` about z."""
    return (0.0, 0.0, math.sin(theta / 2.0), math.cos(theta / 2.0))


def quaternion_to_yaw(x: float, y: float, z: float, w: float) -> float:
    """Yaw (rotation about z) of a quaternion; need not be normalised.

    Raises:
        GeometryError: A component is not finite, or the quaternion is zero.
    """
    if not all(math.isfinite(v) for v in (x, y, z, w)):
        raise GeometryError(f"quaternion is not finite: ({x}, {y}, {z}, {w})")
    if x == y == z == w == 0.0:
        raise GeometryError("quaternion is zero")
    return math.atan2(2.0 * (w * z + x * y), w * w + x * x - y * y - z * z)


def _pose_msg(store: Any, pose: Pose2) -> Any:
    t = store.types
    qx, qy, qz, qw = yaw_to_quaternion(pose.theta)
    return t["geometry_msgs/msg/Pose"](
        position=t["geometry_msgs/msg/Point"](x=pose.x, y=pose.y, z=0.0),
        orientation=t["geometry_msgs/msg/Quaternion"](x=qx, y=qy, z=qz, w=qw),
    )


def _header(store: Any, ros: RosVersion, frame_id: str, stamp: float, seq: int = 0) -> Any:
    t = store.types
    sec, nsec = split_stamp(stamp)
    time = t["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec)
    if ros is RosVersion.ROS1:
        return t["std_msgs/msg/Header"](seq=seq, stamp=time, frame_id=frame_id)
    return t["std_msgs/msg/Header"](stamp=time, frame_id=frame_id)


def grid_to_msg(
    grid: OccupancyGrid,
    frame_id: str | None = None,
    stamp: float | None = None,
    ros: RosVersion | str = RosVersion.ROS2,
    seq: int = 0,
) -> Any:
    """A ``nav_msgs/msg/OccupancyGrid`` message object of the chosen typestore.

    Args:
        grid: The map.
        frame_id: Header frame; defaults to ``grid.frame_id``.
        stamp: Header stamp in seconds; defaults to ``grid.stamp``.
        ros: ``ros2`` or ``ros1`` typestore.
        seq: ROS 1 header sequence number.
    """
    version = RosVersion(ros)
    store = typestore(version)
    t = store.types
    when = grid.stamp if stamp is None else stamp
    sec, nsec = split_stamp(when)
    info = t["nav_msgs/msg/MapMetaData"](
        map_load_time=t["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec),
        resolution=grid.resolution,
        width=grid.width,
        height=grid.height,
        origin=_pose_msg(store, grid.origin),
    )
    return t[GRID_MSGTYPE](
        header=_header(store, version, frame_id if frame_id is not None else grid.frame_id,
                       when, seq),
        info=info,
        data=np.ascontiguousarray(grid.data, dtype=np.int8).reshape(-1),
    )


def _float32_value(value: float) -> float:
    """The shortest decimal that names the same float32 (0.05, not 0.0500000007)."""
    single = np.float32(value)
    if float(single) == value:
        return float(str(single))
    return value


def msg_to_grid(msg: Any, where: str = "message") -> OccupancyGrid:
    """An :class:`OccupancyGrid` from an ``OccupancyGrid`` message object (any store).

    The resolution, a float32 on the wire, becomes the shortest decimal with the
    same float32 value. The frame loses a leading ``/``.

    Args:
        msg: The message.
        where: Where it came from, for error messages (bag, topic, index).

    Raises:
        BagError: Malformed message: size mismatch, bad resolution, non-finite
            origin, cell values outside -1..100.
    """
    try:
        info = msg.info
        position = info.origin.position
        q = info.origin.orientation
        res = float(info.resolution)
        if not math.isfinite(res) or res <= 0.0:
            raise BagError(f"{where}: map resolution must be finite and positive, got {res!r}")
        theta = quaternion_to_yaw(float(q.x), float(q.y), float(q.z), float(q.w))
        origin = Pose2.checked(float(position.x), float(position.y), theta, "map origin")
        data = np.asarray(msg.data)
        if data.dtype != np.int8:
            data = data.astype(np.int8)
        return OccupancyGrid.from_flat(
            data, int(info.width), int(info.height), _float32_value(res), origin,
            clean_frame(str(msg.header.frame_id)), stamp_seconds(msg.header.stamp),
        )
    except (GridError, GeometryError) as exc:
        raise BagError(f"{where}: malformed OccupancyGrid: {exc}") from None
    except AttributeError as exc:
        raise BagError(f"{where}: not an OccupancyGrid message ({exc})") from None


def grid_to_cdr(grid: OccupancyGrid, frame_id: str = "map", stamp: float | None = None) -> bytes:
    """CDR bytes (ROS 2 wire format) of a ``nav_msgs/msg/OccupancyGrid``."""
    store = typestore(RosVersion.ROS2)
    return bytes(store.serialize_cdr(grid_to_msg(grid, frame_id, stamp), GRID_MSGTYPE))


def cdr_to_grid(raw: bytes | memoryview, where: str = "CDR message") -> OccupancyGrid:
    """Decode CDR bytes of a ``nav_msgs/msg/OccupancyGrid``.

    Raises:
        BagError: Truncated or malformed bytes, or a malformed grid.
    """
    return _decode_grid(raw, where, RosVersion.ROS2)


def grid_to_ros1(grid: OccupancyGrid, frame_id: str = "map", stamp: float | None = None,
                 seq: int = 0) -> bytes:
    """ROS 1 serialised bytes of a ``nav_msgs/OccupancyGrid``."""
    store = typestore(RosVersion.ROS1)
    msg = grid_to_msg(grid, frame_id, stamp, RosVersion.ROS1, seq)
    return bytes(store.serialize_ros1(msg, GRID_MSGTYPE))


def ros1_to_grid(raw: bytes | memoryview, where: str = "ROS 1 message") -> OccupancyGrid:
    """Decode ROS 1 bytes of a ``nav_msgs/OccupancyGrid``.

    Raises:
        BagError: Truncated or malformed bytes, or a malformed grid.
    """
    return _decode_grid(raw, where, RosVersion.ROS1)


def _decode_grid(raw: bytes | memoryview, where: str, ros: RosVersion) -> OccupancyGrid:
    store = typestore(ros)
    if ros is RosVersion.ROS2:
        decode, what = store.deserialize_cdr, "OccupancyGrid CDR"
    else:
        decode, what = store.deserialize_ros1, "ROS 1 OccupancyGrid"
    try:
        msg = decode(raw, GRID_MSGTYPE)
    except Exception as exc:  # rosbags raises assorted errors on bad bytes
        raise BagError(f"{where}: cannot decode {what}: {exc}") from None
    return msg_to_grid(msg, where)


def transforms_to_msg(transforms: list[StampedTransform],
                      ros: RosVersion | str = RosVersion.ROS2) -> Any:
    """A ``tf2_msgs/msg/TFMessage`` message object holding ``transforms``."""
    version = RosVersion(ros)
    store = typestore(version)
    t = store.types
    items = []
    for tr in transforms:
        qx, qy, qz, qw = yaw_to_quaternion(tr.pose.theta)
        items.append(t["geometry_msgs/msg/TransformStamped"](
            header=_header(store, version, tr.parent, tr.stamp),
            child_frame_id=tr.child,
            transform=t["geometry_msgs/msg/Transform"](
                translation=t["geometry_msgs/msg/Vector3"](x=tr.pose.x, y=tr.pose.y, z=0.0),
                rotation=t["geometry_msgs/msg/Quaternion"](x=qx, y=qy, z=qz, w=qw),
            ),
        ))
    return t[TF_MSGTYPE](transforms=items)


def msg_to_transforms(msg: Any, where: str = "TF message") -> list[StampedTransform]:
    """The transforms of a ``TFMessage`` (ROS 2 ``tf2_msgs`` or ROS 1 ``tf/tfMessage``).

    Raises:
        BagError: A transform is not finite or the message is not a TF message.
    """
    out = []
    try:
        for tr in msg.transforms:
            v = tr.transform.translation
            q = tr.transform.rotation
            theta = quaternion_to_yaw(float(q.x), float(q.y), float(q.z), float(q.w))
            pose = Pose2.checked(float(v.x), float(v.y), theta, "transform")
            out.append(StampedTransform(
                clean_frame(str(tr.header.frame_id)), clean_frame(str(tr.child_frame_id)),
                stamp_seconds(tr.header.stamp), pose,
            ))
    except GeometryError as exc:
        raise BagError(f"{where}: malformed transform: {exc}") from None
    except AttributeError as exc:
        raise BagError(f"{where}: not a TF message ({exc})") from None
    return out


def tf_to_cdr(transforms: list[StampedTransform]) -> bytes:
    """CDR bytes of a ``tf2_msgs/msg/TFMessage``."""
    store = typestore(RosVersion.ROS2)
    return bytes(store.serialize_cdr(transforms_to_msg(transforms), TF_MSGTYPE))


def cdr_to_tf(raw: bytes | memoryview, where: str = "CDR message") -> list[StampedTransform]:
    """Decode CDR bytes of a ``tf2_msgs/msg/TFMessage``.

    Raises:
        BagError: Malformed bytes or transforms.
    """
    store = typestore(RosVersion.ROS2)
    try:
        msg = store.deserialize_cdr(raw, TF_MSGTYPE)
    except Exception as exc:
        raise BagError(f"{where}: cannot decode TFMessage CDR: {exc}") from None
    return msg_to_transforms(msg, where)
