"""A robot's status, pulled by observers instead of pushed to the whole team.

The robot declares a queryable on ``mrgs/<team>/<robot>/status``; a dashboard (or any
observer with the team key) ``get``s ``mrgs/<team>/*/status`` when it wants the team's
statuses and every robot answers with its signed, zlib-compressed status document.
Teammates do not need it: liveliness tokens say who is alive, and the map stream
carries what fusion and repair need. A robot nobody asks sends no status bytes.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable

from mrgs.errors import MrgsError
from mrgs.transport import Handle, Query, Transport

__all__ = ["StatusService", "pull_statuses", "status_key"]

log = logging.getLogger(__name__)


def status_key(prefix: str, robot: str = "*") -> str:
    """``<prefix>/<robot>/status`` (``prefix`` is ``mrgs/<team>``)."""
    return f"{prefix}/{robot}/status"


class StatusService:
    """Answers status queries with ``build()``'s sealed status message.

    Args:
        transport: The robot's transport.
        key: The robot's status key (:func:`status_key`).
        build: Returns the signed status message to send (called per query).
        count: Called with every reply sent (the node's traffic meter).
        min_interval: A query within this many seconds of the last build gets the
            same bytes again instead of a freshly built status.
        burst: Most replies per ``min_interval`` (queries are not signed: whoever asks
            more often gets no answer, so a stranger cannot make the robot send more
            than ``burst`` statuses per interval).
    """

    def __init__(self, transport: Transport, key: str, build: Callable[[], bytes],
                 count: Callable[[bytes], None] | None = None,
                 min_interval: float = 0.5, burst: int = 4) -> None:
        self.transport = transport
        self.key = key
        self.build = build
        self.count = count
        self.min_interval = min_interval
        self.answered = 0
        self.refused = 0
        self.burst = burst
        self._window = (-float("inf"), 0)  # (start, replies in it)
        self._cached: tuple[float, bytes] | None = None
        self._handle: Handle | None = None

    def start(self) -> StatusService:
        """Declare the queryable."""
        if self._handle is None:
            self._handle = self.transport.declare_queryable(self.key, self._answer)
        return self

    def close(self) -> None:
        """Withdraw the queryable; idempotent."""
        if self._handle is not None:
            self._handle.close()
            self._handle = None

    def _answer(self, query: Query) -> list[tuple[str, bytes]]:
        now = time.monotonic()
        start, n = self._window
        if now - start >= self.min_interval:
            start, n = now, 0
        if n >= self.burst:
            self.refused += 1
            return []
        self._window = (start, n + 1)
        if self._cached is not None and now - self._cached[0] < self.min_interval:
            data = self._cached[1]
        else:
            try:
                data = self.build()
            except MrgsError as exc:
                log.warning("status not built for a query: %s", exc)
                return []
            self._cached = (now, data)
        self.answered += 1
        if self.count is not None:
            self.count(data)
        return [(self.key, data)]


def pull_statuses(transport: Transport, prefix: str, timeout: float = 2.0) -> list[bytes]:
    """Ask every robot of the team for its status; the (still sealed) answers.

    Raises:
        TransportError: The query could not be sent.
    """
    return [r.payload for r in transport.get(status_key(prefix), b"", timeout=timeout)]
