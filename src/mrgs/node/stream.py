"""The robot's data interface: its map stream out, its teammates' streams in.

:class:`MapStream` owns the wire state machines and the threads that keep the node loop
from waiting on the network. Its parts: :class:`~mrgs.node.own_map.OwnMap` (this
robot's dam, publisher, pose and digests), :class:`~mrgs.node.outbox.Outbox` (the
sender lanes and the loop's small ``DROP`` messages) and the team side kept here: the
teammates' maps (:class:`~mrgs.wire.TeamMaps`), their poses from their pose messages
(:class:`~mrgs.node.poses.TeamPoses`), every robot's trajectory for the complete map's
footprint filter (:class:`~mrgs.node.trails.Trails`) and catch-up queries
(:class:`~mrgs.node.pull.Puller`). Transport callbacks reach it only through
:meth:`MapStream.admit`, which queues nothing that is not signed; the node loop calls
the rest.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable

from mrgs.dam import MapDam
from mrgs.errors import DataError, WireError
from mrgs.geometry import Pose2
from mrgs.node.book import StatusBook, tree_version
from mrgs.node.config import NodeConfig
from mrgs.node.ingress import Ingress
from mrgs.node.outbox import Outbox
from mrgs.node.own_map import OwnMap, Submit
from mrgs.node.poses import TeamPoses
from mrgs.node.pull import Puller
from mrgs.node.store import StateStore
from mrgs.node.trails import Trails
from mrgs.transport import Query, Transport
from mrgs.transport.base import channel_of
from mrgs.wire import Endpoint, MapPublisher, TeamMaps
from mrgs.wire.message import (
    HASH_BYTES,
    Kind,
    Request,
    RequestMode,
    SharedAlignment,
    StatusBody,
    Verified,
)
from mrgs.wire.team import read_status

__all__ = ["MapStream", "Submit"]

_NO_HASH = bytes(HASH_BYTES)  # "no map held" (the wire decoder checks the length)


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
        self.lock = threading.RLock()
        self.prefix = f"mrgs/{cfg.team}"
        self.me = f"{self.prefix}/{cfg.robot_id}"
        self.trails = Trails(cfg.footprint_radius)
        self.outbox = Outbox(transport, self.me, ingress.dropped)
        self.own = OwnMap(cfg, endpoint, self.lock, self.outbox, book, self.trails, submit)
        self.team = TeamMaps(endpoint, self.own.publisher)
        self.team_poses = TeamPoses()
        self._held: dict[str, tuple[int, int]] = {}   # robot -> (epoch, version) fused
        self._puller: Puller | None = None
        self._alive_seen: set[str] = set()
        #: Gets each teammate's signed shared alignment (:mod:`mrgs.node.alignments`).
        self.on_alignment: Callable[[str, SharedAlignment], None] | None = None

    @property
    def publisher(self) -> MapPublisher | None:
        """This robot's map publisher (``None`` unless it maps)."""
        return self.own.publisher

    @property
    def dam(self) -> MapDam:
        """This robot's map dam."""
        return self.own.dam

    @property
    def pose(self) -> Pose2 | None:
        """This robot's latest pose in its own map."""
        return self.own.pose

    # ------------------------------------------------------------------ lifecycle

    def start(self) -> None:
        """Start the sender lanes and, for a fusing robot, the catch-up workers."""
        self.outbox.start()
        if self.submit is not None:
            self._puller = Puller(self.pull, lambda r: r in self.team.receivers)

    def stop(self) -> None:
        """Stop asking, then send what is queued (bounded) and stop the senders."""
        if self._puller is not None:
            self._puller.close()
        self.outbox.close()

    def resume(self, store: StateStore) -> list[str]:
        """Read back the last maps of an earlier run; returns the robots resumed."""
        held = store.load()
        own = held.pop(self.cfg.robot_id, None)
        done = sorted(held)
        if own is not None and self.own.resume(own):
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
        if back:
            self.own.peer_back()
        if self._puller is not None:
            self._puller.want(robot)

    # ------------------------------------------------------------------ node loop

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
            self.outbox.route(data)
        self.maybe_fuse(msg.robot_id)

    def send_alignment(self, body: SharedAlignment) -> None:
        """Publish a global alignment this robot computed (fusion thread; ctrl lane)."""
        with self.lock:
            data = self.endpoint.seal(0, time.time(), body)
        self.outbox.align(data)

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

    def tick_repair(self, now: float) -> None:
        """Repair requests left unanswered, asked again (:meth:`MapReceiver.retry`)."""
        with self.lock:
            out = self.team.retry()
        for data in out:
            self.outbox.request(data)
