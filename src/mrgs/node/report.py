"""What a robot reports: its status snapshot, ``status.json`` and the sealed status.

:class:`StatusReporter` reads the node's parts (the data interface, the status book,
the traffic meter, the fusion worker, the ingress) into one
:class:`~mrgs.status.RobotStatus`. Reading the status changes nothing: the history
sample is taken only when ``status.json`` is written (:meth:`StatusReporter.report`).
Observers pull the status (:mod:`mrgs.node.status_service`): they get a lean, signed
copy without the history.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import replace

from mrgs.geometry import Pose2
from mrgs.node.book import StatusBook
from mrgs.node.config import NodeConfig
from mrgs.node.fusion_worker import FusionWorker
from mrgs.node.ingress import Ingress
from mrgs.node.poses import StampedPose, TeamPoses
from mrgs.node.stream import MapStream
from mrgs.node.traffic import MeteredTransport
from mrgs.status import CompleteStatus, RobotStatus, pose_dict
from mrgs.wire import Endpoint
from mrgs.wire.message import StatusBody

__all__ = ["StatusReporter"]

log = logging.getLogger(__name__)


class StatusReporter:
    """Builds and writes the robot's status (see the module docstring).

    Args:
        cfg: The node's configuration (``status.json`` goes to ``cfg.out``).
        endpoint: This robot's wire endpoint (its epoch; it seals the status).
        transport: The node's metered transport.
        stream: The data interface.
        book: The status book.
        ingress: The node loop's inputs (their drop counts).
        worker: The fusion worker (``None``: this robot does not fuse).
        source_done: Whether the robot's source has ended.
    """

    def __init__(self, cfg: NodeConfig, endpoint: Endpoint, transport: MeteredTransport,
                 stream: MapStream, book: StatusBook, ingress: Ingress,
                 worker: FusionWorker | None, source_done: Callable[[], bool]) -> None:
        self.cfg = cfg
        self.endpoint = endpoint
        self.transport = transport
        self.stream = stream
        self.book = book
        self.ingress = ingress
        self.worker = worker
        self.source_done = source_done
        self.started = time.time()
        self._poses_written = -1

    def status(self) -> RobotStatus:
        """A snapshot of everything this robot reports (reading it changes nothing)."""
        snap = self.transport.stats.snapshot()
        book, stream = self.book, self.stream
        with stream.lock:
            maps = stream.team.maps()
            version = None if stream.publisher is None else stream.publisher.version
            rejected = stream.team.rejected.as_dict()
        held = {r: s.version for r, s in maps.items()}
        if version is not None:
            held[self.cfg.robot_id] = version
        return RobotStatus(
            robot=self.cfg.robot_id, team=self.cfg.team, mode=self.cfg.mode,
            epoch=self.endpoint.epoch, time=time.time(), started=self.started,
            source_done=self.source_done(), map_version=version,
            map_held_back=stream.own.dam.holding,
            pose=None if stream.pose is None else pose_dict(stream.pose),
            bytes_sent=snap.bytes_sent, bytes_received=book.received(snap),
            messages_sent=snap.messages_sent, messages_received=snap.messages_received,
            received_by_channel=book.received_by_channel(snap),
            rejected=rejected, peers=book.peers(maps),
            compression=replace(stream.own.compression),
            fusion=book.fusion_log(),
            fusions_total=0 if self.worker is None else self.worker.fusions_total,
            trackings_total=0 if self.worker is None else self.worker.trackings_total,
            complete=self._complete_poses(),
            versions_held=held,
            published=book.published_tags(), included_at=book.included_at(),
            history=book.history(), dropped=self.ingress.dropped.as_dict(),
            bytes_sent_by_channel=self.transport.meter.by_channel(snap.bytes_sent),
            overhead_bytes=self.transport.meter.overhead,
            pose_latency=stream.team_poses.latencies(),
            alignments={} if self.worker is None else self.worker.alignment_counts(),
        )

    def team_poses_now(self) -> tuple[dict[str, Pose2], dict[str, StampedPose]]:
        """The complete map's transforms and each robot's latest pose in its own map."""
        c = self.book.complete
        transforms = {} if c is None else {r: Pose2(t["x"], t["y"], t["theta"])
                                           for r, t in c.transforms.items()}
        poses = self.stream.team_poses.all()
        own = self.stream.own.pose_sender.latest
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

    def report_poses(self, now: float) -> None:
        """Rewrite ``status.json`` when a teammate's pose moved since the last write."""
        if self.stream.team_poses.version != self._poses_written:
            self.report()

    def report(self) -> None:
        """Take a history sample and write ``status.json`` (when there is an ``--out`` and
        ``status_file``)."""
        self._poses_written = self.stream.team_poses.version
        self.book.sample(time.time(), self.transport.stats.snapshot())
        if self.cfg.out is None or not self.cfg.status_file:
            return
        st = self.status()
        try:
            self.cfg.out.mkdir(parents=True, exist_ok=True)
            st.write(self.cfg.out / "status.json")
        except OSError as exc:
            log.warning("status not written to %s: %s", self.cfg.out, exc)

    def status_message(self) -> bytes:
        """The signed status an observer's query gets (the full history stays on disk)."""
        st = self.status()
        lean = replace(st, history=[], published={}, included_at={}, pose_latency=[],
                       fusion=st.fusion[-10:])
        with self.stream.lock:
            return self.endpoint.seal(st.map_version or 0, st.time, StatusBody(lean.to_wire()))
