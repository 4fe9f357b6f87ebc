"""An in-process transport hub for deterministic unit tests of the layers above.

A :class:`MemoryHub` joins any number of :class:`MemoryTransport` endpoints.
Delivery is synchronous: subscriber callbacks run on the publisher's thread
before :meth:`MemoryTransport.publish` returns, so a test sees the effect of a
publication at once. The hub can drop messages at random (seeded), partition an
endpoint from the others or cut single links, and counts the payload bytes that
cross every directed link.

Liveliness follows reachability: a partition or a cut reports the tokens behind it
as left at once (as a Zenoh lease expiry would, later) and healing reports them as
joined again.
"""

from __future__ import annotations

import random
import threading
from collections import Counter
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field

from mrgs.errors import ConfigError, TransportError
from mrgs.transport.base import (
    Declaration,
    Handle,
    LivelinessCallback,
    LivelinessWatch,
    QoS,
    Query,
    Queryable,
    Reply,
    Sample,
    Subscriber,
    Token,
    Transport,
)

__all__ = ["MemoryHub", "MemoryTransport", "key_matches"]


def _chunks_match(expr: list[str], key: list[str]) -> bool:
    if not expr:
        return not key
    head = expr[0]
    if head == "**":
        return any(_chunks_match(expr[1:], key[i:]) for i in range(len(key) + 1))
    if not key:
        return False
    if head == "*" or head == key[0]:
        return _chunks_match(expr[1:], key[1:])
    return False


def key_matches(key_expr: str, key: str) -> bool:
    """Whether the concrete ``key`` is in the Zenoh key expression ``key_expr``.

    Supports whole-chunk wildcards ``*`` (one chunk) and ``**`` (zero or more).
    """
    return _chunks_match(key_expr.split("/"), key.split("/"))


@dataclass
class _Decl:
    owner: MemoryTransport
    key_expr: str
    kind: str
    callback: object
    hub: MemoryHub
    closed: bool = False
    extra: object = None

    def close(self) -> None:
        self.hub._undeclare(self)


@dataclass
class _LivelinessWatch:
    on_join: LivelinessCallback
    on_leave: LivelinessCallback
    seen: set[str] = field(default_factory=set)


class MemoryHub:
    """The shared medium of a set of in-memory transports.

    Args:
        loss: Probability in [0, 1) that a message (publication, query or reply)
            is lost on a link, whatever its QoS.
        seed: Seed of the loss generator, for reproducible tests.
    """

    def __init__(self, loss: float = 0.0, seed: int = 0) -> None:
        self._lock = threading.RLock()
        self._rng = random.Random(seed)
        self._endpoints: dict[str, MemoryTransport] = {}
        self._decls: list[_Decl] = []
        self._cut: set[frozenset[str]] = set()
        self._isolated: set[str] = set()
        self._links: Counter[tuple[str, str]] = Counter()
        self.loss = 0.0
        self.set_loss(loss)

    def connect(self, name: str) -> MemoryTransport:
        """A new endpoint called ``name`` (unique on this hub)."""
        with self._lock:
            if name in self._endpoints:
                raise TransportError(f"memory hub already has an endpoint named {name!r}")
            transport = MemoryTransport(self, name)
            self._endpoints[name] = transport
            return transport

    def set_loss(self, loss: float) -> None:
        """Change the loss probability of every link."""
        if not 0.0 <= loss < 1.0:
            raise ConfigError(f"memory hub loss must be in [0, 1), got {loss}")
        self.loss = loss

    def reachable(self, a: str, b: str) -> bool:
        """Whether messages can flow between endpoints ``a`` and ``b``."""
        if a == b:
            return True
        return not ({a, b} & self._isolated or frozenset((a, b)) in self._cut)

    @contextmanager
    def _changing_reachability(self) -> Iterator[None]:
        with self._lock:
            yield
            self._refresh_liveliness()

    def partition(self, name: str) -> None:
        """Cut ``name`` off from every other endpoint."""
        with self._changing_reachability():
            self._isolated.add(name)

    def cut(self, a: str, b: str) -> None:
        """Cut the link between ``a`` and ``b`` only."""
        with self._changing_reachability():
            self._cut.add(frozenset((a, b)))

    def heal(self, name: str | None = None) -> None:
        """Undo :meth:`partition` of ``name`` and its cuts, or every fault if ``None``."""
        with self._changing_reachability():
            if name is None:
                self._isolated.clear()
                self._cut.clear()
            else:
                self._isolated.discard(name)
                self._cut = {c for c in self._cut if name not in c}

    def link_bytes(self) -> dict[tuple[str, str], int]:
        """Payload bytes delivered per directed link ``(sender, receiver)``."""
        with self._lock:
            return dict(self._links)

    def _delivers(self, src: str, dst: str) -> bool:
        if not self.reachable(src, dst):
            return False
        return src == dst or self.loss == 0.0 or self._rng.random() >= self.loss

    def _declare(self, decl: _Decl) -> _Decl:
        with self._lock:
            if decl.owner.closed:
                raise TransportError(f"memory transport {decl.owner.name!r} is closed")
            self._decls.append(decl)
            if decl.kind in ("token", "liveliness"):
                self._refresh_liveliness(new_watch=decl)
            return decl

    def _undeclare(self, decl: _Decl) -> None:
        with self._lock:
            if decl.closed:
                return
            decl.closed = True
            self._decls.remove(decl)
            if decl.kind == "token":
                self._refresh_liveliness()

    def _matching(self, kind: str, key: str) -> list[_Decl]:
        return [d for d in self._decls if d.kind == kind and key_matches(d.key_expr, key)]

    def _publish(self, src: MemoryTransport, key: str, payload: bytes) -> None:
        with self._lock:
            targets = [d for d in self._matching("sub", key)
                       if self._delivers(src.name, d.owner.name)]
            for d in targets:
                self._links[(src.name, d.owner.name)] += len(payload)
        sample = Sample(key, payload)
        for d in targets:
            assert callable(d.callback)
            d.callback(sample)

    def _get(self, src: MemoryTransport, key_expr: str, payload: bytes) -> list[Reply]:
        with self._lock:
            queryables = [
                d for d in self._decls
                if d.kind == "queryable" and _exprs_intersect(d.key_expr, key_expr)
                and self._delivers(src.name, d.owner.name)
            ]
        replies: list[Reply] = []
        for d in queryables:
            assert callable(d.callback)
            for key, data in d.callback(Query(key_expr, payload)):
                if not key_matches(key_expr, key):
                    continue
                with self._lock:
                    if not self._delivers(d.owner.name, src.name):
                        continue
                    self._links[(d.owner.name, src.name)] += len(data)
                replies.append(Reply(key, data))
        return replies

    def _refresh_liveliness(self, new_watch: _Decl | None = None) -> None:
        tokens = [d for d in self._decls if d.kind == "token"]
        events: list[tuple[MemoryTransport, LivelinessCallback, str]] = []
        for watch in (d for d in self._decls if d.kind == "liveliness"):
            state = watch.extra
            assert isinstance(state, _LivelinessWatch)
            visible = {t.key_expr for t in tokens
                       if key_matches(watch.key_expr, t.key_expr)
                       and self.reachable(watch.owner.name, t.owner.name)}
            if watch is new_watch and not watch.callback:
                state.seen = visible
                continue
            events += [(watch.owner, state.on_join, k) for k in sorted(visible - state.seen)]
            events += [(watch.owner, state.on_leave, k) for k in sorted(state.seen - visible)]
            state.seen = visible
        for _owner, callback, key in events:
            callback(key)

    def _close(self, transport: MemoryTransport) -> None:
        with self._lock:
            for d in [d for d in self._decls if d.owner is transport]:
                d.closed = True
                self._decls.remove(d)
            self._endpoints.pop(transport.name, None)
            self._refresh_liveliness()


def _exprs_intersect(a: str, b: str) -> bool:
    """Whether two key expressions can both match some key (good enough for tests)."""
    return key_matches(a, b) or key_matches(b, a) or _chunks_intersect(a.split("/"), b.split("/"))


def _chunks_intersect(a: list[str], b: list[str]) -> bool:
    if not a or not b:
        return (not a or a == ["**"]) and (not b or b == ["**"])
    if a[0] == "**":
        return _chunks_intersect(a[1:], b) or _chunks_intersect(a, b[1:])
    if b[0] == "**":
        return _chunks_intersect(a, b[1:]) or _chunks_intersect(a[1:], b)
    if a[0] == b[0] or "*" in (a[0], b[0]):
        return _chunks_intersect(a[1:], b[1:])
    return False


class MemoryTransport(Transport):
    """One endpoint of a :class:`MemoryHub`; create it with :meth:`MemoryHub.connect`."""

    def __init__(self, hub: MemoryHub, name: str) -> None:
        super().__init__(name)
        self.hub = hub
        self.name = name
        self.closed = False

    def _check_open(self) -> None:
        if self.closed:
            raise TransportError(f"memory transport {self.name!r} is closed")

    def _put(self, key: str, payload: bytes, qos: QoS) -> None:
        """Deliver ``payload`` synchronously to every reachable matching subscriber."""
        self._check_open()
        if "*" in key:
            raise TransportError(f"cannot publish on key expression {key!r}: give a concrete key")
        self.hub._publish(self, key, payload)

    def _query(self, key_expr: str, payload: bytes, timeout: float) -> list[Reply]:
        """Query every reachable queryable synchronously (``timeout`` is not needed)."""
        self._check_open()
        return self.hub._get(self, key_expr, payload)

    def _declare(self, decl: Declaration) -> Handle:
        hub = self.hub
        if isinstance(decl, Subscriber):
            return hub._declare(_Decl(self, decl.key_expr, "sub", decl.callback, hub))
        if isinstance(decl, Queryable):
            return hub._declare(_Decl(self, decl.key_expr, "queryable", decl.handler, hub))
        if isinstance(decl, Token):
            return hub._declare(_Decl(self, decl.key, "token", None, hub))
        assert isinstance(decl, LivelinessWatch)
        state = _LivelinessWatch(decl.on_join, decl.on_leave)
        return hub._declare(_Decl(self, decl.key_expr, "liveliness", decl.history, hub,
                                  extra=state))

    def peers(self) -> list[str]:
        """Names of the other endpoints currently reachable."""
        with self.hub._lock:
            return sorted(n for n in self.hub._endpoints
                          if n != self.name and self.hub.reachable(self.name, n))

    def close(self) -> None:
        """Leave the hub; teammates see this endpoint's tokens leave."""
        if not self.closed:
            self.closed = True
            self.hub._close(self)
