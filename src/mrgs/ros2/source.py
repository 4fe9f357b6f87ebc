"""A live ROS 2 SLAM node's ``/map`` (and its ``/tf``) as an mrgs map source.

:class:`Ros2MapSource` subscribes to a ``nav_msgs/msg/OccupancyGrid`` topic and to
``tf2_msgs/msg/TFMessage`` on ``/tf`` and ``/tf_static`` over Zenoh, in rmw_zenoh or
zenoh-bridge-ros2dds key style, and yields :class:`~mrgs.node.sources.SourceMap`
items ``(stamp, grid, pose)`` like the bag reader, where ``pose`` is ``map_frame ->
base_frame`` at the map's stamp (``None`` while the tf chain is unknown), and between
them :class:`~mrgs.node.sources.SourcePose` items: the robot's pose at the newest ``/tf``
stamp of its frame, at most every ``pose_period`` (0.2 s) while new transforms come.

Maps are latched (transient local): the subscription queries the publisher's cache,
so a source started after the SLAM node still gets the last map. Transforms are kept
for a sliding window (``tf_window`` seconds of ``/tf``, the latest of each
``/tf_static`` edge) and looked up through :class:`~mrgs.io.tf.TfBuffer`
(interpolated, at most 0.5 s of extrapolation).

``mrgs robot --source ros2:/robot1/map --tf ros2:/tf`` goes through
:func:`open_ros2_source`.
"""

from __future__ import annotations

import logging
import math
import threading
from collections import deque
from collections.abc import Iterator
from typing import Any
from urllib.parse import parse_qsl

from mrgs.errors import BagError, ConfigError, GeometryError
from mrgs.geometry import Pose2
from mrgs.io.rosmsg import (
    GRID_MSGTYPE,
    TF_MSGTYPE,
    StampedTransform,
    cdr_to_grid,
    cdr_to_tf,
    clean_frame,
)
from mrgs.io.tf import TfBuffer
from mrgs.node.sources import SourceItem, SourceMap, SourcePose
from mrgs.ros2.frames import FrameChoice, choose_base_frame, topic_namespace
from mrgs.ros2.keys import Distro, KeyStyle
from mrgs.ros2.liveliness import MAP_QOS, TF_QOS, TF_STATIC_QOS
from mrgs.ros2.node import Ros2Client, Ros2Context, Ros2Message, open_session
from mrgs.transport.inbox import Inbox, Overflow
from mrgs.transport.zenoh_config import ZenohOptions

__all__ = ["Ros2MapSource", "open_ros2_source", "parse_ros2_spec"]

log = logging.getLogger(__name__)

#: Frames whose newest /tf stamp is kept (a tf tree is small; this only bounds memory).
_MAX_FRAMES = 1024


class Ros2MapSource(Ros2Client):
    """Maps from a ROS 2 topic over Zenoh; iterate it, or call :meth:`get`.

    Args:
        session: An open ``zenoh.Session`` (see :func:`mrgs.ros2.node.open_session`).
        topic: The ``nav_msgs/msg/OccupancyGrid`` topic.
        tf_topic: The ``/tf`` topic, or ``None`` for no poses.
        tf_static: The ``/tf_static`` topic, or ``None``.
        domain_id: ``ROS_DOMAIN_ID``.
        style: ``rmw_zenoh`` or ``bridge`` (zenoh-bridge-ros2dds) keys.
        distro: ROS 2 distribution of the robot (Humble keys have no type hash).
        map_frame: Frame the pose is expressed in; default: the map's ``frame_id``.
        base_frame: The robot frame; ``None`` (default): ``base_link`` if it is on /tf,
            else the robot frame under the map's (:func:`~mrgs.ros2.frames.choose_base_frame`,
            for example ``robot1/base_link``), logged when chosen.
        namespace: Namespace of mrgs' node (relative topics resolve against it).
        node_name: Name of mrgs' node in the ROS graph.
        bridge_prefix: Key prefix for the bridge style.
        queue: Maps kept for a slow consumer (the oldest are dropped first).
        tf_window: Seconds of ``/tf`` kept for lookups.
        pose_wait: Seconds a map waits for the transforms at its stamp (``/tf`` and the
            map travel on different keys, and a SLAM node stamps a map with the time of
            its last scan); the pose is ``None`` if they do not come.
        own_session: Close ``session`` with the source.
    """

    def __init__(
        self,
        session: Any,
        topic: str = "/robot1/map",
        tf_topic: str | None = "/tf",
        tf_static: str | None = "/tf_static",
        domain_id: int = 0,
        style: KeyStyle | str = KeyStyle.RMW_ZENOH,
        distro: Distro | str = Distro.JAZZY,
        *,
        map_frame: str | None = None,
        base_frame: str | None = None,
        namespace: str = "/",
        node_name: str = "mrgs_source",
        bridge_prefix: str = "",
        queue: int = 8,
        tf_window: float = 10.0,
        pose_wait: float = 1.0,
        own_session: bool = False,
    ) -> None:
        if tf_window < 0 or pose_wait < 0:
            raise ConfigError(f"tf_window and pose_wait must be >= 0, got {tf_window}, "
                              f"{pose_wait}")
        self.topic = topic
        self.map_frame = map_frame
        self.base_frame = base_frame
        self._chosen: str | None = None
        self._warned = False
        self.tf_window = float(tf_window)
        self.pose_wait = float(pose_wait)
        self._has_tf = bool(tf_topic or tf_static)
        self.rejected = 0
        self._inbox: Inbox[Ros2Message] = Inbox(queue, Overflow.RING)
        self._tf_lock = threading.Condition(threading.RLock())
        self._tf: deque[StampedTransform] = deque(maxlen=20_000)
        self._static: dict[tuple[str, str], StampedTransform] = {}
        self._child_stamp: dict[str, float] = {}   # newest /tf stamp per child frame
        self._pose_stamp = -math.inf    # stamp of the last pose yielded
        self._last_frame: str | None = None
        super().__init__(Ros2Context(session, domain_id, distro, style, bridge_prefix),
                         node_name, namespace, own_session)
        try:
            self.map_subscription = self.node.create_subscription(
                topic, GRID_MSGTYPE, self._inbox.put, MAP_QOS)
            if tf_topic:
                self.node.create_subscription(tf_topic, TF_MSGTYPE, self._on_tf, TF_QOS)
            if tf_static:
                self.node.create_subscription(tf_static, TF_MSGTYPE, self._on_tf_static,
                                              TF_STATIC_QOS)
        except Exception:
            self.close()
            raise

    @property
    def key(self) -> str:
        """The Zenoh key the maps arrive on."""
        return self.map_subscription.key

    def _transforms(self, msg: Ros2Message) -> list[StampedTransform]:
        try:
            return cdr_to_tf(msg.payload, f"ROS 2 {msg.key}")
        except BagError as exc:
            self.rejected += 1
            log.warning("%s", exc)
            return []

    def _on_tf(self, msg: Ros2Message) -> None:
        transforms = self._transforms(msg)
        if not transforms:
            return
        newest = max(tr.stamp for tr in transforms)
        with self._tf_lock:
            for tr in transforms:
                child = clean_frame(tr.child)
                if child in self._child_stamp or len(self._child_stamp) < _MAX_FRAMES:
                    self._child_stamp[child] = max(self._child_stamp.get(child, -math.inf),
                                                   tr.stamp)
            self._tf.extend(transforms)
            while self._tf[0].stamp < newest - self.tf_window:
                self._tf.popleft()
            self._tf_lock.notify_all()

    def _on_tf_static(self, msg: Ros2Message) -> None:
        transforms = self._transforms(msg)
        with self._tf_lock:
            for tr in transforms:
                self._static[(tr.parent, tr.child)] = tr
            self._tf_lock.notify_all()

    def tf_buffer(self) -> TfBuffer:
        """A snapshot of the transforms received so far (sliding window)."""
        buffer = TfBuffer()
        with self._tf_lock:
            dynamic = list(self._tf)
            static = list(self._static.values())
        buffer.add(static, static=True)
        try:
            buffer.add(dynamic)
        except GeometryError as exc:
            log.warning("ignoring /tf window: %s", exc)
        return buffer

    def robot_frame(self, buffer: TfBuffer, frame: str) -> FrameChoice:
        """The robot frame to look up in ``frame``: :attr:`base_frame`, or chosen."""
        if self.base_frame is not None:
            return FrameChoice(self.base_frame, "given", sorted(buffer.frames))
        choice = choose_base_frame(((p, c) for p, c, _ in buffer.edges()), clean_frame(frame),
                                   topic_namespace(self.topic))
        if choice.frame is not None and choice.frame != self._chosen:
            self._chosen = choice.frame
            log.info("ROS 2 %s: robot pose from tf frame %s (%s)", self.topic, choice.frame,
                     choice.reason)
        return choice

    def pose_at(self, frame: str, stamp: float) -> Pose2 | None:
        """``frame -> robot frame`` at ``stamp`` from the received tf, or ``None``."""
        buffer = self.tf_buffer()
        base = self.robot_frame(buffer, frame).frame
        return None if base is None else buffer.lookup(frame, base, stamp)

    def wait_pose(self, frame: str, stamp: float, timeout: float) -> Pose2 | None:
        """Like :meth:`pose_at`, but wait up to ``timeout`` for the transforms to arrive."""
        found: list[Pose2] = []

        def known() -> bool:
            pose = self.pose_at(frame, stamp)
            if pose is not None:
                found.append(pose)
            return pose is not None or self._closed

        with self._tf_lock:
            self._tf_lock.wait_for(known, timeout)
        return found[0] if found else None

    def _decode(self, msg: Ros2Message) -> SourceMap | None:
        try:
            grid = cdr_to_grid(msg.payload, f"ROS 2 {msg.key}")
        except BagError as exc:
            self.rejected += 1
            log.warning("%s", exc)
            return None
        stamp = grid.stamp
        if stamp == 0.0 and msg.attachment is not None:
            stamp = msg.attachment.source_timestamp * 1e-9
        frame = self.map_frame or grid.frame_id
        self._last_frame = frame
        pose = self.wait_pose(frame, stamp, self.pose_wait) if self._has_tf else None
        if pose is None and self._has_tf and not self._warned:
            self._warned = True
            choice = self.robot_frame(self.tf_buffer(), frame)
            why = choice.reason if choice.frame is None else \
                f"no transform {frame} -> {choice.frame} at the map's stamp"
            log.warning("ROS 2 %s: no robot pose (%s); tf frames seen: %s; name the robot "
                        "frame with ?base_frame=NAME", self.topic, why,
                        ", ".join(choice.seen) or "none")
        return SourceMap(stamp, grid, pose)

    def get(self, timeout: float | None = None) -> SourceMap | None:
        """The next map (oldest first), waiting up to ``timeout``; ``None`` if none/closed."""
        while True:
            msg = self._inbox.get(timeout)
            if msg is None:
                return None
            item = self._decode(msg)
            if item is not None:
                return item

    def __iter__(self) -> Iterator[SourceItem]:
        return self.iterate()

    def latest_pose(self) -> SourcePose | None:
        """The robot's pose at the newest ``/tf`` stamp of its frame, if not yielded yet.

        Known once the map frame is (``map_frame``, or the frame of a map received).
        """
        frame = self.map_frame or self._last_frame
        if frame is None:
            return None
        buffer = self.tf_buffer()
        base = self.robot_frame(buffer, frame).frame
        if base is None:
            return None
        with self._tf_lock:
            stamp = self._child_stamp.get(base, -math.inf)
        if stamp <= self._pose_stamp:
            return None
        pose = buffer.lookup(frame, base, stamp)
        if pose is None:
            return None
        self._pose_stamp = stamp
        return SourcePose(stamp, pose)

    def iterate(self, stop: threading.Event | None = None, poll: float = 0.5,
                pose_period: float = 0.2) -> Iterator[SourceItem]:
        """Yield maps as they come, and the robot's pose from ``/tf`` every ``pose_period``
        seconds while it moves, until the source closes or ``stop`` is set.

        ``poll`` bounds how long a set ``stop`` goes unnoticed while nothing arrives.
        """
        wait = min(poll, pose_period) if self._has_tf else poll
        while not self._closed and not (stop is not None and stop.is_set()):
            item = self.get(timeout=wait)
            if item is not None:
                yield item
            pose = self.latest_pose() if self._has_tf else None
            if pose is not None:
                yield pose

    @property
    def dropped(self) -> int:
        """Maps dropped because the consumer was slower than the SLAM node."""
        return self._inbox.dropped

    def _closing(self) -> None:
        self._inbox.close()
        with self._tf_lock:
            self._tf_lock.notify_all()


def parse_ros2_spec(spec: str) -> tuple[str, dict[str, str]]:
    """Split ``ros2:/robot1/map?domain=3&distro=humble`` into topic and options.

    Known options: ``domain``, ``distro``, ``style``, ``prefix``, ``base_frame``,
    ``map_frame``.

    Raises:
        ConfigError: Not a ``ros2:`` spec, no topic, or an unknown option.
    """
    kind, sep, rest = spec.partition(":")
    if kind != "ros2" or not sep:
        raise ConfigError(f"not a ROS 2 source spec {spec!r}: expected ros2:/topic")
    topic, _, query = rest.partition("?")
    if not topic:
        raise ConfigError(f"ROS 2 source spec {spec!r} names no topic")
    options = dict(parse_qsl(query, keep_blank_values=True, strict_parsing=bool(query)))
    unknown = set(options) - {"domain", "distro", "style", "prefix", "base_frame", "map_frame"}
    if unknown:
        raise ConfigError(f"ROS 2 source spec {spec!r}: unknown options {sorted(unknown)}")
    return topic, options


def open_ros2_source(
    spec: str,
    tf: str | None = "ros2:/tf",
    *,
    session: Any = None,
    options: ZenohOptions | None = None,
    tf_static: str | None = "/tf_static",
    domain_id: int = 0,
    style: KeyStyle | str = KeyStyle.RMW_ZENOH,
    distro: Distro | str = Distro.JAZZY,
    base_frame: str | None = None,
) -> Ros2MapSource:
    """Open ``mrgs robot --source ros2:/robot1/map --tf ros2:/tf``.

    Options in the spec's query string (``?domain=..&distro=..&style=bridge``) override
    the keyword arguments. ``tf=None`` (or ``"none"``) reads no poses; ``tf_static``
    is ignored then too.

    Args:
        spec: ``ros2:/topic[?options]`` of the map.
        tf: ``ros2:/tf`` spec of the transforms, or ``None``.
        session: A Zenoh session to use; by default one is opened from ``options``
            (and closed with the source).
        options: Zenoh options for that session (default: peer connecting to
            ``tcp/localhost:7447``, the rmw_zenoh router).
        tf_static: The static transforms topic.
        domain_id: ``ROS_DOMAIN_ID``.
        style: ``rmw_zenoh`` or ``bridge``.
        distro: ROS 2 distribution (``humble``, ``jazzy``, ``kilted``, ``rolling``).
        base_frame: The robot frame whose pose is looked up (default: chosen, see
            :class:`Ros2MapSource`).

    Raises:
        ConfigError: A malformed spec or option.
        TransportError: The session cannot be opened.
    """
    topic, opts = parse_ros2_spec(spec)
    tf_topic = _tf_topic(tf)
    domain = _check_options(spec, opts, domain_id, style, distro)
    own = session is None
    if own:
        session = open_session(options)
    try:
        return Ros2MapSource(
            session, topic, tf_topic, tf_static if tf_topic else None, domain,
            opts.get("style", style), opts.get("distro", distro),
            map_frame=opts.get("map_frame"), base_frame=opts.get("base_frame", base_frame),
            bridge_prefix=opts.get("prefix", ""), own_session=own,
        )
    except Exception:
        if own:
            session.close()
        raise


def _tf_topic(tf: str | None) -> str | None:
    """The transforms topic of a ``--tf`` spec (``None`` or ``"none"``: no poses)."""
    if tf is None or tf.lower() == "none":
        return None
    topic, tf_opts = parse_ros2_spec(tf)
    if tf_opts:
        raise ConfigError(f"--tf {tf!r}: put options on the --source spec")
    return topic


def _check_options(spec: str, opts: dict[str, str], domain_id: int,
                   style: KeyStyle | str, distro: Distro | str) -> int:
    """Check the spec's distro and style (or the defaults); returns the domain id.

    Raises:
        ConfigError: A domain that is not an integer, an unknown distro or style.
    """
    try:
        domain = int(opts.get("domain", domain_id))
    except ValueError:
        raise ConfigError(f"ROS 2 spec {spec!r}: domain must be an integer") from None
    for name, value, enum in (("distro", opts.get("distro", distro), Distro),
                              ("style", opts.get("style", style), KeyStyle)):
        if value not in {e.value for e in enum}:
            raise ConfigError(f"ROS 2 spec {spec!r}: {name} {value!r} is not one of "
                              f"{', '.join(e.value for e in enum)}")
    return domain
