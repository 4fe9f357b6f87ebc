"""One robot: source → map dam → data interface → transport, and the fusion pipeline.

The node is composed per mode (seed §4.1.1, Fig. 4.3):

* ``mapper``: source, dam and publisher; answers teammates' repair requests.
* ``central``: no map of its own; receives every teammate's map and fuses.
* ``distributed``: everything.

Parts, each in its own module: :class:`~mrgs.node.ingress.Ingress` (the loop's
bounded, trust-separated inputs), :class:`~mrgs.node.sender.Sender` (maps and requests
published off the loop), :class:`~mrgs.node.pull.Puller` (catch-up queries),
:class:`~mrgs.node.book.StatusBook` (what the status reports),
:class:`~mrgs.node.outputs.MapWriter` (files), :class:`~mrgs.node.store.StateStore`
(what a restart reads back) and :class:`~mrgs.node.fusion_worker.FusionWorker` (the
merge tree on its own thread). :class:`RobotNode` wires them.

Threads: a replay thread paces the source into the ingress; transport callbacks check
signatures (cheap) and queue only verified messages; the node loop
(:meth:`RobotNode.run`) handles one input at a time and then runs the periodic tasks of
:attr:`RobotNode.periodic` (dam, digests, pose, files, state, status: add new periodic
publishers there).

Keys (one team, see :mod:`mrgs.transport.keys`): maps, replies and keyframes on
``mrgs/<team>/<robot>/map``, poses on ``.../pose``, digests on ``.../digest``, repair
requests on ``.../req``; the queryable ``mrgs/<team>/<robot>/map/**`` answers a late
joiner's keyframe request, the queryable ``.../status`` an observer's status query
(:mod:`mrgs.node.status_service`: status is pulled, never pushed); the liveliness token
``mrgs/<team>/alive/<robot>`` tells who is in the team.

Traffic: poses go out at the pose source's rate within a
:class:`~mrgs.node.poses.PosePolicy` (rate, deadband, heartbeat), digests when they can
help (:mod:`mrgs.node.digests`), and every byte sent is metered by channel
(:mod:`mrgs.node.traffic`).
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, replace

import lz4.block

from mrgs.dam import MapDam
from mrgs.errors import DataError, MrgsError, WireError
from mrgs.geometry import Pose2
from mrgs.grid import OccupancyGrid
from mrgs.node.book import StatusBook, tree_version, untree_version
from mrgs.node.config import MODES, NodeConfig
from mrgs.node.digests import DigestKind, DigestSchedule
from mrgs.node.fusion_worker import FusionResult, FusionWorker
from mrgs.node.ingress import Event, Ingress
from mrgs.node.outputs import MapWriter
from mrgs.node.poses import PoseSender, StampedPose, TeamPoses
from mrgs.node.pull import Puller
from mrgs.node.sender import Sender
from mrgs.node.sources import SourceItem, SourcePose, replay
from mrgs.node.status_service import StatusService, status_key
from mrgs.node.store import StateStore
from mrgs.node.traffic import MeteredTransport, TrafficMeter
from mrgs.status import CompleteStatus, CompressionStatus, RobotStatus, pose_dict
from mrgs.transport import MAP_QOS, Handle, QoS, Query, Sample, Transport
from mrgs.transport.base import Congestion, Priority, channel_of
from mrgs.tree import MergeTree
from mrgs.wire import Endpoint, MapPublisher, TeamMaps, new_epoch
from mrgs.wire.message import (
    HASH_BYTES,
    Kind,
    Request,
    RequestMode,
    StatusBody,
    Verified,
    peek_kind,
)
from mrgs.wire.team import read_status

__all__ = ["MODES", "NodeConfig", "Periodic", "RobotNode"]

log = logging.getLogger(__name__)

_POSE_QOS = QoS(reliable=False, congestion=Congestion.DROP, priority=Priority.INTERACTIVE_LOW,
                express=True)
_CTRL_QOS = QoS(reliable=True, congestion=Congestion.BLOCK, priority=Priority.DATA_HIGH,
                express=True)
_NO_HASH = bytes(HASH_BYTES)  # "no map held" (the wire decoder checks the length)


@dataclass
class Periodic:
    """A task of the node loop run every ``interval`` seconds (monotonic clock)."""

    name: str
    interval: float
    run: Callable[[float], None]
    due: float = 0.0

    def maybe(self, now: float) -> None:
        """Run if due."""
        if now >= self.due:
            self.due = now + self.interval
            self.run(now)


class RobotNode:
    """One robot of the team (see the module docstring).

    Args:
        cfg: Configuration.
        transport: Open transport (the node declares and closes its own entities).
        source: The local maps (not for ``central`` robots).
        clock: Wall clock for epochs (injectable: a robot's clock may be set back).
    """

    def __init__(self, cfg: NodeConfig, transport: Transport,
                 source: Iterable[SourceItem] | None = None,
                 clock: Callable[[], float] = time.time) -> None:
        if cfg.mode not in MODES:
            raise MrgsError(f"unknown mode {cfg.mode!r}: {', '.join(MODES)}")
        self.cfg = cfg
        self.meter = TrafficMeter()
        self.transport: Transport = MeteredTransport(transport, self.meter)
        self.source = source if cfg.mode != "central" else None
        self.endpoint = Endpoint(cfg.robot_id, cfg.key, new_epoch(cfg.state_dir, clock))
        self.publisher = MapPublisher(self.endpoint, cfg.stream) if cfg.maps_own else None
        self.team = TeamMaps(self.endpoint, self.publisher)
        self.dam = MapDam(cfg.dam)
        self.ingress = Ingress(per_sender=cfg.per_sender, local_max=cfg.local_queue)
        self.book = StatusBook(cfg.robot_id)
        self.store = None if cfg.state_dir is None else StateStore(cfg.state_dir)
        self.writer = None if cfg.out is None else MapWriter(cfg.out, cfg.write_interval)
        self.stop_event = threading.Event()
        self._team_lock = threading.RLock()
        self._prefix = f"mrgs/{cfg.team}"
        self._me = f"{self._prefix}/{cfg.robot_id}"
        self._compression = CompressionStatus()
        self._source_done = self.source is None
        self._pose: Pose2 | None = None
        self._started = time.time()
        self._stamp_at: tuple[float, float] | None = None  # (map stamp, monotonic) last
        self._held: dict[str, tuple[int, int]] = {}   # robot -> (epoch, version) fused
        self._handles: list[Handle] = []
        self._senders: dict[str, Sender] = {}
        self._puller: Puller | None = None
        self.pose_sender = PoseSender(cfg.poses)
        self.team_poses = TeamPoses()
        self.digests = DigestSchedule(cfg.digest_quiet, cfg.digest_rare)
        self._alive_seen: set[str] = set()
        self._poses_written = -1
        self.worker = self._fusion_worker() if cfg.fuses else None
        #: Called on the fusion thread with each new result and every placed robot's
        #: pose in the complete map (for example to publish them to ROS 2).
        self.listeners: list[Callable[[FusionResult, dict[str, Pose2]], None]] = []
        #: The node loop's periodic tasks, run after every input (or 50 ms idle).
        self.periodic: list[Periodic] = [
            Periodic("dam", 0.1, self._tick_dam),
            Periodic("digest", 0.1, self._tick_digest),
            Periodic("pose", 0.05, self._send_pose),
            Periodic("files", cfg.write_interval, lambda now: self._write_files()),
            Periodic("state", cfg.write_interval, lambda now: self._save_state()),
            Periodic("status", cfg.status_interval, lambda now: self._report()),
            # status.json carries the teammates' poses at the pose rate
            Periodic("poses", 1.0 / max(cfg.poses.rate, 0.2), self._report_poses),
        ]
        self._resume()

    @property
    def maps_own(self) -> bool:
        """Whether this robot produces and publishes a map."""
        return self.cfg.maps_own

    @property
    def fuses(self) -> bool:
        """Whether this robot builds a complete map."""
        return self.cfg.fuses

    def _fusion_worker(self) -> FusionWorker:
        from mrgs.fusion import FusionConfig, align
        from mrgs.fusion.track import track

        cfg = self.cfg
        ref = cfg.reference if cfg.reference else (
            cfg.robot_id if cfg.mode == "distributed" else None)
        lenient = FusionConfig(min_acceptance=cfg.keep_acceptance)
        tree = MergeTree(
            lambda a, b: align(a, b, method=cfg.method),
            track_growth=cfg.track_growth, tracker=track,
            keeper=lambda a, b, t: track(a, b, t, lenient),
        )
        return FusionWorker(tree, ref, self._on_fusion)

    def _resume(self) -> None:
        """Read back the last maps of an earlier run with the same ``--out``."""
        if self.store is None or not self.cfg.resume:
            return
        held = self.store.load()
        own = held.pop(self.cfg.robot_id, None)
        if own is not None and self.publisher is not None:
            self.publisher.resume(own)
            self.digests.resumed()
            current = self.publisher.current
            assert current is not None
            self.dam.resume(current, own.pose)
            self._pose = own.pose
            if self.worker is not None:
                self.worker.submit(self.cfg.robot_id, current,
                                   tree_version(self.endpoint.epoch, own.version))
        for h in held.values():
            self.team.restore(h)
            self._maybe_fuse(h.robot_id)
        if held or own is not None:
            log.info("resumed %s from %s", sorted([*held, *([own.robot_id] if own else [])]),
                     self.store.folder)

    # ------------------------------------------------------------------ lifecycle

    def run(self, duration: float | None = None) -> None:
        """Run until :attr:`stop_event` is set (or ``duration`` seconds pass)."""
        self._declare()
        t = self.transport
        self._senders = {n: Sender(t, n, self.ingress.dropped) for n in ("map", "ctrl")}
        if self.fuses:
            self._puller = Puller(self._pull, lambda r: r in self.team.receivers)
        if self.worker is not None:
            self.worker.start()
        replayer = None
        if self.source is not None:
            replayer = threading.Thread(target=self._replay, name="mrgs-replay", daemon=True)
            replayer.start()
        deadline = None if duration is None else time.monotonic() + duration
        try:
            while not self.stop_event.is_set():
                if deadline is not None and time.monotonic() >= deadline:
                    break
                ev = self.ingress.get(timeout=0.05)
                if ev is not None:
                    self._handle(ev)
                now = time.monotonic()
                for task in self.periodic:
                    task.maybe(now)
        finally:
            self._shutdown(replayer)

    def _declare(self) -> None:
        t, p = self.transport, self._prefix
        self._handles += [
            t.declare_token(f"{p}/alive/{self.cfg.robot_id}"),
            t.subscribe_liveliness(f"{p}/alive/*", self._on_join, self._on_leave),
            StatusService(t, status_key(p, self.cfg.robot_id), self._status_message).start(),
        ]
        if self.publisher is not None:
            self._handles.append(t.subscribe(f"{p}/*/req", self._on_sample))
        if self.fuses:
            self._handles += [t.subscribe(f"{p}/*/{c}", self._on_sample)
                              for c in ("map", "pose", "digest")]
        if self.publisher is not None:
            self._handles.append(t.declare_queryable(f"{self._me}/map/**", self._on_query))

    def _shutdown(self, replayer: threading.Thread | None) -> None:
        self.stop_event.set()
        self.ingress.close()
        if replayer is not None:
            replayer.join(5)
        if self._puller is not None:
            self._puller.close()
        if self.worker is not None:
            self.worker.wait_idle(30)
            self.worker.stop()
        for s in self._senders.values():
            s.close()
        self._write_files(force=True)
        self._save_state()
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
                    item = SourcePose(time.time(), item.pose)  # noqa: PLW2901
                if not self.ingress.local(item, self.stop_event):
                    return
        except MrgsError as exc:
            log.error("source failed: %s", exc)
        finally:
            self.ingress.done()

    def _admit(self, key: str, payload: bytes) -> None:
        """Transport thread: check the signature; queue only what verified."""
        if key.startswith(self._me + "/"):
            self.book.echo(channel_of(key), len(payload))  # our own, echoed by a wildcard
            return
        v = self.team.admit(payload)
        if v is not None:
            self.book.heard(v.robot_id, len(payload), time.time())
            self.ingress.remote(v)

    def _on_sample(self, sample: Sample) -> None:
        self._admit(sample.key, sample.payload)

    def _on_join(self, key: str) -> None:
        self.ingress.control("join", key)

    def _on_leave(self, key: str) -> None:
        self.ingress.control("leave", key)

    def _on_query(self, query: Query) -> list[tuple[str, bytes]]:
        """A teammate's keyframe / repair request, answered with our messages."""
        with self._team_lock:
            replies = self.team.receive(query.payload, time.monotonic())
        # Zenoh only takes replies on keys that match the query (``.../map/sync``).
        key = query.key_expr if "*" not in query.key_expr else f"{self._me}/map/sync"
        return [(key, r) for r in replies]

    # ------------------------------------------------------------------ handling

    def _handle(self, ev: Event) -> None:
        if ev.kind == "local" and ev.local is not None:
            self._local(ev.local)
        elif ev.kind == "remote" and ev.remote is not None:
            self._remote(ev.remote)
        elif ev.kind in ("join", "leave"):
            robot = ev.key.rsplit("/", 1)[-1]
            self.book.liveliness(robot, ev.kind == "join")
            if ev.kind == "join":
                self._joined(robot)
            if ev.kind == "join" and robot != self.cfg.robot_id and self._puller is not None:
                self._puller.want(robot)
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
        self._stamp_at = (item.stamp, time.monotonic())
        out = self.dam.offer(item.grid, item.pose, item.stamp)
        if out is not None:
            self._publish_map(out.grid, out.stamp, out.pose)

    def _publish_map(self, grid: OccupancyGrid, stamp: float, pose: Pose2 | None) -> None:
        assert self.publisher is not None
        with self._team_lock:
            msgs = self.publisher.publish(grid, stamp, pose, now=time.monotonic())
            current = self.publisher.current
            version = self.publisher.version
        for m in msgs:
            self._senders["map"].send(f"{self._me}/map", m, MAP_QOS)
        self.digests.changed(time.monotonic())
        self.book.published(self.endpoint.epoch, version, time.time())
        c = self._compression
        c.raw_bytes += grid.width * grid.height
        c.seed_bytes += len(lz4.block.compress(grid.data.tobytes(), store_size=False))
        c.sent_bytes += sum(len(m) for m in msgs)
        if self.worker is not None and current is not None:
            self.worker.submit(self.cfg.robot_id, current,
                               tree_version(self.endpoint.epoch, version))

    def _remote(self, v: Verified) -> None:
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
        with self._team_lock:
            out = self.team.apply(msg, time.monotonic())
        if msg.kind == Kind.POSE:
            self._pose_heard(msg.robot_id, msg.stamp)
        for data in out:
            kind = peek_kind(data)[0]
            if kind == Kind.REQUEST:
                self._senders["ctrl"].send(f"{self._me}/req", data, _CTRL_QOS)
            else:
                self._senders["map"].send(f"{self._me}/map", data, MAP_QOS)
        self._maybe_fuse(msg.robot_id)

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
        self.worker.submit(robot, state.map, tree_version(state.epoch, state.version))

    def _pull(self, robot: str) -> None:
        """Ask a (re)joining teammate's queryable for what we miss of its map.

        A robot whose map we hold (back from a partition, or from an earlier run) is
        asked for the changes since that version, by hash, which its publisher answers
        with a delta when it still has that version; otherwise for a keyframe.
        """
        with self._team_lock:
            state = self.team.get(robot)
            rx = self.team.receivers.get(robot)
            if state is not None and rx is not None and rx.cells is not None:
                req = Request(robot, rx.epoch or 0, RequestMode.SINCE, rx.version, rx.hash)
            else:
                req = Request(robot, 0 if state is None else state.epoch,
                              RequestMode.KEYFRAME, 0, _NO_HASH)
            payload = self.endpoint.seal(0, time.time(), req)
        replies = self.transport.get(f"{self._prefix}/{robot}/map/sync", payload,
                                     timeout=self.cfg.join_timeout)
        for r in replies:
            self._admit(r.key, r.payload)

    # ------------------------------------------------------------------ periodic

    def _tick_dam(self, now: float) -> None:
        """Let a map held back by the dam out once its interval passed (a live source's
        last map has no successor to carry it)."""
        if self.publisher is None or self._stamp_at is None:
            return
        stamp, at = self._stamp_at
        rate = self.cfg.speed if self.cfg.speed > 0 else 1.0
        out = self.dam.tick(stamp + (now - at) * rate)
        if out is not None:
            self._publish_map(out.grid, out.stamp, out.pose)

    def _tick_digest(self, now: float) -> None:
        """A digest when one can help (:mod:`mrgs.node.digests`)."""
        if self.publisher is None:
            return
        with self._team_lock:
            kind = self.digests.due(now, self.publisher.current is not None)
            if kind is None:
                return
            digest = self.publisher.digest(now, summary=kind is DigestKind.SUMMARY)
        self._send(f"{self._me}/digest", digest, _POSE_QOS)

    def _send_pose(self, now: float) -> None:
        """Our pose when the pose policy says it is due (rate, deadband, heartbeat)."""
        if self.publisher is None:
            return
        pose = self.pose_sender.due(now)
        if pose is None:
            return
        with self._team_lock:
            msg = self.publisher.pose_message(pose.pose, pose.stamp)
        self._send(f"{self._me}/pose", msg, _POSE_QOS)

    def _joined(self, robot: str) -> None:
        """A teammate back from a partition (or a restart) gets a full digest soon."""
        if robot == self.cfg.robot_id:
            return
        back = robot in self._alive_seen
        self._alive_seen.add(robot)
        with self._team_lock:
            has_map = self.publisher is not None and self.publisher.current is not None
        if back and has_map:  # a new teammate pulls our keyframe itself
            self.digests.joined(time.monotonic())

    def _pose_heard(self, robot: str, stamp: float) -> None:
        with self._team_lock:
            rx = self.team.receivers.get(robot)
            pose = None if rx is None else rx.pose
        if pose is not None:
            self.team_poses.received(robot, pose, stamp, time.time())

    def team_poses_now(self) -> tuple[dict[str, Pose2], dict[str, StampedPose]]:
        """The complete map's transforms and each robot's latest pose in its own map."""
        c = self.book.complete
        transforms = {} if c is None else {r: Pose2(t["x"], t["y"], t["theta"])
                                           for r, t in c.transforms.items()}
        poses = self.team_poses.all()
        own = self.pose_sender.latest
        if own is not None:
            poses[self.cfg.robot_id] = own
        return transforms, poses

    def _complete_poses(self) -> CompleteStatus | None:
        """The complete map's status with every placed robot's latest pose in it."""
        c = self.book.complete
        if c is None:
            return None
        transforms, poses = self.team_poses_now()
        placed = TeamPoses.in_complete(transforms, poses)
        return replace(c, poses={**c.poses, **{r: pose_dict(p.pose) for r, p in placed.items()}},
                       pose_stamps={**c.pose_stamps, **{r: p.stamp for r, p in placed.items()}})

    def _report_poses(self, now: float) -> None:
        """Rewrite ``status.json`` when a teammate's pose moved since the last write."""
        if self.team_poses.version != self._poses_written:
            self._report()

    def _send(self, key: str, data: bytes, qos: QoS) -> None:
        """Publish a small DROP message from the loop (it never blocks)."""
        try:
            self.transport.publish(key, data, qos=qos)
        except MrgsError as exc:
            log.warning("publish on %s failed: %s", key, exc)

    def _write_files(self, force: bool = False) -> None:
        if self.writer is None:
            return
        try:
            path = self.writer.write(force)
        except (OSError, MrgsError) as exc:
            log.warning("maps not written to %s: %s", self.cfg.out, exc)
            return
        if path is not None:
            self.book.set_complete_path(path)

    def _save_state(self) -> None:
        """Persist our map and every teammate's map held (the unchanged ones skipped)."""
        if self.store is None:
            return
        with self._team_lock:
            held = [rx.held() for rx in self.team.receivers.values()]
            if self.publisher is not None:
                held.append(self.publisher.held())
        try:
            for h in held:
                if h is not None:
                    self.store.save(h)
        except OSError as exc:
            log.warning("state not saved to %s: %s", self.store.folder, exc)

    # ------------------------------------------------------------------ fusion

    def _on_fusion(self, res: FusionResult) -> None:
        """Fusion thread: record the new complete map and queue it for writing."""
        c = res.complete
        own_poses: dict[str, Pose2] = {}
        poses: dict[str, dict[str, float]] = {}
        for r, t in c.transforms.items():
            with self._team_lock:
                other = self.team.get(r)
            pose = self._pose if r == self.cfg.robot_id else (
                None if other is None else other.pose)
            stream = self.team_poses.get(r)
            if r != self.cfg.robot_id and stream is not None:
                pose = stream.pose
            if pose is not None:
                own_poses[r] = pose
                poses[r] = pose_dict(t @ pose)
        tags = {r: untree_version(v) for r, v in res.included.items()}
        prev = self.book.complete
        status = CompleteStatus(
            reference=c.reference, placed=sorted(c.transforms), unplaced=list(c.unplaced),
            transforms={r: pose_dict(t) for r, t in c.transforms.items()}, poses=poses,
            width=c.grid.width, height=c.grid.height, resolution=c.grid.resolution,
            origin=list(c.grid.origin), included={r: v for r, (_, v) in tags.items()},
            included_epochs={r: e for r, (e, _) in tags.items()},
            version=(prev.version + 1) if prev else 1, path=prev.path if prev else "",
        )
        self.book.fused(res, status)
        if self.writer is not None:
            self.writer.offer(res)
        for listener in self.listeners:
            try:
                listener(res, own_poses)
            except Exception:
                log.exception("a fusion listener failed")

    # ------------------------------------------------------------------ status

    def status(self) -> RobotStatus:
        """A snapshot of everything this robot reports (reading it changes nothing)."""
        snap = self.transport.stats.snapshot()
        book = self.book
        with self._team_lock:
            maps = self.team.maps()
            version = None if self.publisher is None else self.publisher.version
            rejected = self.team.rejected.as_dict()
        held = {r: s.version for r, s in maps.items()}
        if version is not None:
            held[self.cfg.robot_id] = version
        return RobotStatus(
            robot=self.cfg.robot_id, team=self.cfg.team, mode=self.cfg.mode,
            epoch=self.endpoint.epoch, time=time.time(), started=self._started,
            source_done=self._source_done, map_version=version,
            pose=None if self._pose is None else pose_dict(self._pose),
            bytes_sent=snap.bytes_sent, bytes_received=book.received(snap),
            messages_sent=snap.messages_sent, messages_received=snap.messages_received,
            received_by_channel=book.received_by_channel(snap),
            rejected=rejected, peers=book.peers(maps),
            compression=replace(self._compression),
            fusion=book.fusion_log(),
            fusions_total=0 if self.worker is None else self.worker.fusions_total,
            complete=self._complete_poses(),
            versions_held=held,
            published=book.published_tags(), included_at=book.included_at(),
            history=book.history(), dropped=self.ingress.dropped.as_dict(),
            bytes_sent_by_channel=self.meter.by_channel(snap.bytes_sent),
            overhead_bytes=self.meter.overhead, pose_latency=self.team_poses.latencies(),
        )

    def _report(self, final: bool = False) -> None:
        self._poses_written = self.team_poses.version
        self.book.sample(time.time(), self.transport.stats.snapshot())
        st = self.status()
        if self.cfg.out is not None:
            try:
                self.cfg.out.mkdir(parents=True, exist_ok=True)
                st.write(self.cfg.out / "status.json")
            except OSError as exc:
                log.warning("status not written to %s: %s", self.cfg.out, exc)

    def _status_message(self) -> bytes:
        """The signed status an observer's query gets (the full history stays on disk)."""
        st = self.status()
        lean = replace(st, history=[], published={}, included_at={}, pose_latency=[],
                       fusion=st.fusion[-10:])
        with self._team_lock:
            return self.endpoint.seal(st.map_version or 0, st.time, StatusBody(lean.to_wire()))
