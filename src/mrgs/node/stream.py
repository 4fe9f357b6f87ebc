"""The robot's data interface: its map stream out, its teammates' streams in.

:class:`MapStream` owns the wire state machines (publisher, team maps, dam) and the
threads that keep the node loop from waiting on the network (sender lanes, catch-up
queries). Transport callbacks reach it only through :meth:`MapStream.admit`, which
queues nothing that is not signed; the node loop calls the rest.

Besides maps it sends the robot's pose when the pose policy says so
(:class:`~mrgs.node.poses.PoseSender`: rate, deadband, heartbeat), digests when they can
help (:class:`~mrgs.node.digests.DigestSchedule`), and keeps the teammates' poses from
their pose messages (:class:`~mrgs.node.poses.TeamPoses`) and every robot's trajectory
for the complete map's footprint filter (:class:`~mrgs.node.trails.Trails`).
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable

import lz4.block

from mrgs.dam import MapDam
from mrgs.errors import DataError, MrgsError, WireError
from mrgs.geometry import Pose2
from mrgs.grid import OccupancyGrid
from mrgs.node.book import StatusBook, tree_version
from mrgs.node.config import NodeConfig
from mrgs.node.digests import DigestKind, DigestSchedule
from mrgs.node.ingress import Ingress
from mrgs.node.poses import PoseSender, TeamPoses
from mrgs.node.pull import Puller
from mrgs.node.sender import Sender
from mrgs.node.sources import SourceItem, SourcePose
from mrgs.node.store import StateStore
from mrgs.node.trails import Trails
from mrgs.status import CompressionStatus
from mrgs.transport import MAP_QOS, QoS, Query, Transport
from mrgs.transport.base import Congestion, Priority, channel_of
from mrgs.wire import Endpoint, MapPublisher, TeamMaps
from mrgs.wire.message import (
    HASH_BYTES,
    Kind,
    Request,
    RequestMode,
    SharedAlignment,
    StatusBody,
    Verified,
    peek_kind,
)
from mrgs.wire.team import read_status

__all__ = ["MapStream"]

log = logging.getLogger(__name__)

POSE_QOS = QoS(reliable=False, congestion=Congestion.DROP, priority=Priority.INTERACTIVE_LOW,
               express=True)
CTRL_QOS = QoS(reliable=True, congestion=Congestion.BLOCK, priority=Priority.DATA_HIGH,
               express=True)
_NO_HASH = bytes(HASH_BYTES)  # "no map held" (the wire decoder checks the length)

#: Called with a robot, its map and its tree version when a map is ready to fuse.
Submit = Callable[[str, OccupancyGrid, int], None]


class MapStream:
    """Publishes this robot's map and rebuilds its teammates' (see the module docstring).

    Args:
        cfg: The node's configuration.
        endpoint: This robot's wire endpoint (its epoch).
        transport: Where to send and query.
        ingress: Where verified teammates' messages are queued.
        book: Where verified senders and publications are recorded.
        submit: Hands a map to the fusion thread (``None``: this robot does not fuse).
    """

    def __init__(self, cfg: NodeConfig, endpoint: Endpoint, transport: Transport,
                 ingress: Ingress, book: StatusBook, submit: Submit | None) -> None:
        self.cfg = cfg
        self.endpoint = endpoint
        self.transport = transport
        self.ingress = ingress
        self.book = book
        self.submit = submit
        self.publisher = MapPublisher(endpoint, cfg.stream) if cfg.maps_own else None
        self.team = TeamMaps(endpoint, self.publisher)
        self.dam = MapDam(cfg.dam)
        self.lock = threading.RLock()
        self.compression = CompressionStatus()
        self.pose: Pose2 | None = None
        self.prefix = f"mrgs/{cfg.team}"
        self.me = f"{self.prefix}/{cfg.robot_id}"
        self._stamp_at: tuple[float, float] | None = None  # (map stamp, monotonic) last
        self._held: dict[str, tuple[int, int]] = {}   # robot -> (epoch, version) fused
        self._senders: dict[str, Sender] = {}
        self._puller: Puller | None = None
        self.pose_sender = PoseSender(cfg.poses)
        self.team_poses = TeamPoses()
        self.trails = Trails(cfg.footprint_radius)
        self.digests = DigestSchedule(cfg.digest_quiet, cfg.digest_rare)
        self._alive_seen: set[str] = set()
        #: Gets each teammate's signed shared alignment (:mod:`mrgs.node.alignments`).
        self.on_alignment: Callable[[str, SharedAlignment], None] | None = None

    # ------------------------------------------------------------------ lifecycle

    def start(self) -> None:
        """Start the sender lanes and, for a fusing robot, the catch-up workers."""
        self._senders = {n: Sender(self.transport, n, self.ingress.dropped)
                         for n in ("map", "ctrl")}
        if self.submit is not None:
            self._puller = Puller(self.pull, lambda r: r in self.team.receivers)

    def stop(self) -> None:
        """Stop asking, then send what is queued (bounded) and stop the senders."""
        if self._puller is not None:
            self._puller.close()
        for s in self._senders.values():
            s.close()

    def resume(self, store: StateStore) -> list[str]:
        """Read back the last maps of an earlier run; returns the robots resumed."""
        held = store.load()
        own = held.pop(self.cfg.robot_id, None)
        done = sorted(held)
        if own is not None and self.publisher is not None:
            self.publisher.resume(own)
            self.digests.resumed()
            current = self.publisher.current
            assert current is not None
            self.dam.resume(current, own.pose)
            self.pose = own.pose
            if self.submit is not None:
                self.submit(self.cfg.robot_id, current,
                            tree_version(self.endpoint.epoch, own.version))
            done.append(own.robot_id)
        for h in held.values():
            self.team.restore(h)
            self.maybe_fuse(h.robot_id)
        return done

    def save(self, store: StateStore) -> None:
        """Persist our map and every teammate's map held (the unchanged ones skipped)."""
        with self.lock:
            held = [rx.held() for rx in self.team.receivers.values()]
            if self.publisher is not None:
                held.append(self.publisher.held())
        for h in held:
            if h is not None:
                store.save(h)

    # ------------------------------------------------------------------ inputs

    def admit(self, key: str, payload: bytes) -> None:
        """Transport thread: check the signature; queue only what verified."""
        if key.startswith(self.me + "/"):
            self.book.echo(channel_of(key), len(payload))  # our own, echoed by a wildcard
            return
        v = self.team.admit(payload)
        if v is not None:
            self.book.heard(v.robot_id, len(payload), time.time())
            self.ingress.remote(v)

    def on_query(self, query: Query) -> list[tuple[str, bytes]]:
        """Transport thread: a teammate's keyframe / repair request, answered."""
        with self.lock:
            replies = self.team.receive(query.payload, time.monotonic())
        # Zenoh only takes replies on keys that match the query (``.../map/sync``).
        key = query.key_expr if "*" not in query.key_expr else f"{self.me}/map/sync"
        return [(key, r) for r in replies]

    def want(self, robot: str) -> None:
        """A teammate (re)joined: catch up with it off the loop; one back from a partition
        (or a restart) gets a full digest soon (a new one pulls our keyframe itself)."""
        if robot == self.cfg.robot_id:
            return
        back = robot in self._alive_seen
        self._alive_seen.add(robot)
        with self.lock:
            has_map = self.publisher is not None and self.publisher.current is not None
        if back and has_map:
            self.digests.joined(time.monotonic())
        if self._puller is not None:
            self._puller.want(robot)

    # ------------------------------------------------------------------ node loop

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
            self._senders["map"].send(f"{self.me}/map", m, MAP_QOS)
        self.digests.changed(time.monotonic())
        self.book.published(self.endpoint.epoch, version, time.time())
        c = self.compression
        c.raw_bytes += grid.width * grid.height
        c.seed_bytes += len(lz4.block.compress(grid.data.tobytes(), store_size=False))
        c.sent_bytes += sum(len(m) for m in msgs)
        if self.submit is not None and current is not None:
            self.submit(self.cfg.robot_id, current, tree_version(self.endpoint.epoch, version))

    def remote(self, v: Verified) -> None:
        """A verified teammate's message: a status, or map stream traffic."""
        msg = self.team.open(v)   # the body: pure, outside the lock
        if msg is None:
            return
        if isinstance(msg.body, StatusBody):
            try:
                self.book.mode(msg.robot_id, read_status(msg).mode)
            except WireError as exc:
                self.team.rejected.count(exc.reason)
            except DataError:
                self.team.rejected.count("bad_status")
            return
        if isinstance(msg.body, SharedAlignment):
            if self.on_alignment is not None:
                self.on_alignment(msg.robot_id, msg.body)
            return
        with self.lock:
            out = self.team.apply(msg, time.monotonic())
            rx = self.team.receivers.get(msg.robot_id)
            pose = None if rx is None else rx.pose
        if pose is not None:
            self.trails.add(msg.robot_id, pose)   # its pose and map messages' poses
            if msg.kind == Kind.POSE:
                self.team_poses.received(msg.robot_id, pose, msg.stamp, time.time())
        for data in out:
            kind = peek_kind(data)[0]
            if kind == Kind.REQUEST:
                self._senders["ctrl"].send(f"{self.me}/req", data, CTRL_QOS)
            else:
                self._senders["map"].send(f"{self.me}/map", data, MAP_QOS)
        self.maybe_fuse(msg.robot_id)

    def maybe_fuse(self, robot: str) -> None:
        """Hand a teammate's map to the fusion thread when a new version is synced."""
        if self.submit is None or robot == self.cfg.robot_id:
            return
        with self.lock:
            state = self.team.get(robot)
        if state is None or state.map is None or not state.synced:
            return
        held = (state.epoch, state.version)
        if self._held.get(robot) == held:
            return
        self._held[robot] = held
        self.submit(robot, state.map, tree_version(state.epoch, state.version))

    def pull(self, robot: str) -> None:
        """Ask a (re)joining teammate's queryable for what we miss of its map.

        A robot whose map we hold (back from a partition, or from an earlier run) is
        asked for the changes since that version, by hash, which its publisher answers
        with a delta when it still has that version; otherwise for a keyframe.
        """
        with self.lock:
            state = self.team.get(robot)
            rx = self.team.receivers.get(robot)
            if state is not None and rx is not None and rx.cells is not None:
                req = Request(robot, rx.epoch or 0, RequestMode.SINCE, rx.version, rx.hash)
            else:
                req = Request(robot, 0 if state is None else state.epoch,
                              RequestMode.KEYFRAME, 0, _NO_HASH)
            payload = self.endpoint.seal(0, time.time(), req)
        replies = self.transport.get(f"{self.prefix}/{robot}/map/sync", payload,
                                     timeout=self.cfg.join_timeout)
        for r in replies:
            self.admit(r.key, r.payload)

    # ------------------------------------------------------------------ periodic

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

    def tick_repair(self, now: float) -> None:
        """Repair requests left unanswered, asked again (:meth:`MapReceiver.retry`)."""
        with self.lock:
            out = self.team.retry()
        for data in out:
            self._senders["ctrl"].send(f"{self.me}/req", data, CTRL_QOS)

    def tick_digest(self, now: float) -> None:
        """A digest when one can help (:mod:`mrgs.node.digests`)."""
        if self.publisher is None:
            return
        with self.lock:
            kind = self.digests.due(now, self.publisher.current is not None)
            if kind is None:
                return
            digest = self.publisher.digest(now, summary=kind is DigestKind.SUMMARY)
        self.send(f"{self.me}/digest", digest, POSE_QOS)

    def send_pose(self, now: float) -> None:
        """Our pose when the pose policy says it is due (latest wins, never blocks)."""
        if self.publisher is None:
            return
        pose = self.pose_sender.due(now)
        if pose is None:
            return
        with self.lock:
            msg = self.publisher.pose_message(pose.pose, pose.stamp)
        self.send(f"{self.me}/pose", msg, POSE_QOS)

    def send_alignment(self, body: SharedAlignment) -> None:
        """Publish a global alignment this robot computed (fusion thread; ctrl lane)."""
        lane = self._senders.get("ctrl")
        if lane is None:
            return
        with self.lock:
            data = self.endpoint.seal(0, time.time(), body)
        lane.send(f"{self.me}/align", data, CTRL_QOS)

    def send(self, key: str, data: bytes, qos: QoS) -> None:
        """Publish a small DROP message from the loop (it never blocks)."""
        try:
            self.transport.publish(key, data, qos=qos)
        except MrgsError as exc:
            log.warning("publish on %s failed: %s", key, exc)
