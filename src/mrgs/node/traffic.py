"""Bytes this robot sends, by channel, and how much of them is framing.

Every message the node hands to the transport (publications, query payloads, query
replies) goes through :meth:`TrafficMeter.count` (the node sees its transport through a
:class:`MeteredTransport`), which files it under a channel by the kind the message's
header names:

* ``map``: keyframes and deltas of the robot's own map, as published;
* ``pose``: pose messages;
* ``status``: status documents (only when an observer asks for one);
* ``digest``: digests;
* ``repair``: repair requests and the replies (keyframes, deltas) answering them;
* ``align``: shared alignments (:mod:`mrgs.node.alignments`);
* ``other``: what the transport counted that the node did not (the rest of the total).

``overhead`` is the header and tag of each message (:func:`~mrgs.wire.message.frame_overhead`).
"""

from __future__ import annotations

import threading
from collections import Counter

from mrgs.transport import Handle, QoS, Query, Reply, Transport
from mrgs.transport.base import Declaration, Queryable
from mrgs.wire.message import Kind, frame_overhead, peek_kind

__all__ = ["CHANNELS", "MeteredTransport", "TrafficMeter", "channel_of"]

CHANNELS = ("map", "pose", "status", "digest", "repair", "align", "other")

_BY_KIND = {Kind.KEYFRAME: "map", Kind.DELTA: "map", Kind.POSE: "pose",
            Kind.STATUS: "status", Kind.DIGEST: "digest", Kind.REQUEST: "repair",
            Kind.ALIGNMENT: "align"}


def channel_of(data: bytes) -> str:
    """The channel of an encoded message (a reply is ``repair``; unknown is ``other``)."""
    kind, reply = peek_kind(data)
    if reply:
        return "repair"
    try:
        return _BY_KIND.get(Kind(kind), "other")
    except ValueError:
        return "other"


class TrafficMeter:
    """Thread-safe byte counts of sent messages per channel, and their framing bytes."""

    def __init__(self) -> None:
        self._bytes: Counter[str] = Counter()
        self._messages: Counter[str] = Counter()
        self._overhead = 0
        self._lock = threading.Lock()

    def count(self, data: bytes) -> None:
        """Count one message handed to the transport."""
        channel = channel_of(data)
        overhead = frame_overhead(data)
        with self._lock:
            self._bytes[channel] += len(data)
            self._messages[channel] += 1
            self._overhead += overhead

    def by_channel(self, total: int) -> dict[str, int]:
        """Bytes per channel; ``other`` makes them add up to the transport's ``total``."""
        with self._lock:
            out = {c: self._bytes.get(c, 0) for c in CHANNELS}
        out["other"] += max(0, total - sum(out.values()))
        return out

    def messages(self) -> dict[str, int]:
        """Messages per channel."""
        with self._lock:
            return {c: self._messages.get(c, 0) for c in CHANNELS}

    @property
    def overhead(self) -> int:
        """Header and tag bytes of every message counted."""
        with self._lock:
            return self._overhead


class MeteredTransport(Transport):
    """``inner`` with every message it sends counted in ``meter`` (publications, query
    payloads and queryable answers); counters and declarations are ``inner``'s own."""

    def __init__(self, inner: Transport, meter: TrafficMeter) -> None:
        super().__init__(inner.session_id)
        self.inner = inner
        self.meter = meter
        self.stats = inner.stats

    def _put(self, key: str, payload: bytes, qos: QoS) -> None:
        self.inner._put(key, payload, qos)
        self.meter.count(payload)

    def _query(self, key_expr: str, payload: bytes, timeout: float) -> list[Reply]:
        if payload:
            self.meter.count(payload)
        return self.inner._query(key_expr, payload, timeout)

    def _declare(self, decl: Declaration) -> Handle:
        if isinstance(decl, Queryable):
            handler = decl.handler

            def counted(query: Query) -> list[tuple[str, bytes]]:
                answers = handler(query)
                for _, data in answers:
                    self.meter.count(data)
                return answers

            decl = Queryable(decl.key_expr, counted)
        return self.inner._declare(decl)

    def peers(self) -> list[str]:
        return self.inner.peers()

    def close(self) -> None:
        self.inner.close()
