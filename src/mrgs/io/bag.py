"""Maps and transforms from ROS 1 ``.bag`` and ROS 2 (``.db3`` / ``.mcap``) bags.

Bags are opened with ``rosbags.highlevel.AnyReader``, which uses each bag's own
message definitions, so ROS 1 ``tf/tfMessage`` and ROS 2 ``tf2_msgs/TFMessage``
both work. A ROS 2 bag is its folder (with ``metadata.yaml``) or a bare
``.mcap`` / ``.db3`` file.

Each map's ``stamp`` is its header stamp; a header stamp of zero (hector_mapping
publishes its first map so) falls back to the bag's receive time. The robot pose
is the tf lookup ``map frame → robot frame`` (default ``base_link``) at that
stamp, chained through ``odom`` and interpolated per edge (see :mod:`mrgs.io.tf`).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Iterable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any, NamedTuple, TypedDict, Unpack

from mrgs.errors import BagError, ConfigError, MrgsError
from mrgs.geometry import Pose2
from mrgs.grid import OccupancyGrid
from mrgs.io.rosmsg import (
    GRID_MSGTYPE,
    TF_MSGTYPE,
    StampedTransform,
    clean_frame,
    grid_to_cdr,
    msg_to_grid,
    msg_to_transforms,
    tf_to_cdr,
    typestore,
)
from mrgs.io.tf import DEFAULT_MAX_EXTRAPOLATION, TfBuffer

__all__ = [
    "STORAGES",
    "TF_TOPICS",
    "MapOptions",
    "StampedMap",
    "TopicInfo",
    "bag_topics",
    "count_messages",
    "iter_maps",
    "last_map",
    "read_maps",
    "read_tf",
    "write_rosbag2",
]

#: Topics read as transforms; ``/tf_static`` edges hold at every stamp.
TF_TOPICS = ("/tf", "/tf_static")
_GRID_TYPES = (GRID_MSGTYPE,)


class StampedMap(NamedTuple):
    """One map message from a bag.

    Attributes:
        stamp: Header stamp in seconds (the receive time when the header's is zero).
        grid: The map (``grid.stamp == stamp``).
        pose: Robot pose ``map → base_link`` at ``stamp``, or ``None`` when unknown.
        seq: The ROS 1 header ``seq``; for ROS 2 (no ``seq``) the message's index.
    """

    stamp: float
    grid: OccupancyGrid
    pose: Pose2 | None
    seq: int


class TopicInfo(NamedTuple):
    """A topic of a bag: its message type and message count."""

    msgtype: str
    messages: int


def _storage_plugins() -> dict[str, Any]:
    from rosbags.rosbag2 import StoragePlugin

    return {"sqlite3": StoragePlugin.SQLITE3, "mcap": StoragePlugin.MCAP}


#: Storage names accepted by :func:`write_rosbag2`.
STORAGES = ("sqlite3", "mcap")


@contextmanager
def _open(path: str | Path) -> Iterator[Any]:
    from rosbags.highlevel import AnyReader, AnyReaderError
    from rosbags.rosbag1 import ReaderError as Ros1Error
    from rosbags.rosbag2 import ReaderError as Ros2Error

    p = Path(path)
    if not p.exists():
        raise BagError(f"{p}: bag does not exist")
    try:
        reader = AnyReader([p])
        reader.open()
    except (AnyReaderError, Ros1Error, Ros2Error, OSError, ValueError, KeyError) as exc:
        raise BagError(f"{p}: cannot open bag: {exc}") from None
    try:
        yield reader
    except MrgsError:
        raise
    except Exception as exc:  # rosbags and its decompressors raise assorted errors
        raise BagError(f"{p}: cannot read bag: {type(exc).__name__}: {exc}") from None
    finally:
        reader.close()


def bag_topics(path: str | Path) -> dict[str, TopicInfo]:
    """Every topic of a bag with its message type and count.

    Raises:
        BagError: The bag cannot be opened.
    """
    with _open(path) as reader:
        return _topics(reader)


def _topics(reader: Any) -> dict[str, TopicInfo]:
    out: dict[str, TopicInfo] = {}
    for c in reader.connections:
        old = out.get(c.topic)
        out[c.topic] = TopicInfo(c.msgtype, c.msgcount + (old.messages if old else 0))
    return out


def _connections(reader: Any, path: str | Path, topic: str,
                 types: Sequence[str] = _GRID_TYPES) -> list[Any]:
    conns = [c for c in reader.connections if c.topic == topic]
    if not conns:
        have = ", ".join(f"{t} ({i.msgtype})" for t, i in sorted(_topics(reader).items()))
        raise BagError(f"{path}: bag has no topic {topic!r}; its topics are: {have or 'none'}")
    bad = sorted({c.msgtype for c in conns if c.msgtype not in types})
    if bad:
        raise BagError(
            f"{path}: topic {topic!r} carries {', '.join(bad)}, expected {', '.join(types)}"
        )
    return conns


def count_messages(path: str | Path, topic: str = "/map") -> int:
    """How many messages a bag has on ``topic`` (0 when it lacks the topic)."""
    info = bag_topics(path).get(topic)
    return info.messages if info else 0


def _read_tf(reader: Any, path: str | Path, max_extrapolation: float) -> TfBuffer:
    buffer = TfBuffer(max_extrapolation)
    for topic in TF_TOPICS:
        conns = [c for c in reader.connections if c.topic == topic]
        if not conns:
            continue
        for conn, _, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, conn.msgtype)
            buffer.add(msg_to_transforms(msg, f"{path}: {topic}"), static=topic == "/tf_static")
    return buffer


def read_tf(path: str | Path, max_extrapolation: float = DEFAULT_MAX_EXTRAPOLATION) -> TfBuffer:
    """All ``/tf`` and ``/tf_static`` transforms of a bag (empty if it has none).

    Raises:
        BagError: The bag cannot be opened or holds a malformed transform.
    """
    with _open(path) as reader:
        return _read_tf(reader, path, max_extrapolation)


def _stamped(reader: Any, path: str | Path, topic: str, conn: Any, bag_ns: int, raw: bytes,
             index: int, tf: TfBuffer | None, robot_frame: str) -> StampedMap:
    where = f"{path}: {topic} message {index}"
    try:
        msg = reader.deserialize(raw, conn.msgtype)
    except Exception as exc:  # rosbags raises assorted errors on corrupt bytes
        raise BagError(f"{where}: cannot decode: {exc}") from None
    grid = msg_to_grid(msg, where)
    stamp = grid.stamp
    if stamp == 0.0:
        stamp = bag_ns * 1e-9
        grid = OccupancyGrid(grid.data, grid.resolution, grid.origin, grid.frame_id, stamp)
    seq = int(getattr(msg.header, "seq", index))
    pose = tf.lookup(grid.frame_id, robot_frame, stamp) if tf is not None else None
    return StampedMap(stamp, grid, pose, seq)


class MapOptions(TypedDict, total=False):
    """Keyword options of :func:`iter_maps`, :func:`read_maps` and :func:`last_map`.

    Attributes:
        robot_frame: Frame whose pose in the map frame is looked up (``base_link``).
        with_pose: Read ``/tf`` and look poses up (default ``True``); when ``False``
            every ``pose`` is ``None``.
        max_extrapolation: Seconds a lookup may reach past an edge's samples
            (see :class:`~mrgs.io.tf.TfBuffer`; default 0.5).
    """

    robot_frame: str
    with_pose: bool
    max_extrapolation: float


def _maps_and_tf(reader: Any, path: str | Path, conns: list[Any], tf: TfBuffer, last: bool
                 ) -> deque[tuple[int, tuple[Any, int, bytes]]]:
    """One pass over maps and transforms, keeping the map bytes lz4-compressed.

    Reading a bag once instead of twice halves the (bz2) chunk decompression.
    """
    import lz4.frame

    tf_conns = [c for c in reader.connections if c.topic in TF_TOPICS]
    kept: deque[tuple[int, tuple[Any, int, bytes]]] = deque(maxlen=1 if last else None)
    index = 0
    for conn, bag_ns, raw in reader.messages(connections=conns + tf_conns):
        if conn.topic in TF_TOPICS:
            msg = reader.deserialize(raw, conn.msgtype)
            tf.add(msg_to_transforms(msg, f"{path}: {conn.topic}"),
                   static=conn.topic == "/tf_static")
        else:
            kept.append((index, (conn, bag_ns, lz4.frame.compress(raw))))
            index += 1
    return kept


def _maps(path: str | Path, topic: str, options: MapOptions, last: bool, stream: bool = False
          ) -> Iterator[StampedMap]:
    import lz4.frame

    frame = clean_frame(options.get("robot_frame", "base_link"))
    with _open(path) as reader:
        conns = _connections(reader, path, topic)
        tf: TfBuffer | None = None
        messages: Iterable[tuple[int, tuple[Any, int, bytes]]]
        with_pose = bool(options.get("with_pose", True))
        compressed = with_pose and not stream
        if with_pose and stream:
            # Two passes: the transforms first, then one map message at a time.
            tf = _read_tf(reader, path, options.get("max_extrapolation",
                                                    DEFAULT_MAX_EXTRAPOLATION))
            messages = enumerate(reader.messages(connections=conns))
        elif compressed:
            tf = TfBuffer(options.get("max_extrapolation", DEFAULT_MAX_EXTRAPOLATION))
            messages = _maps_and_tf(reader, path, conns, tf, last)
        else:
            messages = enumerate(reader.messages(connections=conns))
            if last:
                messages = deque(messages, maxlen=1)
        if last and not messages:
            raise BagError(f"{path}: topic {topic!r} has no messages")
        for index, (conn, bag_ns, raw) in messages:
            data = lz4.frame.decompress(raw) if compressed else raw
            yield _stamped(reader, path, topic, conn, bag_ns, data, index, tf, frame)


def iter_maps(path: str | Path, topic: str = "/map", **options: Unpack[MapOptions]
              ) -> Iterator[StampedMap]:
    """Yield the maps on ``topic`` one at a time, in bag order (for large bags).

    Memory stays flat in the number of maps: with poses, a first pass reads the
    transforms, a second reads and decodes one map message at a time; without poses,
    one pass does. (:func:`read_maps` reads the bag once and keeps the raw map messages
    lz4-compressed instead, which halves the chunk decompression.)

    Args:
        path: The bag.
        topic: The ``nav_msgs/OccupancyGrid`` topic.
        **options: See :class:`MapOptions`.

    Raises:
        BagError: Missing bag or topic (the message lists the bag's topics),
            wrong message type, malformed message.
    """
    return _maps(path, topic, options, last=False, stream=True)


def read_maps(path: str | Path, topic: str = "/map", **options: Unpack[MapOptions]
              ) -> list[StampedMap]:
    """Every map on ``topic`` of a ROS 1 or ROS 2 bag; see :func:`iter_maps`."""
    return list(_maps(path, topic, options, last=False))


def last_map(path: str | Path, topic: str = "/map", **options: Unpack[MapOptions]
             ) -> StampedMap:
    """Only the last map on ``topic``, the others not decoded; see :func:`iter_maps`.

    Raises:
        BagError: As :func:`iter_maps`, or the topic has no message.
    """
    return next(_maps(path, topic, options, last=True))


def write_rosbag2(
    path: str | Path,
    maps: Iterable[StampedMap | OccupancyGrid],
    topic: str = "/map",
    storage: str = "sqlite3",
    tf: Iterable[StampedTransform] = (),
    robot_frame: str = "base_link",
) -> Path:
    """Write maps (and transforms) to a new ROS 2 bag folder.

    Each map is written with its stamp as header stamp and receive time. A
    :class:`StampedMap` with a pose also gets a ``/tf`` transform
    ``map frame → robot_frame`` at its stamp, so :func:`read_maps` reads back the
    same grids (bit for bit), seqs and poses and stamps up to the rounding of their
    quaternion and ``sec``/``nanosec`` encodings (about 1e-15 rad, under 1 µs).

    Args:
        path: The bag folder to create (must not exist).
        maps: Maps in time order (bare grids use ``grid.stamp``).
        topic: Topic for the maps.
        storage: ``sqlite3`` (``.db3``) or ``mcap``.
        tf: Extra transforms for ``/tf``.
        robot_frame: Child frame of the pose transforms.

    Returns:
        The bag folder.

    Raises:
        ConfigError: Unknown storage.
        BagError: The bag exists already or cannot be written.
    """
    from rosbags.rosbag2 import Writer, WriterError

    plugins = _storage_plugins()
    if storage not in plugins:
        raise ConfigError(f"unknown bag storage {storage!r} (expected {', '.join(STORAGES)})")
    out = Path(path)
    if out.exists():
        raise BagError(f"{out}: bag already exists")
    store = typestore("ros2")
    extra = sorted(tf, key=lambda t: t.stamp)
    try:
        with Writer(out, version=9, storage_plugin=plugins[storage]) as writer:
            map_conn = writer.add_connection(topic, GRID_MSGTYPE, typestore=store)
            tf_conn = writer.add_connection("/tf", TF_MSGTYPE, typestore=store)
            for tr in extra:
                writer.write(tf_conn, _ns(tr.stamp), tf_to_cdr([tr]))
            for item in maps:
                sm = item if isinstance(item, StampedMap) else StampedMap(
                    item.stamp, item, None, 0)
                ns = _ns(sm.stamp)
                if sm.pose is not None:
                    tr = StampedTransform(sm.grid.frame_id, robot_frame, sm.stamp, sm.pose)
                    writer.write(tf_conn, ns, tf_to_cdr([tr]))
                writer.write(map_conn, ns, grid_to_cdr(sm.grid, sm.grid.frame_id, sm.stamp))
    except (WriterError, OSError) as exc:
        raise BagError(f"{out}: cannot write bag: {exc}") from None
    return out


def _ns(stamp: float) -> int:
    from mrgs.io.rosmsg import split_stamp

    sec, nsec = split_stamp(stamp)
    return sec * 1_000_000_000 + nsec
