"""One robot: source → map dam → data interface → transport, and the fusion pipeline.

The node is composed per mode (seed §4.1.1, Fig. 4.3):

* ``mapper``: source, dam and publisher; answers teammates' repair requests.
* ``central``: no map of its own; receives every teammate's map and fuses.
* ``distributed``: everything.

Parts, each in its own module: :class:`~mrgs.node.ingress.Ingress` (the loop's
bounded, trust-separated inputs), :class:`~mrgs.node.stream.MapStream` (the data
interface: :class:`~mrgs.node.own_map.OwnMap` going out through the
:class:`~mrgs.node.outbox.Outbox`, teammates' maps coming in, with
:class:`~mrgs.node.pull.Puller` catch-up queries),
:class:`~mrgs.node.book.StatusBook` (what the status reports),
:class:`~mrgs.node.report.StatusReporter` (the status, ``status.json`` and the sealed
status), :class:`~mrgs.node.outputs.NodeFiles` (maps and the state a restart reads back),
:class:`~mrgs.node.fusion_worker.FusionWorker` (the merge tree on its own thread) and
:class:`~mrgs.node.fused.FusionOutlet` (where its results go). :class:`RobotNode`
wires them and runs the node loop.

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

import contextlib
import logging
import threading
import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass

from mrgs.dam import MapDam
from mrgs.errors import MrgsError
from mrgs.geometry import Pose2
from mrgs.node.alignments import AlignmentExchange
from mrgs.node.book import StatusBook
from mrgs.node.config import MODES, NodeConfig
from mrgs.node.fused import FusionListener, FusionOutlet
from mrgs.node.fusion_worker import FusionResult, FusionWorker
from mrgs.node.ingress import Event, Ingress
from mrgs.node.outputs import NodeFiles
from mrgs.node.poses import StampedPose
from mrgs.node.report import StatusReporter
from mrgs.node.sources import SourceItem, SourcePose, replay
from mrgs.node.status_service import StatusService, status_key
from mrgs.node.stream import MapStream
from mrgs.node.traffic import MeteredTransport, TrafficMeter
from mrgs.status import RobotStatus
from mrgs.transport import Handle, Sample, Transport
from mrgs.wire import Endpoint, MapPublisher, TeamMaps, new_epoch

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
        self.transport = MeteredTransport(transport, self.meter)
        self.source = source if cfg.mode != "central" else None
        self.endpoint = Endpoint(cfg.robot_id, cfg.key, new_epoch(cfg.state_dir, clock))
        self.ingress = Ingress(per_sender=cfg.per_sender, local_max=cfg.local_queue)
        self.book = StatusBook(cfg.robot_id)
        self.files = NodeFiles(cfg.out, cfg.write_interval, cfg.state_dir, self.book)
        self.store, self.writer = self.files.store, self.files.writer
        self.stop_event = threading.Event()
        self.stop_grace = 30.0   # seconds run() waits for the fusion in progress at the end
        self._source_done = self.source is None
        #: The error that ended a recorded source (a corrupt bag or log); the node then stops,
        #: keeping its state, and ``mrgs robot`` reports it and exits 1.
        self.source_error: MrgsError | None = None
        self._handles: list[Handle] = []
        self.worker: FusionWorker | None = None
        #: Global searches shared with the team (:mod:`mrgs.node.alignments`), if fusing.
        self.alignments: AlignmentExchange | None = None
        if cfg.fuses:
            self.worker, self.alignments = fusion_worker(cfg, self._on_fusion)
        self.stream = MapStream(cfg, self.endpoint, self.transport, self.ingress, self.book,
                                None if self.worker is None else self.worker.submit)
        if self.alignments is not None:   # global searches shared with the team
            self.alignments.connect(self.stream.send_alignment, self.team.rejected.count)
            self.stream.on_alignment = self.alignments.received
        self.outlet = FusionOutlet(cfg.robot_id, self.stream, self.book, self.writer)
        self.reporter = StatusReporter(cfg, self.endpoint, self.transport, self.stream,
                                       self.book, self.ingress, self.worker,
                                       lambda: self._source_done)
        self.periodic = self._periodic()
        if self.store is not None and cfg.resume:
            resumed = self.stream.resume(self.store)
            if resumed:
                log.info("resumed %s from %s", resumed, self.store.folder)

    def _periodic(self) -> list[Periodic]:
        """The node loop's periodic tasks, run after every input (or 50 ms idle)."""
        cfg, st, own, rep = self.cfg, self.stream, self.stream.own, self.reporter
        return [
            Periodic("dam", 0.1, own.tick_dam),
            Periodic("digest", 0.1, own.tick_digest),
            Periodic("repair", 0.5, st.tick_repair),
            Periodic("pose", 0.05, own.send_pose),
            Periodic("files", cfg.write_interval, lambda now: self.files.write_maps()),
            Periodic("state", cfg.write_interval, lambda now: self.files.save_state(st)),
            Periodic("status", cfg.status_interval, lambda now: rep.report()),
            # status.json carries the teammates' poses at the pose rate
            Periodic("poses", 1.0 / max(cfg.poses.rate, 0.2), rep.report_poses),
        ]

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

    @property
    def listeners(self) -> list[FusionListener]:
        """Called on the fusion thread with each new result and every placed robot's
        pose in the complete map (for example to publish them to ROS 2)."""
        return self.outlet.listeners

    def _on_fusion(self, res: FusionResult) -> None:
        self.outlet(res)   # the outlet is built after the worker that calls it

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
            StatusService(t, status_key(p, self.cfg.robot_id),
                          self.reporter.status_message).start(),
        ]
        if self.publisher is not None:
            self._handles.append(t.subscribe(f"{p}/*/req", self._on_sample))
        if self.fuses:
            self._handles += [t.subscribe(f"{p}/*/{c}", self._on_sample)
                              for c in ("map", "pose", "digest", "align")]
        if self.publisher is not None:
            self._handles.append(t.declare_queryable(f"{self.stream.me}/map/**",
                                                     self.stream.on_query))

    def _shutdown(self, replayer: threading.Thread | None) -> None:
        steps = _Steps()
        self.stop_event.set()
        self.ingress.close()
        if replayer is not None:
            with steps("replay"):
                replayer.join(5)
        if not self._source_done:
            with steps("flush"):
                self.stream.own.flush()   # a stop: what the dam holds back still goes out
        if self.worker is not None:
            with steps("fusion"):
                idle = self.worker.wait_idle(self.stop_grace)
                self.worker.stop(self.stop_grace if idle else 0.0)   # a daemon thread
        with steps("stream"):
            self.stream.stop()
        with steps("files"):
            self.files.write_maps(force=True)
            self.files.save_state(self.stream)
        with steps("status"):
            self.reporter.report()
        with steps("undeclare"):
            for h in reversed(self._handles):
                try:
                    h.close()
                except Exception:
                    log.debug("closing a declaration failed", exc_info=True)
        steps.log_if_slow(SLOW_STOP)

    def stop(self, grace: float | None = None) -> None:
        """Ask :meth:`run` to return, waiting at most ``grace`` s for a fusion in progress."""
        if grace is not None:
            self.stop_grace = grace
        self.stop_event.set()

    # ------------------------------------------------------------------ inputs

    def _replay(self) -> None:
        assert self.source is not None
        try:
            for item in replay(self.source, self.cfg.speed, self.stop_event,
                               max_gap=self.cfg.skip_empty):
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

    def _handle(self, ev: Event) -> None:
        if ev.kind == "local" and ev.local is not None:
            self.stream.own.local(ev.local)
        elif ev.kind == "remote" and ev.remote is not None:
            self.stream.remote(ev.remote)
        elif ev.kind in ("join", "leave"):
            robot = ev.key.rsplit("/", 1)[-1]
            self.book.liveliness(robot, ev.kind == "join")
            if ev.kind == "join":
                self.stream.want(robot)
            elif self.alignments is not None:
                self.alignments.left(robot)
        elif ev.kind == "done":
            self.stream.own.flush()
            self._source_done = True

    # ------------------------------------------------------------------ status

    def status(self) -> RobotStatus:
        """A snapshot of everything this robot reports (reading it changes nothing)."""
        return self.reporter.status()

    def team_poses_now(self) -> tuple[dict[str, Pose2], dict[str, StampedPose]]:
        """The complete map's transforms and each robot's latest pose in its own map."""
        return self.reporter.team_poses_now()

    def _report(self) -> None:
        """Take a status sample and write ``status.json`` now."""
        self.reporter.report()


#: Seconds of shutdown past which the robot's log says where the time went.
SLOW_STOP = 1.5


class _Steps:
    """How long each step of a shutdown took (``with steps("name"): ...``)."""

    def __init__(self) -> None:
        self.t0 = time.monotonic()
        self.took: dict[str, float] = {}

    @contextlib.contextmanager
    def __call__(self, name: str) -> Iterator[None]:
        t = time.monotonic()
        try:
            yield
        finally:
            self.took[name] = time.monotonic() - t

    def log_if_slow(self, limit: float) -> None:
        total = time.monotonic() - self.t0
        if total > limit:
            log.warning("the node took %.1f s to stop (%s)", total, ", ".join(
                f"{k} {v:.1f} s" for k, v in self.took.items() if v >= 0.05))


def fusion_worker(cfg: NodeConfig, on_result: Callable[[FusionResult], None]
                  ) -> tuple[FusionWorker, AlignmentExchange]:
    """The merge tree of a fusing robot on its own thread (``cfg``: method, reference,
    growth tracking, the acceptance a kept alignment needs, sharing), and the exchange
    of its global searches with the team (:mod:`mrgs.node.sharing`)."""
    from mrgs.node.sharing import merge_tree

    ref = cfg.reference if cfg.reference else (
        cfg.robot_id if cfg.mode == "distributed" else None)
    tree, exchange = merge_tree(cfg)
    return FusionWorker(tree, ref, on_result, rounds=exchange), exchange
