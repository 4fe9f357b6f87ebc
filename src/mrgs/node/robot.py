"""One robot: source → map dam → data interface → transport, and the fusion pipeline.

The node is composed per mode (seed §4.1.1, Fig. 4.3):

* ``mapper``: source, dam and publisher; answers teammates' repair requests.
* ``central``: no map of its own; receives every teammate's map and fuses.
* ``distributed``: everything.

Parts, each in its own module: :class:`~mrgs.node.ingress.Ingress` (the loop's
bounded, trust-separated inputs), :class:`~mrgs.node.stream.MapStream` (the data
interface: dam, publisher, teammates' maps, with :class:`~mrgs.node.sender.Sender` lanes
publishing off the loop and :class:`~mrgs.node.pull.Puller` catch-up queries),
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
``mrgs/<team>/alive/<robot>`` tells who is in the team. Every byte sent is metered by
channel (:mod:`mrgs.node.traffic`).
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, replace

from mrgs.complete.tree import MergeTree
from mrgs.dam import MapDam
from mrgs.errors import MrgsError
from mrgs.geometry import Pose2
from mrgs.node.book import StatusBook, untree_version
from mrgs.node.config import MODES, NodeConfig
from mrgs.node.fusion_worker import FusionResult, FusionWorker
from mrgs.node.ingress import Event, Ingress
from mrgs.node.outputs import MapWriter
from mrgs.node.poses import StampedPose, TeamPoses
from mrgs.node.sources import SourceItem, SourcePose, replay
from mrgs.node.status_service import StatusService, status_key
from mrgs.node.store import StateStore
from mrgs.node.stream import MapStream
from mrgs.node.traffic import MeteredTransport, TrafficMeter
from mrgs.node.trails import render_footprints
from mrgs.status import CompleteStatus, RobotStatus, pose_dict
from mrgs.transport import Handle, Sample, Transport
from mrgs.wire import Endpoint, MapPublisher, TeamMaps, new_epoch
from mrgs.wire.message import StatusBody

__all__ = ["MODES", "NodeConfig", "Periodic", "RobotNode"]

log = logging.getLogger(__name__)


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
        self.ingress = Ingress(per_sender=cfg.per_sender, local_max=cfg.local_queue)
        self.book = StatusBook(cfg.robot_id)
        self.store = None if cfg.state_dir is None else StateStore(cfg.state_dir)
        self.writer = None if cfg.out is None else MapWriter(cfg.out, cfg.write_interval)
        self.stop_event = threading.Event()
        self.stop_grace = 30.0   # seconds run() waits for the fusion in progress at the end
        self._source_done = self.source is None
        #: The error that ended a recorded source (a corrupt bag or log); the node then stops,
        #: keeping its state, and ``mrgs robot`` reports it and exits 1.
        self.source_error: MrgsError | None = None
        self._started = time.time()
        self._handles: list[Handle] = []
        self.worker = self._fusion_worker() if cfg.fuses else None
        self._poses_written = -1
        self.stream = MapStream(cfg, self.endpoint, self.transport, self.ingress, self.book,
                                None if self.worker is None else self.worker.submit)
        #: Called on the fusion thread with each new result and every placed robot's
        #: pose in the complete map (for example to publish them to ROS 2).
        self.listeners: list[Callable[[FusionResult, dict[str, Pose2]], None]] = []
        st = self.stream
        #: The node loop's periodic tasks, run after every input (or 50 ms idle).
        self.periodic: list[Periodic] = [
            Periodic("dam", 0.1, st.tick_dam),
            Periodic("digest", 0.1, st.tick_digest),
            Periodic("repair", 0.5, st.tick_repair),
            Periodic("pose", 0.05, st.send_pose),
            Periodic("files", cfg.write_interval, lambda now: self._write_files()),
            Periodic("state", cfg.write_interval, lambda now: self._save_state()),
            Periodic("status", cfg.status_interval, lambda now: self._report()),
            # status.json carries the teammates' poses at the pose rate
            Periodic("poses", 1.0 / max(cfg.poses.rate, 0.2), self._report_poses),
        ]
        if self.store is not None and cfg.resume:
            resumed = st.resume(self.store)
            if resumed:
                log.info("resumed %s from %s", resumed, self.store.folder)

    @property
    def publisher(self) -> MapPublisher | None:
        """This robot's map publisher (``None`` for a central robot)."""
        return self.stream.publisher

    @property
    def team(self) -> TeamMaps:
        """The teammates' maps."""
        return self.stream.team

    @property
    def dam(self) -> MapDam:
        """The map dam."""
        return self.stream.dam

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

    # ------------------------------------------------------------------ lifecycle

    def run(self, duration: float | None = None) -> None:
        """Run until :attr:`stop_event` is set (or ``duration`` seconds pass)."""
        self._declare()
        self.stream.start()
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
        t, p = self.transport, self.stream.prefix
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
            self._handles.append(t.declare_queryable(f"{self.stream.me}/map/**",
                                                     self.stream.on_query))

    def _shutdown(self, replayer: threading.Thread | None) -> None:
        self.stop_event.set()
        self.ingress.close()
        if replayer is not None:
            replayer.join(5)
        if not self._source_done:
            self.stream.flush()   # a stop: what the dam holds back still goes out
        if self.worker is not None:
            idle = self.worker.wait_idle(self.stop_grace)
            self.worker.stop(self.stop_grace if idle else 0.0)   # a daemon thread
        self.stream.stop()
        self._write_files(force=True)
        self._save_state()
        self._report(final=True)
        for h in reversed(self._handles):
            try:
                h.close()
            except Exception:
                log.debug("closing a declaration failed", exc_info=True)

    def stop(self, grace: float | None = None) -> None:
        """Ask :meth:`run` to return, waiting at most ``grace`` s for a fusion in progress."""
        if grace is not None:
            self.stop_grace = grace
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
            self.source_error = exc
            self.stop_event.set()
        finally:
            self.ingress.done()

    def _on_sample(self, sample: Sample) -> None:
        self.stream.admit(sample.key, sample.payload)

    def _on_join(self, key: str) -> None:
        self.ingress.control("join", key)

    def _on_leave(self, key: str) -> None:
        self.ingress.control("leave", key)

    # ------------------------------------------------------------------ handling

    def _handle(self, ev: Event) -> None:
        if ev.kind == "local" and ev.local is not None:
            self.stream.local(ev.local)
        elif ev.kind == "remote" and ev.remote is not None:
            self.stream.remote(ev.remote)
        elif ev.kind in ("join", "leave"):
            robot = ev.key.rsplit("/", 1)[-1]
            self.book.liveliness(robot, ev.kind == "join")
            if ev.kind == "join":
                self.stream.want(robot)
        elif ev.kind == "done":
            self.stream.flush()
            self._source_done = True

    # ------------------------------------------------------------------ outputs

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
        if self.store is None:
            return
        try:
            self.stream.save(self.store)
        except OSError as exc:
            log.warning("state not saved to %s: %s", self.store.folder, exc)

    # ------------------------------------------------------------------ fusion

    def _on_fusion(self, res: FusionResult) -> None:
        """Fusion thread: record the new complete map and queue it for writing.

        The map written and handed to listeners has the robots' footprints cleared
        (:func:`~mrgs.node.trails.render_footprints`); the tree's maps stay as they are.
        """
        try:
            res, fp = render_footprints(res, self.stream.trails)
        except MrgsError as exc:   # never lose the map: write it unfiltered
            log.warning("footprint filter skipped: %s", exc)
            fp = None
        c = res.complete
        own_poses: dict[str, Pose2] = {}
        poses: dict[str, dict[str, float]] = {}
        for r, t in c.transforms.items():
            with self.stream.lock:
                other = self.team.get(r)
            pose = self.stream.pose if r == self.cfg.robot_id else (
                None if other is None else other.pose)
            heard = self.stream.team_poses.get(r)
            if r != self.cfg.robot_id and heard is not None:
                pose = heard.pose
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
            footprint_radius=self.stream.trails.radius,
            footprint_cleared={} if fp is None else fp.cleared,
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
        with self.stream.lock:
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
            pose=None if self.stream.pose is None else pose_dict(self.stream.pose),
            bytes_sent=snap.bytes_sent, bytes_received=book.received(snap),
            messages_sent=snap.messages_sent, messages_received=snap.messages_received,
            received_by_channel=book.received_by_channel(snap),
            rejected=rejected, peers=book.peers(maps),
            compression=replace(self.stream.compression),
            fusion=book.fusion_log(),
            fusions_total=0 if self.worker is None else self.worker.fusions_total,
            trackings_total=0 if self.worker is None else self.worker.trackings_total,
            complete=self._complete_poses(),
            versions_held=held,
            published=book.published_tags(), included_at=book.included_at(),
            history=book.history(), dropped=self.ingress.dropped.as_dict(),
            bytes_sent_by_channel=self.meter.by_channel(snap.bytes_sent),
            overhead_bytes=self.meter.overhead,
            pose_latency=self.stream.team_poses.latencies(),
        )

    def team_poses_now(self) -> tuple[dict[str, Pose2], dict[str, StampedPose]]:
        """The complete map's transforms and each robot's latest pose in its own map."""
        c = self.book.complete
        transforms = {} if c is None else {r: Pose2(t["x"], t["y"], t["theta"])
                                           for r, t in c.transforms.items()}
        poses = self.stream.team_poses.all()
        own = self.stream.pose_sender.latest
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
        if self.stream.team_poses.version != self._poses_written:
            self._report()

    def _report(self, final: bool = False) -> None:
        self._poses_written = self.stream.team_poses.version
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
        with self.stream.lock:
            return self.endpoint.seal(st.map_version or 0, st.time, StatusBody(lean.to_wire()))
