"""How the data interface's bytes leave the node.

Maps and keyframes take the ``map`` sender lane, repair requests the ``ctrl`` lane
(:class:`~mrgs.node.sender.Sender`: ``BLOCK`` off the loop, bounded queues); poses and
digests are small ``DROP`` messages published straight from the node loop, which
never blocks on them.
"""

from __future__ import annotations

import logging

from mrgs.errors import MrgsError
from mrgs.node.sender import Sender
from mrgs.transport import MAP_QOS, QoS, Transport
from mrgs.transport.base import Congestion, Priority
from mrgs.wire.message import Kind, peek_kind
from mrgs.wire.team import Rejections

__all__ = ["CTRL_QOS", "POSE_QOS", "Outbox"]

log = logging.getLogger(__name__)

POSE_QOS = QoS(reliable=False, congestion=Congestion.DROP, priority=Priority.INTERACTIVE_LOW,
               express=True)
CTRL_QOS = QoS(reliable=True, congestion=Congestion.BLOCK, priority=Priority.DATA_HIGH,
               express=True)


class Outbox:
    """The robot's outgoing keys under ``me`` (``mrgs/<team>/<robot>``).

    Args:
        transport: Where to publish.
        me: This robot's key prefix.
        dropped: Where the sender lanes count the messages they drop.
    """

    def __init__(self, transport: Transport, me: str, dropped: Rejections) -> None:
        self.transport = transport
        self.me = me
        self.dropped = dropped
        self._senders: dict[str, Sender] = {}

    def start(self) -> None:
        """Start the sender lanes."""
        self._senders = {n: Sender(self.transport, n, self.dropped) for n in ("map", "ctrl")}

    def close(self) -> None:
        """Send what is queued (bounded) and stop the lanes."""
        for s in self._senders.values():
            s.close()

    def map(self, data: bytes) -> None:
        """A map stream message (keyframe, delta, reply) on the map lane."""
        self._senders["map"].send(f"{self.me}/map", data, MAP_QOS)

    def request(self, data: bytes) -> None:
        """A repair request on the control lane."""
        self._senders["ctrl"].send(f"{self.me}/req", data, CTRL_QOS)

    def align(self, data: bytes) -> None:
        """A shared alignment on the control lane (dropped before :meth:`start`)."""
        lane = self._senders.get("ctrl")
        if lane is not None:
            lane.send(f"{self.me}/align", data, CTRL_QOS)

    def route(self, data: bytes) -> None:
        """A message the team maps produced: requests on ``req``, the rest on ``map``."""
        if peek_kind(data)[0] == Kind.REQUEST:
            self.request(data)
        else:
            self.map(data)

    def drop(self, channel: str, data: bytes) -> None:
        """A small ``DROP`` message on ``<me>/<channel>``, from the loop (never blocks)."""
        key = f"{self.me}/{channel}"
        try:
            self.transport.publish(key, data, qos=POSE_QOS)
        except MrgsError as exc:
            log.warning("publish on %s failed: %s", key, exc)
