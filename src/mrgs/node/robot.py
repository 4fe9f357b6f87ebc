"""One robot: source → map dam → data interface → transport, and the fusion pipeline.

The node is composed per mode (seed §4.1.1, Fig. 4.3):

* ``mapper``: source, dam and publisher; answers teammates' repair requests.
* ``central``: no map of its own; receives every teammate's map and fuses.
* ``distributed``: everything.

Threads: a replay thread paces the source; the transport's callbacks only queue
messages into a bounded inbox; the node loop (:meth:`RobotNode.run`) handles the
inbox, the dam, publishing and status; the fusion thread
(:class:`~mrgs.node.fusion_worker.FusionWorker`) runs the merge tree so that a slow
alignment never stalls the network.

Keys (one team, see :mod:`mrgs.transport.keys`): maps, replies and keyframes on
``mrgs/<team>/<robot>/map``, poses on ``.../pose``, digests on ``.../digest``, repair
requests on ``.../req``; the queryable ``mrgs/<team>/<robot>/map/**`` answers a late
joiner's keyframe request, the queryable ``.../status`` an observer's status query
(:mod:`mrgs.node.status_service`: status is pulled, never pushed); the liveliness token
``mrgs/<team>/alive/<robot>`` tells who is in the team.

Traffic: poses go out at the pose source's rate within :class:`PosePolicy` (rate,
deadband, heartbeat; :mod:`mrgs.node.poses`), digests when they can help
(:mod:`mrgs.node.digests`), and every byte sent is metered by channel
(:mod:`mrgs.node.traffic`).
"""

from __future__ import annotations

import logging
import threading
import time
from collections import Counter
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import NamedTuple

import lz4.block

from mrgs.dam import DamPolicy, MapDam
from mrgs.errors import MrgsError
from mrgs.geometry import Pose2
from mrgs.node.digests import DigestKind, DigestSchedule
from mrgs.node.fusion_worker import FusionResult, FusionWorker
from mrgs.node.poses import PosePolicy, PoseSender, StampedPose, TeamPoses
from mrgs.node.sources import SourceItem, SourcePose, replay
from mrgs.node.status_service import StatusService, status_key
from mrgs.node.traffic import TrafficMeter
from mrgs.status import (
    CompleteStatus,
    CompressionStatus,
    FusionRecord,
    PeerStatus,
    RobotStatus,
    SamplePoint,
    pose_dict,
)
from mrgs.transport import Handle, Inbox, Overflow, QoS, Query, Sample, Transport
from mrgs.transport.base import Congestion, Priority
from mrgs.tree import MergeTree
from mrgs.wire import Endpoint, MapPublisher, StreamConfig, TeamMaps
from mrgs.wire.message import HASH_BYTES, Kind, Request, RequestMode, peek_kind

__all__ = ["MODES", "NodeConfig", "RobotNode"]

log = logging.getLogger(__name__)

MODES = ("distributed", "mapper", "central")

_POSE_QOS = QoS(reliable=False, congestion=Congestion.DROP, priority=Priority.INTERACTIVE_LOW,
                express=True)
_CTRL_QOS = QoS(reliable=True, congestion=Congestion.BLOCK, priority=Priority.DATA_HIGH,
                express=True)
_NO_HASH = bytes(HASH_BYTES)  # "no map held" (the wire decoder checks the length)


@dataclass
class NodeConfig:
    """How one robot runs."""

    robot_id: str
    team: str
    key: bytes
    mode: str = "distributed"
    out: Path | None = None
    speed: float = 1.0
    reference: str | None = None       # None: self (distributed), lowest id (central)
    method: str = "auto"
    dam: DamPolicy = field(default_factory=DamPolicy)
    stream: StreamConfig = field(default_factory=StreamConfig)
    status_interval: float = 2.0
    write_interval: float = 1.0
    poses: PosePolicy = field(default_factory=PosePolicy)
    digest_quiet: float = 2.0
    digest_rare: float = 60.0
    join_timeout: float = 3.0
    track_growth: float = 1.25
    keep_acceptance: float = 0.94


class _Event(NamedTuple):
    kind: str            # "sample", "local", "join", "leave", "done", "reply"
    key: str
    payload: bytes = b""
    item: SourceItem | None = None


class RobotNode:
    """One robot of the team (see the module docstring).

    Args:
        cfg: Configuration.
        transport: Open transport (the node declares and closes its own entities).
        source: The local maps (not for ``central`` robots).
    """

    def __init__(self, cfg: NodeConfig, transport: Transport,
                 source: Iterable[SourceItem] | None = None) -> None:
        if cfg.mode not in MODES:
            raise MrgsError(f"unknown mode {cfg.mode!r}: {', '.join(MODES)}")
        self.cfg = cfg
        self.transport = transport
        self.source = source if cfg.mode != "central" else None
        self.endpoint = Endpoint(cfg.robot_id, cfg.key)
        self.publisher = MapPublisher(self.endpoint, cfg.stream) if self.maps_own else None
        self.team = TeamMaps(self.endpoint, self.publisher)
        self.dam = MapDam(cfg.dam)
        self.inbox: Inbox[_Event] = Inbox(4096, Overflow.FIFO)
        self.stop_event = threading.Event()
        self._lock = threading.Lock()
        self._team_lock = threading.RLock()
        self._prefix = f"mrgs/{cfg.team}"
        self._me = f"{self._prefix}/{cfg.robot_id}"
        self._alive: dict[str, bool] = {}
        self._last_seen: dict[str, float] = {}
        self._peer_modes: dict[str, str] = {}
        self._held: dict[str, tuple[int, int]] = {}   # robot -> (epoch, version) fused
        self._rejected_local: Counter[str] = Counter()
        self._compression = CompressionStatus()
        self._published: dict[str, float] = {}
        self._included_at: dict[str, dict[str, float]] = {}
        self._fusion_log: list[FusionRecord] = []
        self._complete: CompleteStatus | None = None
        self._history: list[SamplePoint] = []
        self._source_done = self.source is None
        self._pose: Pose2 | None = None
        self._started = time.time()
        self._last_write = 0.0
        self._unwritten: FusionResult | None = None
        self._written: dict[str, int] = {}
        self._handles: list[Handle] = []
        self.meter = TrafficMeter()
        self.pose_sender = PoseSender(cfg.poses)
        self.team_poses = TeamPoses()
        self.digests = DigestSchedule(cfg.digest_quiet, cfg.digest_rare)
        self._transforms: dict[str, Pose2] = {}
        self._poses_written = -1
        self.worker: FusionWorker | None = None
        #: Called on the fusion thread with each new result and every placed robot's
        #: pose in the complete map (for example to publish them to ROS 2).
        self.listeners: list[Callable[[FusionResult, dict[str, Pose2]], None]] = []
        if self.fuses:
            from mrgs.fusion import FusionConfig, align
            from mrgs.fusion.track import track

            ref = cfg.reference if cfg.reference else (
                cfg.robot_id if cfg.mode == "distributed" else None)
            lenient = FusionConfig(min_acceptance=cfg.keep_acceptance)
            tree = MergeTree(
                lambda a, b: align(a, b, method=cfg.method),
                track_growth=cfg.track_growth, tracker=track,
                keeper=lambda a, b, t: track(a, b, t, lenient),
            )
            self.worker = FusionWorker(tree, ref, self._on_fusion)

    @property
    def maps_own(self) -> bool:
        """Whether this robot produces and publishes a map."""
        return self.cfg.mode in {"distributed", "mapper"}

    @property
    def fuses(self) -> bool:
        """Whether this robot builds a complete map."""
        return self.cfg.mode in {"distributed", "central"}

    # ------------------------------------------------------------------ lifecycle

    def run(self, duration: float | None = None) -> None:
        """Run until :attr:`stop_event` is set (or ``duration`` seconds pass)."""
        t = self.transport
        p = self._prefix
        self._handles += [
            t.declare_token(f"{p}/alive/{self.cfg.robot_id}"),
            t.subscribe_liveliness(f"{p}/alive/*", self._on_join, self._on_leave),
        ]
        service = StatusService(t, status_key(p, self.cfg.robot_id), self._status_message,
                                self.meter.count).start()
        self._handles.append(service)
        if self.publisher is not None:
            self._handles.append(t.subscribe(f"{p}/*/req", self._on_sample))
        if self.fuses:
            self._handles += [t.subscribe(f"{p}/*/map", self._on_sample),
                              t.subscribe(f"{p}/*/pose", self._on_sample),
                              t.subscribe(f"{p}/*/digest", self._on_sample)]
        if self.publisher is not None:
            self._handles.append(t.declare_queryable(f"{self._me}/map/**", self._on_query))
        if self.worker is not None:
            self.worker.start()
        replayer = None
        if self.source is not None:
            replayer = threading.Thread(target=self._replay, name="mrgs-replay", daemon=True)
            replayer.start()
        deadline = None if duration is None else time.monotonic() + duration
        next_status = 0.0
        next_poses = 0.0
        try:
            while not self.stop_event.is_set():
                if deadline is not None and time.monotonic() >= deadline:
                    break
                ev = self.inbox.get(timeout=0.05)
                if ev is not None:
                    self._handle(ev)
                now = time.monotonic()
                if self.publisher is not None:
                    self._send_control(now)
                self._write_outputs()
                poses_moved = self.team_poses.version != self._poses_written
                if now >= next_status or (poses_moved and now >= next_poses):
                    next_status = now + self.cfg.status_interval
                    next_poses = now + 1.0 / max(self.cfg.poses.rate, 0.2)
                    self._report()
        finally:
            self.stop_event.set()
            if replayer is not None:
                replayer.join(5)
            if self.worker is not None:
                self.worker.wait_idle(30)
                self.worker.stop()
            self._write_outputs(force=True)
            self._report(final=True)
            for h in reversed(self._handles):
                try:
                    h.close()
                except Exception:
                    log.debug("closing a declaration failed", exc_info=True)

    def stop(self) -> None:
        """Ask :meth:`run` to return."""
        self.stop_event.set()

    # ------------------------------------------------------------------ inputs

    def _replay(self) -> None:
        assert self.source is not None
        try:
            for item in replay(self.source, self.cfg.speed, self.stop_event):
                if isinstance(item, SourcePose) and self.cfg.speed > 0:
                    # A replayed pose happens now, on this robot's clock (see poses).
                    self.inbox.put(_Event("local", "", item=SourcePose(time.time(), item.pose)))
                else:
                    self.inbox.put(_Event("local", "", item=item))
        except MrgsError as exc:
            log.error("source failed: %s", exc)
        finally:
            self.inbox.put(_Event("done", ""))

    def _on_sample(self, sample: Sample) -> None:
        if sample.key.startswith(self._me + "/"):
            return  # our own publication, echoed by a wildcard subscription
        self.inbox.put(_Event("sample", sample.key, sample.payload))

    def _on_join(self, key: str) -> None:
        self.inbox.put(_Event("join", key))

    def _on_leave(self, key: str) -> None:
        self.inbox.put(_Event("leave", key))

    def _on_query(self, query: Query) -> list[tuple[str, bytes]]:
        """A teammate's keyframe / repair request, answered with our messages."""
        with self._team_lock:
            replies = self.team.receive(query.payload, time.monotonic())
        for r in replies:
            self.meter.count(r)
        # Zenoh only takes replies on keys that match the query (``.../map/sync``).
        key = query.key_expr if "*" not in query.key_expr else f"{self._me}/map/sync"
        return [(key, r) for r in replies]

    # ------------------------------------------------------------------ handling

    def _handle(self, ev: _Event) -> None:
        if ev.kind == "local" and ev.item is not None:
            self._local(ev.item)
        elif ev.kind == "sample":
            self._remote(ev.key, ev.payload)
        elif ev.kind == "join":
            self._join(ev.key)
        elif ev.kind == "leave":
            robot = ev.key.rsplit("/", 1)[-1]
            with self._lock:
                self._alive[robot] = False
        elif ev.kind == "done":
            if self.publisher is not None:
                out = self.dam.flush()
                if out is not None:
                    self._publish_map(out.grid, out.stamp, out.pose)
            self._source_done = True

    def _local(self, item: SourceItem) -> None:
        if isinstance(item, SourcePose):
            self._pose = item.pose
            self.pose_sender.update(item.pose, item.stamp)
            return
        if item.pose is not None:
            self._pose = item.pose
        out = self.dam.offer(item.grid, item.pose, item.stamp)
        if out is not None:
            self._publish_map(out.grid, out.stamp, out.pose)

    def _publish_map(self, grid: object, stamp: float, pose: Pose2 | None) -> None:
        assert self.publisher is not None
        from mrgs.grid import OccupancyGrid

        assert isinstance(grid, OccupancyGrid)
        with self._team_lock:
            msgs = self.publisher.publish(grid, stamp, pose, now=time.monotonic())
            current = self.publisher.current
            version = self.publisher.version
        sent = self._send_all(msgs, f"{self._me}/map", QoS())
        self.digests.changed(time.monotonic())
        now = time.time()
        with self._lock:
            self._published[str(version)] = now
            c = self._compression
            c.raw_bytes += grid.width * grid.height
            c.seed_bytes += len(lz4.block.compress(grid.data.tobytes(), store_size=False))
            c.sent_bytes += sent
        if self.worker is not None and current is not None:
            self.worker.submit(self.cfg.robot_id, current, version)

    def _remote(self, key: str, payload: bytes) -> None:
        robot = key[len(self._prefix) + 1:].split("/", 1)[0]   # mrgs/<team>/<robot>/...
        with self._lock:
            self._last_seen[robot] = time.time()
        with self._team_lock:
            out = self.team.receive(payload, time.monotonic())
            rx = self.team.receivers.get(robot)
            pose = None if rx is None else (rx.pose, rx.pose_stamp)
        if (pose is not None and pose[0] is not None and peek_kind(payload)[0] == Kind.POSE
                and self.team_poses.received(robot, pose[0], pose[1], time.time())):
            self._refresh_poses()
        for data in out:
            kind = peek_kind(data)[0]
            if kind == Kind.REQUEST:
                self._send(data, f"{self._me}/req", _CTRL_QOS)
            else:
                self._send(data, f"{self._me}/map", QoS())
        self._maybe_fuse(robot)

    def _maybe_fuse(self, robot: str) -> None:
        if self.worker is None or robot == self.cfg.robot_id:
            return
        with self._team_lock:
            state = self.team.get(robot)
        if state is None or state.map is None or not state.synced:
            return
        held = (state.epoch, state.version)
        if self._held.get(robot) == held:
            return
        self._held[robot] = held
        self.worker.submit(robot, state.map, _version_key(state.epoch, state.version))

    def _join(self, key: str) -> None:
        robot = key.rsplit("/", 1)[-1]
        with self._lock:
            back = robot in self._alive  # a teammate back from a partition or a restart
            self._alive[robot] = True
            self._last_seen[robot] = time.time()
        if robot == self.cfg.robot_id:
            return
        with self._team_lock:
            has_map = self.publisher is not None and self.publisher.current is not None
        if has_map and back:  # a new teammate pulls our keyframe itself
            self.digests.joined(time.monotonic())
        if not self.fuses:
            return
        threading.Thread(target=self._pull, args=(robot,), daemon=True,
                         name=f"mrgs-pull-{robot}").start()

    def _pull(self, robot: str) -> None:
        """Ask a (re)joining teammate's queryable for what we miss of its map.

        A robot we hold a synced map of (back from a partition) is asked for the changes
        since our version, which its publisher answers with a delta when it still has that
        version (few bytes); otherwise, and for a new teammate, for a keyframe.
        """
        with self._team_lock:
            state = self.team.get(robot)
            rx = self.team.receivers.get(robot)
            if state is not None and state.synced and rx is not None:
                req = Request(robot, state.epoch, RequestMode.SINCE, state.version, rx.hash)
            else:
                req = Request(robot, 0 if state is None else state.epoch,
                              RequestMode.KEYFRAME, 0, _NO_HASH)
        with self._team_lock:
            payload = self.endpoint.seal(0, time.time(), req)
        self.meter.count(payload)
        try:
            replies = self.transport.get(f"{self._prefix}/{robot}/map/sync", payload,
                                         timeout=self.cfg.join_timeout)
        except MrgsError as exc:
            log.info("pull from %s failed: %s", robot, exc)
            return
        for r in replies:
            self.inbox.put(_Event("sample", r.key, r.payload))

    # ------------------------------------------------------------------ outputs

    def _send(self, data: bytes, key: str, qos: QoS) -> int:
        try:
            self.transport.publish(key, data, qos=qos)
        except MrgsError as exc:
            log.warning("publish on %s failed: %s", key, exc)
            return 0
        self.meter.count(data)
        return len(data)

    def _send_control(self, now: float) -> None:
        """This robot's pose and digest when they are due (see the module docstring)."""
        assert self.publisher is not None
        pose = self.pose_sender.due(now)
        with self._team_lock:
            kind = self.digests.due(now, self.publisher.current is not None)
            digest = None if kind is None else self.publisher.digest(
                now, summary=kind is DigestKind.SUMMARY)
            msg = None if pose is None else self.publisher.pose_message(pose.pose, pose.stamp)
        if msg is not None:
            self._send(msg, f"{self._me}/pose", _POSE_QOS)
        if digest is not None:
            self._send(digest, f"{self._me}/digest", _CTRL_QOS)

    def _refresh_poses(self) -> None:
        """Every placed robot's latest pose in the complete map (at the pose rate)."""
        with self._lock:
            c = self._complete
            transforms = dict(self._transforms)
        if c is None:
            return
        poses = self.team_poses.all()
        own = self.pose_sender.latest
        if own is not None:
            poses[self.cfg.robot_id] = own
        placed = TeamPoses.in_complete(transforms, poses)
        with self._lock:
            c.poses.update({r: pose_dict(p.pose) for r, p in placed.items()})
            c.pose_stamps.update({r: p.stamp for r, p in placed.items()})

    def team_poses_now(self) -> tuple[dict[str, Pose2], dict[str, StampedPose]]:
        """The complete map's transforms and each robot's latest pose in its own map."""
        with self._lock:
            transforms = dict(self._transforms)
        poses = self.team_poses.all()
        own = self.pose_sender.latest
        if own is not None:
            poses[self.cfg.robot_id] = own
        return transforms, poses

    def _send_all(self, msgs: Iterable[bytes], key: str, qos: QoS) -> int:
        return sum(self._send(m, key, qos) for m in msgs)

    def _on_fusion(self, res: FusionResult) -> None:
        """Fusion thread: record the new complete map and write it out (rate-limited)."""
        c = res.complete
        own_poses: dict[str, Pose2] = {}
        poses: dict[str, dict[str, float]] = {}
        for r, t in c.transforms.items():
            with self._team_lock:
                other = self.team.get(r)
            stream = self.team_poses.get(r)
            pose = self._pose if r == self.cfg.robot_id else (
                stream.pose if stream is not None else None if other is None else other.pose)
            if pose is not None:
                own_poses[r] = pose
                poses[r] = pose_dict(t @ pose)
        included = {r: _version_of(v) for r, v in res.included.items()}
        status = CompleteStatus(
            reference=c.reference, placed=sorted(c.transforms), unplaced=list(c.unplaced),
            transforms={r: pose_dict(t) for r, t in c.transforms.items()}, poses=poses,
            width=c.grid.width, height=c.grid.height, resolution=c.grid.resolution,
            origin=list(c.grid.origin), included=included,
        )
        with self._lock:
            status.version = (self._complete.version + 1) if self._complete else 1
            status.path = self._complete.path if self._complete else ""
            self._complete = status
            self._transforms = dict(c.transforms)
            self._unwritten = res
            for r, v in included.items():
                self._included_at.setdefault(r, {}).setdefault(str(v), res.time)
            for d in res.decisions:
                self._fusion_log.append(FusionRecord(
                    list(d.left), list(d.right), d.accepted, d.acceptance, d.overlap,
                    d.reason, d.source, res.time))
            del self._fusion_log[:-200]
        for listener in self.listeners:
            try:
                listener(res, own_poses)
            except Exception:
                log.exception("a fusion listener failed")

    def _write_outputs(self, force: bool = False) -> None:
        """Write the latest complete map and the local maps it was made of (rate-limited).

        ``<out>/complete.yaml`` (+ ``.pgm``, ``.png``) and ``<out>/maps/<robot>.yaml`` for
        every robot's map the tree holds, rewritten only when its version changed.
        """
        with self._lock:
            res = self._unwritten
        if res is None or self.cfg.out is None:
            return
        now = time.monotonic()
        if not force and now - self._last_write < self.cfg.write_interval:
            return
        from mrgs.io.mapfile import save_map
        from mrgs.io.render import save_png

        self._last_write = now
        out = self.cfg.out
        (out / "maps").mkdir(parents=True, exist_ok=True)
        for robot, grid in res.grids.items():
            version = res.included.get(robot)
            if version is not None and self._written.get(robot) != version:
                save_map(grid, out / "maps" / f"{robot}.yaml")
                self._written[robot] = version
        path = str(save_map(res.complete.grid, out / "complete.yaml"))
        try:
            save_png(res.complete.grid, out / "complete.png")
        except MrgsError as exc:
            log.warning("complete map PNG not written: %s", exc)
        with self._lock:
            if self._unwritten is res:
                self._unwritten = None
            if self._complete is not None:
                self._complete.path = path

    def status(self) -> RobotStatus:
        """A snapshot of everything this robot reports."""
        snap = self.transport.stats.snapshot()
        with self._team_lock, self._lock:
            peers: dict[str, PeerStatus] = {}
            names = set(self._alive) | set(self.team.receivers) | set(self._last_seen)
            names.discard(self.cfg.robot_id)
            for r in sorted(names):
                st = self.team.get(r)
                peers[r] = PeerStatus(
                    alive=self._alive.get(r, False), mode=self._peer_modes.get(r, ""),
                    last_seen=self._last_seen.get(r, 0.0),
                    map_version=None if st is None else st.version,
                    epoch=None if st is None else st.epoch,
                    bytes_received=0,  # the transport no longer counts per sender
                )
            # Zenoh delivers our own publications to our wildcard subscriptions too.
            own_echo = 0  # the transport counts per channel only (echoes included)
            rejected = Counter(self.team.rejected) + self._rejected_local
            self._history.append(SamplePoint(time.time(), snap.bytes_sent,
                                             snap.bytes_received - own_echo))
            del self._history[:-600]
            held = {r: s.version for r, s in self.team.maps().items()}
            if self.publisher is not None:
                held[self.cfg.robot_id] = self.publisher.version
            return RobotStatus(
                robot=self.cfg.robot_id, team=self.cfg.team, mode=self.cfg.mode,
                epoch=self.endpoint.epoch, time=time.time(), started=self._started,
                source_done=self._source_done,
                map_version=None if self.publisher is None else self.publisher.version,
                pose=None if self._pose is None else pose_dict(self._pose),
                bytes_sent=snap.bytes_sent,
                bytes_received=snap.bytes_received - own_echo,
                messages_sent=snap.messages_sent, messages_received=snap.messages_received,
                received_by_channel=dict(snap.received_by_channel),
                bytes_sent_by_channel=self.meter.by_channel(snap.bytes_sent),
                overhead_bytes=self.meter.overhead,
                pose_latency=self.team_poses.latencies(),
                rejected=dict(rejected), peers=peers,
                compression=CompressionStatus(**vars(self._compression)),
                fusion=list(self._fusion_log),
                fusions_total=0 if self.worker is None else self.worker.fusions_total,
                complete=self._complete, versions_held=held,
                published=dict(self._published),
                included_at={r: dict(v) for r, v in self._included_at.items()},
                history=list(self._history),
            )

    def _report(self, final: bool = False) -> None:
        self._poses_written = self.team_poses.version
        self._refresh_poses()
        st = self.status()
        if self.cfg.out is not None:
            self.cfg.out.mkdir(parents=True, exist_ok=True)
            st.write(self.cfg.out / "status.json")

    def _status_message(self) -> bytes:
        """The signed status an observer's query gets (the full history stays on disk)."""
        from mrgs.wire.message import StatusBody

        st = self.status()
        lean = replace(st, history=[], published={}, included_at={}, pose_latency=[],
                       fusion=st.fusion[-10:])
        with self._team_lock:
            return self.endpoint.seal(st.map_version or 0, st.time, StatusBody(lean.to_wire()))


def _version_key(epoch: int, version: int) -> int:
    """One increasing number per (epoch, version): the tree's version of a teammate's map."""
    return (epoch << 24) | (version & 0xFFFFFF)


def _version_of(key: int) -> int:
    return key & 0xFFFFFF
