"""What a robot node remembers for its status: bounded, and only about verified senders.

:class:`StatusBook` records teammates only once a message of theirs verified (their
signature, never the key they were published on), counts their bytes, keeps the last
:data:`~mrgs.status.MAX_TAGS` publication and inclusion times by epoch-aware version
tag, the last fusion decisions and a bounded byte-counter history. Reading it
(:meth:`StatusBook.peers`, …) changes nothing; only the node loop's periodic
:meth:`StatusBook.sample` adds a history point.
"""

from __future__ import annotations

import threading
from collections import Counter, OrderedDict, deque
from collections.abc import Mapping

from mrgs.node.fusion_worker import FusionResult
from mrgs.status import (
    MAX_TAGS,
    CompleteStatus,
    FusionRecord,
    PeerStatus,
    SamplePoint,
    version_tag,
)
from mrgs.transport import TrafficSnapshot
from mrgs.wire import RobotMap

__all__ = ["StatusBook", "tree_version", "untree_version"]

_VERSION_BITS = 32


def tree_version(epoch: int, version: int) -> int:
    """One increasing number per ``(epoch, version)`` (epochs only grow): the tree's."""
    return (epoch << _VERSION_BITS) | (version & ((1 << _VERSION_BITS) - 1))


def untree_version(key: int) -> tuple[int, int]:
    """``(epoch, version)`` of a :func:`tree_version`."""
    return key >> _VERSION_BITS, key & ((1 << _VERSION_BITS) - 1)


def _bounded_put(d: OrderedDict[str, float], key: str, value: float, limit: int) -> None:
    if key not in d:
        d[key] = value
        while len(d) > limit:
            d.popitem(last=False)


class StatusBook:
    """The node's memory for :class:`~mrgs.status.RobotStatus` (see the module docstring).

    Thread-safe: transport threads call :meth:`heard` and :meth:`echo`.

    Args:
        robot_id: This robot.
        max_tags: Version tags kept in ``published`` and per robot in ``included_at``.
        history: History points kept.
        fusion_log: Fusion decisions kept.
        max_unverified: Liveliness names remembered before their first verified message.
    """

    def __init__(self, robot_id: str, max_tags: int = MAX_TAGS, history: int = 600,
                 fusion_log: int = 200, max_unverified: int = 256) -> None:
        self.robot_id = robot_id
        self.max_tags = max_tags
        self.max_unverified = max_unverified
        self._lock = threading.Lock()
        self._last_seen: dict[str, float] = {}
        self._bytes: Counter[str] = Counter()
        self._modes: dict[str, str] = {}
        self._alive: dict[str, bool] = {}
        self._tokens: OrderedDict[str, bool] = OrderedDict()  # not yet verified names
        self._echo: Counter[str] = Counter()
        self._published: OrderedDict[str, float] = OrderedDict()
        self._included_at: dict[str, OrderedDict[str, float]] = {}
        self._fusion: deque[FusionRecord] = deque(maxlen=fusion_log)
        self._history: deque[SamplePoint] = deque(maxlen=history)
        self.complete: CompleteStatus | None = None

    # ------------------------------------------------------------------ recording

    def heard(self, robot: str, nbytes: int, now: float) -> None:
        """A verified message of ``nbytes`` from ``robot``."""
        with self._lock:
            self._last_seen[robot] = now
            self._bytes[robot] += nbytes
            if robot not in self._alive:
                self._alive[robot] = self._tokens.pop(robot, False)

    def echo(self, channel: str, nbytes: int) -> None:
        """One of our own publications, delivered back by a wildcard subscription."""
        with self._lock:
            self._echo[channel] += nbytes

    def liveliness(self, robot: str, alive: bool) -> None:
        """A liveliness token appeared or vanished (tokens are not signed: a verified
        robot's flag changes, other names wait in a bounded table)."""
        with self._lock:
            if robot in self._alive:
                self._alive[robot] = alive
                return
            self._tokens.pop(robot, None)
            if alive:
                self._tokens[robot] = True
                while len(self._tokens) > self.max_unverified:
                    self._tokens.popitem(last=False)

    def mode(self, robot: str, mode: str) -> None:
        """A verified status told ``robot``'s mode."""
        with self._lock:
            self._modes[robot] = mode

    def published(self, epoch: int, version: int, t: float) -> None:
        """Our own map ``version`` went out at wall time ``t``."""
        with self._lock:
            _bounded_put(self._published, version_tag(epoch, version), t, self.max_tags)

    def fused(self, res: FusionResult, complete: CompleteStatus) -> None:
        """A new complete map: first inclusion times and the new decisions."""
        with self._lock:
            self.complete = complete
            for r, key in res.included.items():
                times = self._included_at.setdefault(r, OrderedDict())
                _bounded_put(times, version_tag(*untree_version(key)), res.time, self.max_tags)
            for d in res.decisions:
                self._fusion.append(FusionRecord(
                    list(d.left), list(d.right), d.accepted, d.acceptance, d.overlap,
                    d.reason, d.source, res.time))

    def set_complete_path(self, path: str) -> None:
        """The complete map was written to ``path``."""
        with self._lock:
            if self.complete is not None:
                self.complete.path = path

    def sample(self, t: float, snap: TrafficSnapshot) -> None:
        """Add one history point (the node loop, every status interval)."""
        sent, received = snap.bytes_sent, self.received(snap)
        with self._lock:
            self._history.append(SamplePoint(t, sent, received))

    # ------------------------------------------------------------------ reading

    def received(self, snap: TrafficSnapshot) -> int:
        """Bytes received from others (our own echoes left out)."""
        return sum(self.received_by_channel(snap).values())

    def received_by_channel(self, snap: TrafficSnapshot) -> dict[str, int]:
        """Bytes received per channel, our own echoes left out."""
        with self._lock:
            echo = dict(self._echo)
        out = {c: n - echo.get(c, 0) for c, n in snap.received_by_channel.items()}
        return {c: n for c, n in out.items() if n > 0}

    def peers(self, maps: Mapping[str, RobotMap]) -> dict[str, PeerStatus]:
        """Every verified teammate (heard from, or whose map is held)."""
        with self._lock:
            names = (set(self._last_seen) | set(maps)) - {self.robot_id}
            out = {}
            for r in sorted(names):
                st = maps.get(r)
                out[r] = PeerStatus(
                    alive=self._alive.get(r, False), mode=self._modes.get(r, ""),
                    last_seen=self._last_seen.get(r, 0.0),
                    map_version=None if st is None else st.version,
                    epoch=None if st is None else st.epoch,
                    bytes_received=self._bytes.get(r, 0))
            return out

    def published_tags(self) -> dict[str, float]:
        """Own version tag -> wall time (the last ``max_tags``)."""
        with self._lock:
            return dict(self._published)

    def included_at(self) -> dict[str, dict[str, float]]:
        """Robot -> version tag -> first inclusion time (the last ``max_tags`` each)."""
        with self._lock:
            return {r: dict(v) for r, v in self._included_at.items()}

    def fusion_log(self) -> list[FusionRecord]:
        """The last fusion decisions."""
        with self._lock:
            return list(self._fusion)

    def history(self) -> list[SamplePoint]:
        """The byte-counter history."""
        with self._lock:
            return list(self._history)
