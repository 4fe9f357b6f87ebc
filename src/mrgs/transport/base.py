"""The transport abstraction every mrgs network backend implements.

Modelled on httpx's small abstract transport: a robot node talks only to
:class:`Transport`; :class:`~mrgs.transport.memory.MemoryTransport` serves unit tests
and :class:`~mrgs.transport.zenoh_transport.ZenohTransport` real networks.

Threading: callbacks given to :meth:`Transport.subscribe`,
:meth:`Transport.declare_queryable` and :meth:`Transport.subscribe_liveliness` run
on transport threads (Zenoh's callback threads, or the publisher's own thread for
the in-memory hub). They must be quick and thread-safe: hand the message to the
consumer through a bounded :class:`~mrgs.transport.inbox.Inbox` (its ``put`` is
a ready-made callback) rather than doing work in the callback. Every method of a
transport may be called from any thread. An exception raised by a callback is
logged and counted in :attr:`TrafficSnapshot.callback_errors`, never propagated
into the transport.

Payloads are opaque bytes: signing and validation belong to :mod:`mrgs.wire`.
"""

from __future__ import annotations

import logging
import threading
from abc import ABC, abstractmethod
from collections import Counter
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from enum import Enum, IntEnum
from types import TracebackType
from typing import NamedTuple, Protocol, Self

__all__ = [
    "COUNTED_CHANNELS",
    "MAP_QOS",
    "POSE_QOS",
    "Congestion",
    "Declaration",
    "Handle",
    "LivelinessCallback",
    "LivelinessWatch",
    "Priority",
    "QoS",
    "Query",
    "QueryHandler",
    "Queryable",
    "Reply",
    "Sample",
    "SampleCallback",
    "Subscriber",
    "Token",
    "TrafficSnapshot",
    "TrafficStats",
    "Transport",
    "channel_of",
    "collect_answers",
    "safe_call",
]

log = logging.getLogger(__name__)


class Congestion(Enum):
    """What a publisher does when the outgoing queue is full (Zenoh's congestion control).

    ``BLOCK`` waits for the queue to drain (backpressure reaches the caller of
    :meth:`Transport.publish`); ``DROP`` discards the message, including a large
    message whose fragments were only partly queued.
    """

    BLOCK = "block"
    DROP = "drop"


class Priority(IntEnum):
    """Zenoh's eight priorities; lower values are served first."""

    REAL_TIME = 1
    INTERACTIVE_HIGH = 2
    INTERACTIVE_LOW = 3
    DATA_HIGH = 4
    DATA = 5
    DATA_LOW = 6
    BACKGROUND = 7


@dataclass(frozen=True)
class QoS:
    """Delivery options of one publication.

    The default (reliable, ``BLOCK``) is what ``mrgs bench transport`` found to deliver
    every map on a 1 Mbit/s link (DROP delivered 0-20 % of 20-500 KB messages sent
    in a burst); see :mod:`mrgs.transport` for the figures.

    Attributes:
        reliable: Ask for reliable delivery (retransmitted on lossy links).
        congestion: Behaviour when the outgoing queue is full.
        priority: Zenoh priority lane.
        express: Send at once instead of batching with other small messages.
    """

    reliable: bool = True
    congestion: Congestion = Congestion.BLOCK
    priority: Priority = Priority.DATA
    express: bool = False


#: Maps (keyframes, deltas): every byte matters, so reliable and BLOCK. Publish them
#: from a sender thread: on a 1 Mbit/s link a 500 KB map blocks it for about 4 s, and
#: a partitioned peer blocks it for up to ``ZenohOptions.block_timeout_ms``.
MAP_QOS = QoS()
#: Poses and digests: small, the latest wins, and they must never stall the sender
#: behind a map, so DROP on a higher-priority lane.
POSE_QOS = QoS(congestion=Congestion.DROP, priority=Priority.DATA_HIGH)


class Sample(NamedTuple):
    """A received publication: concrete ``key`` and opaque ``payload``."""

    key: str
    payload: bytes


class Query(NamedTuple):
    """A query received by a queryable: the asked key expression and a payload."""

    key_expr: str
    payload: bytes


class Reply(NamedTuple):
    """One reply to :meth:`Transport.get`."""

    key: str
    payload: bytes


SampleCallback = Callable[[Sample], None]
QueryHandler = Callable[[Query], Iterable[tuple[str, bytes]]]
LivelinessCallback = Callable[[str], None]


class Handle(Protocol):
    """A declaration (subscriber, queryable, token) that can be withdrawn."""

    def close(self) -> None:
        """Undeclare; idempotent."""


def safe_call(stats: TrafficStats, what: str, func: Callable[..., object], *args: object) -> None:
    """Run ``func(*args)``, a consumer callback, logging and counting its exception."""
    try:
        func(*args)
    except Exception:
        stats.count_callback_error()
        log.exception("transport %s callback failed", what)


def collect_answers(handler: QueryHandler, query: Query, out: list[tuple[str, bytes]]) -> None:
    """Extend ``out`` with a queryable handler's answers (for :func:`safe_call`)."""
    out.extend(handler(query))


#: Channels counted on their own; anything else is counted as ``"other"``, so a sender
#: that invents keys cannot grow the counters.
COUNTED_CHANNELS = ("map", "pose", "digest", "req", "status", "alive", "sync", "align")


def channel_of(key: str) -> str:
    """The counted channel of a key: one of :data:`COUNTED_CHANNELS`, or ``"other"``.

    ``mrgs/<team>/<robot>/<channel>[/...]`` (a query's ``.../map/sync`` is ``sync``) and
    ``mrgs/<team>/alive/<robot>``.
    """
    parts = key.split("/")
    if len(parts) >= 4 and parts[0] == "mrgs":
        name = "alive" if parts[2] == "alive" else parts[-1]
        if name in COUNTED_CHANNELS:
            return name
    return "other"


@dataclass(frozen=True)
class TrafficSnapshot:
    """Byte counters of a transport at one instant.

    ``*_by_channel`` count payload bytes per channel (:func:`channel_of`): a bounded
    table whatever keys arrive. Nothing here is per sender: the transport cannot tell a
    teammate from a stranger (the wire layer's signatures do), so per-teammate counts
    belong to the consumer, after verification.
    """

    sent_by_channel: dict[str, int] = field(default_factory=dict)
    received_by_channel: dict[str, int] = field(default_factory=dict)
    messages_sent: int = 0
    messages_received: int = 0
    callback_errors: int = 0

    @property
    def bytes_sent(self) -> int:
        """Total payload bytes sent."""
        return sum(self.sent_by_channel.values())

    @property
    def bytes_received(self) -> int:
        """Total payload bytes received."""
        return sum(self.received_by_channel.values())


class TrafficStats:
    """Thread-safe byte counters of bounded size; :meth:`snapshot` copies them."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._sent: Counter[str] = Counter()
        self._received: Counter[str] = Counter()
        self._n_sent = 0
        self._n_received = 0
        self._errors = 0

    def count_sent(self, key: str, nbytes: int) -> None:
        """Count one outgoing message of ``nbytes`` on ``key``."""
        channel = channel_of(key)
        with self._lock:
            self._sent[channel] += nbytes
            self._n_sent += 1

    def count_received(self, key: str, nbytes: int) -> None:
        """Count one incoming message of ``nbytes`` on ``key``."""
        channel = channel_of(key)
        with self._lock:
            self._received[channel] += nbytes
            self._n_received += 1

    def count_callback_error(self) -> None:
        """Count one exception raised by a consumer callback."""
        with self._lock:
            self._errors += 1

    def snapshot(self) -> TrafficSnapshot:
        """A consistent copy of every counter."""
        with self._lock:
            return TrafficSnapshot(dict(self._sent), dict(self._received),
                                   self._n_sent, self._n_received, self._errors)


@dataclass(frozen=True)
class Subscriber:
    """Declare: call ``callback`` with every publication matching ``key_expr``."""

    key_expr: str
    callback: SampleCallback


@dataclass(frozen=True)
class Queryable:
    """Declare: answer :meth:`Transport.get` calls matching ``key_expr``.

    The handler returns ``(key, payload)`` pairs; each key must match the query.
    """

    key_expr: str
    handler: Callable[[Query], list[tuple[str, bytes]]]


@dataclass(frozen=True)
class Token:
    """Declare a liveliness token ``key`` that lives as long as the handle and session."""

    key: str


@dataclass(frozen=True)
class LivelinessWatch:
    """Declare: report tokens matching ``key_expr`` appearing and vanishing.

    A token vanishes when undeclared, when its session closes, or when its peer stops
    answering for the configured lease (a crash or a partition). With ``history`` the
    tokens already alive are reported as joins at once.
    """

    key_expr: str
    on_join: LivelinessCallback
    on_leave: LivelinessCallback
    history: bool = True


Declaration = Subscriber | Queryable | Token | LivelinessWatch


class Transport(ABC):
    """One robot's connection to its team.

    A backend implements five methods: :meth:`_put`, :meth:`_query`, :meth:`_declare`
    (one method for every kind of :data:`Declaration`), :meth:`peers` and :meth:`close`.
    Everything else (the convenience methods, byte counting, shielding the transport
    from consumer exceptions) lives here once, as an HTTP client's does above its one
    transport method. Use it as a context manager or call :meth:`close`. Key
    expressions follow Zenoh syntax (``*`` one chunk, ``**`` any number of chunks).

    Args:
        session_id: A unique id of this session (Zenoh id, or the hub name).
    """

    def __init__(self, session_id: str) -> None:
        self.session_id = session_id
        self.stats = TrafficStats()

    # ------------------------------------------------------------------ backend

    @abstractmethod
    def _put(self, key: str, payload: bytes, qos: QoS) -> None:
        """Send ``payload`` on the concrete ``key`` (may block with ``Congestion.BLOCK``).

        Raises:
            TransportError: the transport is closed or the key is invalid.
        """

    @abstractmethod
    def _query(self, key_expr: str, payload: bytes, timeout: float) -> list[Reply]:
        """Ask every matching queryable; the replies until all answered or ``timeout``."""

    @abstractmethod
    def _declare(self, decl: Declaration) -> Handle:
        """Declare a subscriber, queryable, token or liveliness watch.

        Callbacks reached through the public methods are already counted and shielded:
        the backend just calls them.

        Raises:
            TransportError: the transport is closed or the declaration is refused.
        """

    @abstractmethod
    def peers(self) -> list[str]:
        """Session ids of the peers this transport is directly connected to."""

    @abstractmethod
    def close(self) -> None:
        """Undeclare everything and leave the network; idempotent."""

    # ------------------------------------------------------------------ public

    def publish(self, key: str, payload: bytes, *, qos: QoS | None = None) -> None:
        """Send ``payload`` to every subscriber of a key expression matching ``key``.

        With ``Congestion.BLOCK`` this may block until the outgoing queue drains.

        Raises:
            TransportError: the transport is closed or the key is invalid.
        """
        self._put(key, bytes(payload), qos or QoS())
        self.stats.count_sent(key, len(payload))

    def get(self, key_expr: str, payload: bytes = b"", *, timeout: float = 2.0) -> list[Reply]:
        """Ask every matching queryable; collect replies until all answered or ``timeout``."""
        replies = self._query(key_expr, bytes(payload), timeout)
        if payload:
            self.stats.count_sent(key_expr, len(payload))
        for r in replies:
            self.stats.count_received(r.key, len(r.payload))
        return replies

    def subscribe(self, key_expr: str, callback: SampleCallback) -> Handle:
        """Call ``callback(sample)`` for every publication matching ``key_expr``."""
        stats = self.stats

        def counted(sample: Sample) -> None:
            stats.count_received(sample.key, len(sample.payload))
            safe_call(stats, "subscriber", callback, sample)

        return self._declare(Subscriber(key_expr, counted))

    def declare_queryable(self, key_expr: str, handler: QueryHandler) -> Handle:
        """Answer :meth:`get` calls matching ``key_expr`` with ``handler(query)``.

        The handler returns ``(key, payload)`` pairs; each key must match the query.
        """
        stats = self.stats

        def shielded(query: Query) -> list[tuple[str, bytes]]:
            answers: list[tuple[str, bytes]] = []
            safe_call(stats, "queryable", collect_answers, handler, query, answers)
            for key, data in answers:
                stats.count_sent(key, len(data))
            return answers

        return self._declare(Queryable(key_expr, shielded))

    def declare_token(self, key: str) -> Handle:
        """Declare a liveliness token that lives as long as the handle and the session."""
        return self._declare(Token(key))

    def subscribe_liveliness(
        self,
        key_expr: str,
        on_join: LivelinessCallback,
        on_leave: LivelinessCallback,
        *,
        history: bool = True,
    ) -> Handle:
        """Report tokens matching ``key_expr`` appearing (``on_join(key)``) and vanishing.

        See :class:`LivelinessWatch`.
        """
        stats = self.stats

        def joined(key: str) -> None:
            safe_call(stats, "liveliness", on_join, key)

        def left(key: str) -> None:
            safe_call(stats, "liveliness", on_leave, key)

        return self._declare(LivelinessWatch(key_expr, joined, left, history))

    def __enter__(self) -> Self:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()
