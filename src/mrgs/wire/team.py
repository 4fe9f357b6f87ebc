"""The team's maps: one :class:`MapReceiver` per teammate, fed from raw bytes.

:class:`TeamMaps` verifies every incoming message (signature, limits, replay),
routes it to the sender's receiver (or, for requests addressed to this robot, to
the local :class:`~mrgs.wire.publisher.MapPublisher`), counts what it accepted
by kind and what it rejected by reason, and returns the bytes to send back.
"""

from __future__ import annotations

import threading
import time
from collections import Counter
from collections.abc import Iterator, Mapping
from dataclasses import dataclass

from mrgs.errors import WireError
from mrgs.geometry import Pose2
from mrgs.grid import OccupancyGrid
from mrgs.status import RobotStatus
from mrgs.wire.endpoint import Endpoint
from mrgs.wire.message import Message, Request, SharedAlignment, StatusBody, Verified
from mrgs.wire.publisher import MapPublisher
from mrgs.wire.receiver import HeldMap, MapReceiver
from mrgs.wire.replay import ReplayGuard

__all__ = ["Rejections", "RobotMap", "TeamMaps", "read_status"]


@dataclass(frozen=True)
class RobotMap:
    """A teammate's latest map and pose (``epoch``: the epoch the map was published in)."""

    robot_id: str
    epoch: int
    version: int
    map: OccupancyGrid | None
    pose: Pose2 | None
    synced: bool


class Rejections(Mapping[str, int]):
    """Rejected messages counted by reason, in a table of bounded size.

    Reasons are short fixed words (:class:`~mrgs.errors.WireError` reasons and a few
    of the node's); past ``max_reasons`` distinct ones, new reasons count as
    ``"other"``, so nothing a sender does can grow the table. Thread-safe; reads as a
    mapping whose missing reasons are 0.
    """

    def __init__(self, max_reasons: int = 64) -> None:
        self.max_reasons = max_reasons
        self._counts: Counter[str] = Counter()
        self._lock = threading.Lock()

    def count(self, reason: str, n: int = 1) -> None:
        """Count ``n`` rejections for ``reason``."""
        with self._lock:
            if reason not in self._counts and len(self._counts) >= self.max_reasons - 1:
                reason = "other"  # the last slot
            self._counts[reason] += n

    def __getitem__(self, reason: str) -> int:
        with self._lock:
            return self._counts[reason]

    def __contains__(self, reason: object) -> bool:
        with self._lock:
            return reason in self._counts

    def __iter__(self) -> Iterator[str]:
        return iter(self.as_dict())

    def __len__(self) -> int:
        with self._lock:
            return len(self._counts)

    def total(self) -> int:
        """Rejections counted, all reasons."""
        with self._lock:
            return sum(self._counts.values())

    def as_dict(self) -> dict[str, int]:
        """A copy of the table."""
        with self._lock:
            return dict(self._counts)


def read_status(msg: Message) -> RobotStatus:
    """The status document a verified message carries, signed by the robot it describes.

    The one status check of mrgs (robot nodes and the dashboard both use it).

    Raises:
        WireError: Not a status message, or a status of another robot than its signer
            (reasons ``not_status``, ``status_robot_mismatch``).
        DataError: The body is not a status document.
    """
    if not isinstance(msg.body, StatusBody):
        raise WireError(f"expected a status message, got {msg.kind.name}", "not_status")
    st = RobotStatus.from_json(msg.body.payload)
    if st.robot != msg.robot_id:
        raise WireError(f"status of {st.robot!r} signed by {msg.robot_id!r}",
                        "status_robot_mismatch")
    return st


class TeamMaps:
    """Latest map and pose per robot id, with counters.

    Nothing reaches a receiver, a counter keyed by robot or the replay guard before its
    signature checked out: :meth:`admit` (cheap, safe on a transport thread) verifies,
    :meth:`handle` decodes and applies; :meth:`receive` does both.

    Args:
        endpoint: This robot's endpoint (verifies incoming, seals requests).
        publisher: This robot's publisher, which answers requests addressed to it.
        request_interval: Minimum seconds between two repair requests to one robot.
        replay_window: Tolerated reordering, in sequence numbers (a robot's maps wait in
            its sender lane while its poses and statuses, sealed later, go out: under a
            partition that is minutes of sequence numbers).
    """

    def __init__(self, endpoint: Endpoint, publisher: MapPublisher | None = None,
                 request_interval: float = 1.0, replay_window: int = 1024) -> None:
        self.endpoint = endpoint
        self.publisher = publisher
        self.request_interval = request_interval
        self.receivers: dict[str, MapReceiver] = {}
        self.accepted: Counter[str] = Counter()
        self.rejected = Rejections()
        self.ignored: Counter[str] = Counter()
        self._guard = ReplayGuard(replay_window)
        self._guard_lock = threading.Lock()

    def admit(self, data: bytes) -> Verified | None:
        """Check a message's signature and freshness; ``None`` (and counted) if refused.

        This robot's own messages (echoed by a transport) are counted in :attr:`ignored`.
        """
        try:
            v = self.endpoint.verify(data)
            if v.robot_id == self.endpoint.robot_id:
                with self._guard_lock:
                    self.ignored["own"] += 1
                return None
            with self._guard_lock:
                self._guard.check(v.robot_id, v.epoch, v.seq)
        except WireError as e:
            self.rejected.count(e.reason)
            return None
        return v

    def open(self, v: Verified) -> Message | None:
        """The decoded message of an admitted one; ``None`` (and counted) if malformed."""
        try:
            return self.endpoint.open_verified(v)
        except WireError as e:
            self.rejected.count(e.reason)
            return None

    def receive(self, data: bytes, now: float | None = None) -> list[bytes]:
        """Handle one message off the wire (:meth:`admit` then :meth:`handle`).

        Never raises for bad input: a rejected message is counted under its reason
        in :attr:`rejected` and changes no map.

        Returns:
            Messages to send (repair requests, or replies to requests for our map).
        """
        v = self.admit(data)
        return [] if v is None else self.handle(v, now)

    def handle(self, v: Verified, now: float | None = None) -> list[bytes]:
        """Decode and apply one admitted message; returns the messages to send."""
        msg = self.open(v)
        return [] if msg is None else self.apply(msg, now)

    def apply(self, msg: Message, now: float | None = None) -> list[bytes]:
        """Apply one decoded, admitted message; returns the messages to send."""
        t = time.monotonic() if now is None else now
        if isinstance(msg.body, StatusBody):
            self.accepted["status"] += 1
            return []
        if isinstance(msg.body, SharedAlignment):   # the node's, not a map stream's
            self.ignored["alignment"] += 1
            return []
        if isinstance(msg.body, Request):
            self.accepted[msg.kind.name.lower()] += 1
            if self.publisher is None:
                return []
            return self.publisher.handle(msg, t)
        rx = self.receivers.get(msg.robot_id)
        if rx is None:
            rx = self.receivers[msg.robot_id] = MapReceiver(msg.robot_id, self.request_interval)
        out = rx.handle(msg, t)
        if out.accepted:
            self.accepted[msg.kind.name.lower()] += 1
        else:
            self.rejected.count(out.reason or "rejected")
        return [self.endpoint.seal(0, t, r) for r in out.requests]

    def retry(self, now: float | None = None) -> list[bytes]:
        """Unanswered repair requests due again (:meth:`MapReceiver.retry`), sealed."""
        t = time.monotonic() if now is None else now
        return [self.endpoint.seal(0, t, r)
                for rx in self.receivers.values() for r in rx.retry(t)]

    def restore(self, held: HeldMap) -> None:
        """Hold a teammate's map verified in an earlier run (see :meth:`MapReceiver.restore`)."""
        if held.robot_id == self.endpoint.robot_id:
            return
        rx = self.receivers.get(held.robot_id)
        if rx is None:
            rx = self.receivers[held.robot_id] = MapReceiver(held.robot_id,
                                                             self.request_interval)
        rx.restore(held)

    def get(self, robot_id: str) -> RobotMap | None:
        """The latest state of one teammate, or ``None`` if never heard from."""
        rx = self.receivers.get(robot_id)
        if rx is None or rx.epoch is None:
            return None
        epoch = rx.epoch if rx.map_epoch is None else rx.map_epoch
        return RobotMap(robot_id, epoch, rx.version, rx.map, rx.pose, rx.synced)

    def maps(self) -> dict[str, RobotMap]:
        """Every teammate's latest state, by robot id."""
        out = {}
        for rid in self.receivers:
            state = self.get(rid)
            if state is not None:
                out[rid] = state
        return out
