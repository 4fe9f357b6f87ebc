"""A sender thread: maps go out with ``BLOCK`` without ever stalling the node loop.

On a 1 Mbit/s link a 500 KB map blocks a publisher for seconds, and a partitioned peer
for up to Zenoh's block timeout (:mod:`mrgs.transport`); the node loop only queues.
The queue is bounded: when the network cannot keep up, the oldest message waiting is
dropped (and counted), and receivers repair the gap with a request.
"""

from __future__ import annotations

import logging
import threading
from collections import deque
from typing import NamedTuple

from mrgs.errors import MrgsError
from mrgs.transport import QoS, Transport
from mrgs.wire.team import Rejections

__all__ = ["Sender"]

log = logging.getLogger(__name__)


class _Out(NamedTuple):
    key: str
    data: bytes
    qos: QoS


class Sender:
    """Publishes queued messages in order on its own thread.

    Args:
        transport: Where to publish.
        name: Thread name suffix (``mrgs-send-<name>``).
        dropped: Where drops are counted (under ``send_<name>``).
        maxlen: Messages waiting before the oldest is dropped.
    """

    def __init__(self, transport: Transport, name: str, dropped: Rejections,
                 maxlen: int = 64) -> None:
        self.transport = transport
        self.name = name
        self.maxlen = maxlen
        self._dropped = dropped
        self._queue: deque[_Out] = deque()
        self._cond = threading.Condition()
        self._stop = False
        self._busy = False
        self._thread = threading.Thread(target=self._run, name=f"mrgs-send-{name}",
                                        daemon=True)
        self._thread.start()

    def send(self, key: str, data: bytes, qos: QoS) -> None:
        """Queue one message (never blocks)."""
        with self._cond:
            if len(self._queue) >= self.maxlen:
                self._queue.popleft()
                self._dropped.count(f"send_{self.name}")
            self._queue.append(_Out(key, data, qos))
            self._cond.notify_all()

    def flush(self, timeout: float) -> bool:
        """Wait until everything queued was handed to the transport; False on timeout."""
        with self._cond:
            return self._cond.wait_for(lambda: not self._queue and not self._busy, timeout)

    def close(self, timeout: float = 5.0) -> None:
        """Send what is queued (up to ``timeout`` seconds), then stop the thread."""
        self.flush(timeout)
        with self._cond:
            self._stop = True
            self._cond.notify_all()
        self._thread.join(timeout)

    def _run(self) -> None:
        while True:
            with self._cond:
                self._cond.wait_for(lambda: self._queue or self._stop)
                if not self._queue:
                    return
                out = self._queue.popleft()
                self._busy = True
            try:
                self.transport.publish(out.key, out.data, qos=out.qos)
            except MrgsError as exc:
                log.warning("publish on %s failed: %s", out.key, exc)
            finally:
                with self._cond:
                    self._busy = False
                    self._cond.notify_all()
