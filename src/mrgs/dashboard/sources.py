"""Where the dashboard's data comes from: status folders, or the team's transport.

Both sources only *read*: a :class:`TransportSource` is a silent observer that
subscribes and never publishes, declares no token and answers no query, so it
changes nothing in the mission. By default it does not even send the repair
requests a robot would send after a lost delta, so a dashboard started mid-mission
shows a robot's local map from that robot's next keyframe on. With ``catch_up`` it
asks each robot once (then at most every ``catch_up_interval`` seconds while it
holds no map) for a keyframe through the robot's queryable, as a late-joining
teammate would: a query answered to the observer alone, which changes no robot's
map but is traffic.
"""

from __future__ import annotations

import logging
import threading
import time
from abc import ABC, abstractmethod
from collections.abc import Callable, Iterable
from dataclasses import dataclass, fields, is_dataclass
from pathlib import Path
from types import NoneType, TracebackType, UnionType
from typing import Any, Self, get_args, get_origin, get_type_hints

from mrgs.dashboard.state import DashboardState
from mrgs.errors import DataError, MrgsError, WireError
from mrgs.grid import OccupancyGrid
from mrgs.io.mapfile import load_map
from mrgs.status import RobotStatus
from mrgs.transport.base import Handle, Sample, Transport
from mrgs.transport.inbox import Inbox, Overflow
from mrgs.transport.keys import ALIVE, TeamKeys, parse_key

__all__ = [
    "STATUS_FILE",
    "StatusFolderSource",
    "TransportSource",
    "signed_status_decoder",
    "status_key",
]

log = logging.getLogger(__name__)

#: Unverified names whose liveliness a transport source remembers (oldest dropped).
MAX_PENDING_ALIVE = 256

#: The file a robot writes into its output folder.
STATUS_FILE = "status.json"
#: Sub-folder of a robot's output folder whose ``<robot>.yaml`` maps are shown as local maps.
MAPS_DIR = "maps"


def status_key(team: TeamKeys, robot: str = "*") -> str:
    """``mrgs/<team>/<robot>/status`` (``*``: every robot's)."""
    return f"{team.prefix}/{robot}/status"


def signed_status_decoder(key: bytes, observer_id: str = "mrgs-dashboard"
                          ) -> Callable[[bytes], RobotStatus]:
    """Payload -> status for statuses the robots seal with the team key.

    The payload must be a :class:`mrgs.wire.StatusBody` message signed with ``key`` whose
    robot id is the status's robot.

    Raises (from the returned callable):
        WireError: Bad signature or a message that is not a status (``reason`` says).
        DataError: The body is not a status document.
    """
    from mrgs.wire import Endpoint
    from mrgs.wire.team import read_status

    endpoint = Endpoint(observer_id, key)

    def decode(payload: bytes) -> RobotStatus:
        return read_status(endpoint.open(payload))

    return decode


def _check_types(value: Any, where: str, hint: Any = None) -> None:
    """Check a parsed status against its dataclass annotations, recursively.

    Raises:
        DataError: A field holds the wrong JSON type (it names the field).
    """
    hint = type(value) if hint is None else hint
    origin, args = get_origin(hint), get_args(hint)
    if origin is UnionType:
        if not any(_fits(value, a) for a in args):
            raise DataError(f"{where}: expected {hint}, got {type(value).__name__}")
        hint = next(a for a in args if _fits(value, a))
        origin, args = get_origin(hint), get_args(hint)
    if not _fits(value, hint):
        raise DataError(f"{where}: expected {hint}, got {type(value).__name__}")
    if origin is dict:
        for k, v in value.items():
            _check_types(k, f"{where}.{k}", args[0])
            _check_types(v, f"{where}.{k}", args[1])
    elif origin is list:
        for i, v in enumerate(value):
            _check_types(v, f"{where}[{i}]", args[0])
    elif is_dataclass(value):
        hints = get_type_hints(type(value))
        for f in fields(value):
            _check_types(getattr(value, f.name), f"{where}: {f.name}", hints[f.name])


def _fits(value: Any, hint: Any) -> bool:
    """Whether ``value`` has the outer type of ``hint`` (ints count as floats)."""
    base = get_origin(hint) or hint
    if base is Any:
        return True
    if base is NoneType:
        return value is None
    if base is float:
        return isinstance(value, int | float) and not isinstance(value, bool)
    if base is int:
        return isinstance(value, int) and not isinstance(value, bool)
    if base is UnionType:
        return any(_fits(value, a) for a in get_args(hint))
    return isinstance(value, base)


@dataclass
class _Seen:
    stamp: tuple[int, int] | None = None
    changed_at: float | None = None


def _stamp(path: Path) -> tuple[int, int] | None:
    try:
        st = path.stat()
    except OSError:
        return None
    return (st.st_mtime_ns, st.st_size)


class _Service(ABC):
    """Something started and stopped, usable as a context manager."""

    @abstractmethod
    def start(self) -> Self:
        """Start."""

    @abstractmethod
    def stop(self) -> None:
        """Stop; idempotent."""

    def __enter__(self) -> Self:
        return self.start()

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.stop()


class _Poller(_Service):
    """A background thread calling ``poll()`` every ``interval`` seconds."""

    def __init__(self, interval: float) -> None:
        self.interval = interval
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def poll(self) -> int:  # pragma: no cover - overridden
        raise NotImplementedError

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                self.poll()
            except MrgsError as exc:
                log.warning("dashboard source: %s", exc)
            self._stop.wait(self.interval)

    def start(self) -> Self:
        """Start polling in a daemon thread."""
        if self._thread is None:
            self._thread = threading.Thread(target=self._run, name="mrgs-dashboard-poll",
                                            daemon=True)
            self._thread.start()
        return self

    def stop(self) -> None:
        """Stop polling; idempotent."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(5.0)
            self._thread = None


class StatusFolderSource(_Poller):
    """Polls ``status.json`` files (and the maps beside them) into a state.

    Each path is a ``status.json`` file, a robot's output folder holding one, or a
    mission folder whose sub-folders hold one each (re-scanned at every poll, so robots
    that start later appear). Beside each status file, the complete map named by
    ``status.complete.path`` and every ``maps/<robot>.yaml`` (a local map) are loaded
    when they change. A robot whose status file this source has not seen change for
    ``lost_after`` seconds (by its own clock, so robots' clock skew does not matter) is
    shown as lost.

    Args:
        paths: Files or folders to watch.
        state: Where to put what is read.
        interval: Seconds between polls of :meth:`start`'s thread.
        lost_after: Staleness (seconds) after which a robot counts as lost.
        clock: Wall clock.
    """

    def __init__(self, paths: Iterable[str | Path], state: DashboardState,
                 interval: float = 0.5, lost_after: float = 5.0,
                 clock: Callable[[], float] = time.time) -> None:
        super().__init__(interval)
        self.paths = [Path(p) for p in paths]
        self.state = state
        self.lost_after = lost_after
        self.clock = clock
        self.errors: dict[Path, str] = {}
        self._seen: dict[Path, _Seen] = {}
        self._robot_of: dict[Path, str] = {}

    def status_files(self) -> list[Path]:
        """The status files the paths name now."""
        out: list[Path] = []
        for p in self.paths:
            if p.is_file():
                out.append(p)
            elif (p / STATUS_FILE).is_file():
                out.append(p / STATUS_FILE)
            elif p.is_dir():
                out.extend(sorted(p.glob(f"*/{STATUS_FILE}")))
        return out

    def _changed(self, path: Path) -> bool:
        seen = self._seen.setdefault(path, _Seen())
        stamp = _stamp(path)
        if stamp is None or stamp == seen.stamp:
            return False
        seen.stamp = stamp
        seen.changed_at = self.clock()
        return True

    def poll(self) -> int:
        """Read what changed since the last poll; returns the number of files read."""
        now = self.clock()
        n = 0
        for path in self.status_files():
            fresh = self._changed(path)
            if fresh:
                try:
                    st = RobotStatus.read(path)
                    _check_types(st, str(path))
                except DataError as exc:
                    self.errors[path] = str(exc)
                    self._seen[path].stamp = None
                    continue
                self.errors.pop(path, None)
                if not st.robot:
                    self.errors[path] = f"{path}: status has no robot id"
                    continue
                self._robot_of[path] = st.robot
                self.state.update_status(st, received=now)
                n += 1
            robot = self._robot_of.get(path)
            st_now = None if robot is None else self.state.status(robot)
            if st_now is None:
                continue
            age = now - (self._seen[path].changed_at or now)
            self.state.set_alive(st_now.robot, age <= self.lost_after, now)
            n += self._load_maps(path.parent, st_now)
        return n

    def _load_maps(self, folder: Path, st: RobotStatus) -> int:
        n = 0
        c = st.complete
        if c is not None and c.path:
            p = Path(c.path)
            # the robot writes it beside its status, relative to *its* working folder
            p = p if p.is_absolute() else folder / p.name
            grid = self._load(p)
            if grid is not None:
                self.state.update_complete_map(st.robot, grid, c.version)
                n += 1
        maps = folder / MAPS_DIR
        if maps.is_dir():
            for p in sorted(maps.glob("*.yaml")):
                robot = p.stem
                version = st.map_version if robot == st.robot else st.versions_held.get(robot)
                grid = self._load(p)
                if grid is not None:
                    self.state.update_local_map(robot, grid, int(version or 0))
                    n += 1
        return n

    def _load(self, path: Path) -> OccupancyGrid | None:
        """The map at ``path`` if it changed since the last poll."""
        if not self._changed(path):
            return None
        try:
            grid = load_map(path)
        except DataError as exc:
            self.errors[path] = str(exc)
            self._seen[path].stamp = None
            return None
        self.errors.pop(path, None)
        return grid


class TransportSource(_Service):
    """A silent observer of a team on a :class:`~mrgs.transport.base.Transport`.

    Asks every robot for its status (a query on ``mrgs/<team>/*/status`` every
    ``pull_interval`` seconds: robots answer queries instead of pushing their status;
    a status someone still publishes there is shown too), subscribes to the team's
    liveliness tokens (``mrgs/<team>/alive/*``) and, given the team key, to every
    robot's map stream (``mrgs/<team>/*/map``), whose keyframes and deltas are
    verified and rebuilt by :class:`mrgs.wire.TeamMaps` into local maps. Transport
    callbacks only queue the payloads; a worker thread decodes them.

    Args:
        transport: An open transport (the caller closes it).
        team: Team name.
        key: The team key (HMAC); without it, maps are not rebuilt.
        state: Where to put what is heard.
        status_decoder: Payload -> status; default: :func:`signed_status_decoder` with
            ``key`` (as the robot node seals its status), or plain JSON without a key.
        observer_id: Robot id the observer's wire endpoint uses to verify messages
            (and to sign catch-up requests).
        catch_up: Ask robots whose map is not held for a keyframe (see the module).
        catch_up_interval: Seconds between two catch-up requests to one robot.
        pull_interval: Seconds between two status queries (0: never ask).
    """

    def __init__(self, transport: Transport, team: str, key: bytes | None,
                 state: DashboardState,
                 status_decoder: Callable[[bytes], RobotStatus] | None = None,
                 observer_id: str = "mrgs-dashboard", catch_up: bool = False,
                 catch_up_interval: float = 10.0, pull_interval: float = 2.0) -> None:
        from mrgs.wire import Endpoint, TeamMaps

        self.transport = transport
        self.keys = TeamKeys(team)
        self.state = state
        if status_decoder is None:
            status_decoder = (RobotStatus.from_json if key is None
                              else signed_status_decoder(key, observer_id))
        self.decode_status = status_decoder
        self.team_maps = None if key is None else TeamMaps(Endpoint(observer_id, key))
        self.rejected: dict[str, int] = {}
        self._inbox: Inbox[Sample] = Inbox(256, Overflow.FIFO)
        self._handles: list[Handle] = []
        self._thread: threading.Thread | None = None
        self._versions: dict[str, tuple[int, int]] = {}
        self._lock = threading.Lock()
        self.catch_up = catch_up
        self.catch_up_interval = catch_up_interval
        self._asked: dict[str, float] = {}
        self.pull_interval = pull_interval
        self._puller: _StatusPuller | None = None
        # Liveliness tokens are not signed: with a team key, a name is shown only once a
        # signed status or map proved it a teammate; until then its liveliness waits here
        # (bounded, oldest dropped), so invented names never reach the view.
        self._verified: set[str] = set()
        self._pending_alive: dict[str, bool] = {}

    def start(self) -> Self:
        """Subscribe and start the worker thread."""
        if self._thread is not None:
            return self
        t = self.transport
        self._handles.append(t.subscribe(status_key(self.keys), self._inbox.put))
        if self.team_maps is not None:
            self._handles.append(t.subscribe(self.keys.all("map"), self._inbox.put))
            self._handles.append(t.subscribe(self.keys.all("pose"), self._inbox.put))
        self._handles.append(t.subscribe_liveliness(
            self.keys.all_alive(), self._joined, self._left, history=True))
        self._thread = threading.Thread(target=self._run, name="mrgs-dashboard-observer",
                                        daemon=True)
        self._thread.start()
        if self.pull_interval > 0:
            self._puller = _StatusPuller(self, self.pull_interval).start()
        return self

    def _joined(self, key: str) -> None:
        self._liveliness(key, True)

    def _left(self, key: str) -> None:
        self._liveliness(key, False)

    def _liveliness(self, key: str, alive: bool) -> None:
        parts = parse_key(key)
        if parts is None or parts.channel != ALIVE:
            return
        with self._lock:
            if self.team_maps is not None and parts.robot not in self._verified:
                self._pending_alive.pop(parts.robot, None)
                self._pending_alive[parts.robot] = alive
                while len(self._pending_alive) > MAX_PENDING_ALIVE:
                    self._pending_alive.pop(next(iter(self._pending_alive)))
                return
        self.state.set_alive(parts.robot, alive)

    def _verified_robot(self, robot: str) -> None:
        """``robot`` sent a signed status or map: it is a teammate, show its liveliness."""
        with self._lock:
            if robot in self._verified:
                return
            self._verified.add(robot)
            pending = self._pending_alive.pop(robot, None)
        if pending is not None:
            self.state.set_alive(robot, pending)

    def _count(self, reason: str) -> None:
        with self._lock:
            self.rejected[reason] = self.rejected.get(reason, 0) + 1

    def handle(self, sample: Sample) -> None:
        """Decode one queued sample into the state (the worker thread calls this)."""
        parts = parse_key(sample.key)
        if parts is None:
            self._count("bad_key")
            return
        if parts.channel == "status":
            try:
                st = self.decode_status(sample.payload)
            except WireError as exc:
                self._count(exc.reason)
                return
            except MrgsError:
                self._count("bad_status")
                return
            if st.robot != parts.robot:
                self._count("status_robot_mismatch")
                return
            self.state.update_status(st)
            self._verified_robot(st.robot)
            self._catch_up(st.robot, st.epoch)
        elif parts.channel in ("map", "pose") and self.team_maps is not None:
            self.team_maps.receive(sample.payload)  # repair requests are never sent
            self._maps_to_state()

    def _maps_to_state(self) -> None:
        assert self.team_maps is not None
        for robot, rm in self.team_maps.maps().items():
            if rm.map is None:
                continue
            tag = (rm.epoch, rm.version)
            self._verified_robot(robot)
            if self._versions.get(robot) != tag:
                self._versions[robot] = tag
                self.state.update_local_map(robot, rm.map, rm.version)

    def _catch_up(self, robot: str, epoch: int) -> None:
        tm = self.team_maps
        if not self.catch_up or tm is None:
            return
        held = tm.get(robot)
        if held is not None and held.synced:
            return
        now = time.monotonic()
        if now - self._asked.get(robot, -float("inf")) < self.catch_up_interval:
            return
        self._asked[robot] = now
        from mrgs.wire import Request, RequestMode
        from mrgs.wire.message import HASH_BYTES

        req = Request(robot, epoch, RequestMode.KEYFRAME, 0, bytes(HASH_BYTES))
        payload = tm.endpoint.seal(0, time.time(), req)
        try:
            replies = self.transport.get(self.keys.map_query(robot), payload, timeout=2.0)
        except MrgsError as exc:
            log.warning("dashboard catch-up request to %s failed: %s", robot, exc)
            return
        for reply in replies:
            tm.receive(reply.payload)
        self._maps_to_state()

    def _run(self) -> None:
        while True:
            sample = self._inbox.get(timeout=None)
            if sample is None:
                return
            try:
                self.handle(sample)
            except Exception:
                log.exception("dashboard observer failed on %s", sample.key)

    def stop(self) -> None:
        """Withdraw the subscriptions and stop the worker; idempotent."""
        if self._puller is not None:
            self._puller.stop()
            self._puller = None
        for h in self._handles:
            h.close()
        self._handles.clear()
        self._inbox.close()
        if self._thread is not None:
            self._thread.join(5.0)
            self._thread = None


class _StatusPuller(_Poller):
    """Queries every robot's status queryable; the answers join the observer's inbox."""

    def __init__(self, source: TransportSource, interval: float) -> None:
        super().__init__(interval)
        self.source = source

    def poll(self) -> int:
        src = self.source
        replies = src.transport.get(status_key(src.keys), b"",
                                    timeout=max(0.5, min(2.0, self.interval)))
        for r in replies:
            src._inbox.put(Sample(r.key, r.payload))
        return len(replies)
