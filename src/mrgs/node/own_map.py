"""This robot's own map going out: source → dam → publisher → map lane.

:class:`OwnMap` holds the robot's side of the data interface: the map dam that holds
back maps too close to the last one sent (seed §4.1.2), the publisher that turns a map
into keyframes and deltas, the compression tally, the robot's latest pose and the
policies that say when a pose (:class:`~mrgs.node.poses.PoseSender`) or a digest
(:class:`~mrgs.node.digests.DigestSchedule`) goes out.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable

import lz4.block

from mrgs.dam import MapDam
from mrgs.geometry import Pose2
from mrgs.grid import OccupancyGrid
from mrgs.node.book import StatusBook, tree_version
from mrgs.node.config import NodeConfig
from mrgs.node.digests import DigestKind, DigestSchedule
from mrgs.node.outbox import Outbox
from mrgs.node.poses import PoseSender
from mrgs.node.sources import SourceItem, SourcePose
from mrgs.node.trails import Trails
from mrgs.status import CompressionStatus
from mrgs.wire import Endpoint, MapPublisher
from mrgs.wire.receiver import HeldMap

__all__ = ["OwnMap", "Submit"]

#: Called with a robot, its map and its tree version when a map is ready to fuse.
Submit = Callable[[str, OccupancyGrid, int], None]


class OwnMap:
    """Publishes this robot's map, pose and digests (see the module docstring).

    Args:
        cfg: The node's configuration (``publisher`` is ``None`` unless it maps).
        endpoint: This robot's wire endpoint.
        lock: The data interface's lock (the team maps answer requests from the publisher).
        outbox: Where messages go.
        book: Where publications are recorded.
        trails: Where the robot's own trajectory is recorded.
        submit: Hands a new map to the fusion thread (``None``: this robot does not fuse).
    """

    def __init__(self, cfg: NodeConfig, endpoint: Endpoint, lock: threading.RLock,
                 outbox: Outbox, book: StatusBook, trails: Trails,
                 submit: Submit | None) -> None:
        self.cfg = cfg
        self.endpoint = endpoint
        self.lock = lock
        self.outbox = outbox
        self.book = book
        self.trails = trails
        self.submit = submit
        self.publisher = MapPublisher(endpoint, cfg.stream) if cfg.maps_own else None
        self.dam = MapDam(cfg.dam)
        self.compression = CompressionStatus()
        self.pose: Pose2 | None = None
        self.pose_sender = PoseSender(cfg.poses)
        self.digests = DigestSchedule(cfg.digest_quiet, cfg.digest_rare)
        self._stamp_at: tuple[float, float] | None = None  # (map stamp, monotonic) last

    def resume(self, own: HeldMap) -> bool:
        """Continue from our map of an earlier run; whether there is a publisher to do so."""
        if self.publisher is None:
            return False
        self.publisher.resume(own)
        self.digests.resumed()
        current = self.publisher.current
        assert current is not None
        self.dam.resume(current, own.pose)
        self.pose = own.pose
        if self.submit is not None:
            self.submit(self.cfg.robot_id, current,
                        tree_version(self.endpoint.epoch, own.version))
        return True

    def peer_back(self) -> None:
        """A teammate came back (a partition healed, a restart): a full digest soon."""
        with self.lock:
            has_map = self.publisher is not None and self.publisher.current is not None
        if has_map:
            self.digests.joined(time.monotonic())

    def local(self, item: SourceItem) -> None:
        """A map from our own source, through the dam, or the robot's pose."""
        if isinstance(item, SourcePose):
            self.pose = item.pose
            self.pose_sender.update(item.pose, item.stamp)
            self.trails.add(self.cfg.robot_id, item.pose)
            return
        if item.pose is not None:
            self.pose = item.pose
            self.trails.add(self.cfg.robot_id, item.pose)
        self._stamp_at = (item.stamp, time.monotonic())
        out = self.dam.offer(item.grid, item.pose, item.stamp)
        if out is not None:
            self.publish(out.grid, out.stamp, out.pose)

    def flush(self) -> None:
        """The source ended: the dam's pending map goes out if it holds a change."""
        if self.publisher is not None:
            out = self.dam.flush()
            if out is not None:
                self.publish(out.grid, out.stamp, out.pose)

    def publish(self, grid: OccupancyGrid, stamp: float, pose: Pose2 | None) -> None:
        """Publish a new version of our map (on the map sender lane)."""
        assert self.publisher is not None
        with self.lock:
            msgs = self.publisher.publish(grid, stamp, pose, now=time.monotonic())
            current = self.publisher.current
            version = self.publisher.version
        for m in msgs:
            self.outbox.map(m)
        self.digests.changed(time.monotonic())
        self.book.published(self.endpoint.epoch, version, time.time())
        c = self.compression
        c.raw_bytes += grid.width * grid.height
        c.seed_bytes += len(lz4.block.compress(grid.data.tobytes(), store_size=False))
        c.sent_bytes += sum(len(m) for m in msgs)
        if self.submit is not None and current is not None:
            self.submit(self.cfg.robot_id, current, tree_version(self.endpoint.epoch, version))

    def tick_dam(self, now: float) -> None:
        """Let a map held back by the dam out once its interval passed (a live source's
        last map has no successor to carry it); the dam runs on the maps' stamps."""
        if self.publisher is None or self._stamp_at is None:
            return
        stamp, at = self._stamp_at
        rate = self.cfg.speed if self.cfg.speed > 0 else 1.0
        out = self.dam.tick(stamp + (now - at) * rate)
        if out is not None:
            self.publish(out.grid, out.stamp, out.pose)

    def tick_digest(self, now: float) -> None:
        """A digest when one can help (:mod:`mrgs.node.digests`)."""
        if self.publisher is None:
            return
        with self.lock:
            kind = self.digests.due(now, self.publisher.current is not None)
            if kind is None:
                return
            digest = self.publisher.digest(now, summary=kind is DigestKind.SUMMARY)
        self.outbox.drop("digest", digest)

    def send_pose(self, now: float) -> None:
        """Our pose when the pose policy says it is due (latest wins, never blocks)."""
        if self.publisher is None:
            return
        pose = self.pose_sender.due(now)
        if pose is None:
            return
        with self.lock:
            msg = self.publisher.pose_message(pose.pose, pose.stamp)
        self.outbox.drop("pose", msg)
