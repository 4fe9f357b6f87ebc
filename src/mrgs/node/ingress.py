"""The node loop's inputs, kept apart by trust, each bounded, every drop counted.

* control: the source's end (``done``, a flag: it can never be dropped) and liveliness
  joins and leaves (latest event per key, a bounded table: tokens are not signed);
* local maps from the robot's own source: bounded, and the source *waits* when it is
  full (a ``--speed 0`` replay is paced by the node, nothing is lost);
* teammates' messages, only once their signature checked out
  (:meth:`mrgs.wire.TeamMaps.admit`): one bounded queue per verified sender, oldest
  dropped first, served round-robin, so a chatty (or replaying) teammate cannot starve
  the others. Unsigned input never gets here: it is rejected on the transport thread.

:meth:`Ingress.get` serves control first, then ``done`` once the last local map was
taken (whatever teammates still have queued), then alternates local and remote.
"""

from __future__ import annotations

import threading
import time
from collections import OrderedDict, deque
from typing import NamedTuple

from mrgs.node.sources import SourceItem
from mrgs.wire.message import Verified
from mrgs.wire.team import Rejections

__all__ = ["Event", "Ingress"]


class Event(NamedTuple):
    """One input of the node loop."""

    kind: str                           # "join", "leave", "done", "local", "remote"
    key: str = ""                       # liveliness key, or the verified sender
    local: SourceItem | None = None
    remote: Verified | None = None


class Ingress:
    """Bounded, trust-separated queues with one wake-up (see the module docstring).

    Args:
        per_sender: Messages queued per verified sender.
        max_senders: Verified senders with a queue at once (a team's size, with room).
        local_max: Local maps queued before the source waits.
        control_max: Liveliness keys with a pending event.
    """

    def __init__(self, per_sender: int = 256, max_senders: int = 128, local_max: int = 16,
                 control_max: int = 256) -> None:
        self.per_sender = per_sender
        self.max_senders = max_senders
        self.local_max = local_max
        self.control_max = control_max
        self.dropped = Rejections(16)
        self._cond = threading.Condition()
        self._done = False
        self._control: OrderedDict[str, str] = OrderedDict()
        self._local: deque[SourceItem] = deque()
        self._remote: OrderedDict[str, deque[Verified]] = OrderedDict()
        self._local_turn = True
        self._closed = False

    # ------------------------------------------------------------------ producers

    def done(self) -> None:
        """The source has ended (never dropped; served after the last local map)."""
        with self._cond:
            self._done = True
            self._cond.notify_all()

    def control(self, kind: str, key: str) -> None:
        """A liveliness ``join`` or ``leave`` of ``key`` (the latest per key is kept)."""
        with self._cond:
            if key not in self._control and len(self._control) >= self.control_max:
                self.dropped.count("control")
                return
            self._control[key] = kind
            self._cond.notify_all()

    def local(self, item: SourceItem, stop: threading.Event) -> bool:
        """Queue a local map, waiting while the queue is full; False if ``stop`` was set."""
        with self._cond:
            while len(self._local) >= self.local_max:
                if stop.is_set() or self._closed:
                    return False
                self._cond.wait(0.1)
            self._local.append(item)
            self._cond.notify_all()
            return True

    def remote(self, v: Verified) -> None:
        """Queue a verified teammate's message (its oldest dropped when its queue is full)."""
        with self._cond:
            q = self._remote.get(v.robot_id)
            if q is None:
                if len(self._remote) >= self.max_senders:
                    self.dropped.count("senders")
                    return
                q = self._remote[v.robot_id] = deque()
            if len(q) >= self.per_sender:
                q.popleft()
                self.dropped.count("remote")
            q.append(v)
            self._cond.notify_all()

    def close(self) -> None:
        """Wake every waiter; a waiting source gives up."""
        with self._cond:
            self._closed = True
            self._cond.notify_all()

    # ------------------------------------------------------------------ consumer

    def get(self, timeout: float) -> Event | None:
        """The next input by priority, waiting up to ``timeout`` seconds."""
        deadline = time.monotonic() + timeout
        with self._cond:
            while True:
                ev = self._next()
                if ev is not None:
                    self._cond.notify_all()  # a source may wait for room
                    return ev
                left = deadline - time.monotonic()
                if left <= 0:
                    return None
                self._cond.wait(left)

    def _next(self) -> Event | None:
        if self._control:
            key, kind = self._control.popitem(last=False)
            return Event(kind, key)
        if self._done and not self._local:   # not behind a busy stream of teammates
            self._done = False
            return Event("done")
        take_local = bool(self._local) and (self._local_turn or not self._remote)
        if self._remote and not take_local:
            self._local_turn = True
            robot, q = next(iter(self._remote.items()))
            v = q.popleft()
            self._remote.move_to_end(robot)      # round-robin over senders
            if not q:
                del self._remote[robot]
            return Event("remote", robot, remote=v)
        if take_local:
            self._local_turn = False
            return Event("local", local=self._local.popleft())
        return None

    def pending(self) -> int:
        """Items queued (all queues)."""
        with self._cond:
            return (len(self._control) + len(self._local) + int(self._done)
                    + sum(len(q) for q in self._remote.values()))
