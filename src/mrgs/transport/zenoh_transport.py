"""The :class:`Transport` over a real Zenoh 1.x session (``eclipse-zenoh``).

Publishers are declared once per ``(key, QoS)`` and reused. Callbacks run on
zenoh-python's callback threads; see :mod:`mrgs.transport.base` for the rules.
With ``Congestion.BLOCK`` a publication waits while a link's queue is full; if a
peer stops draining it (a partition) Zenoh closes that link after
:attr:`ZenohOptions.block_timeout_ms` (not after the lease: a blocked publisher
learns of the partition only then), so publish from a sender thread, never from a
receive callback.
"""

from __future__ import annotations

import logging
import threading
from typing import Any

from mrgs.errors import TransportError
from mrgs.transport import base
from mrgs.transport.base import (
    Congestion,
    Declaration,
    Handle,
    QoS,
    Query,
    Queryable,
    Reply,
    Transport,
)
from mrgs.transport.zenoh_config import ZenohOptions, build_config

__all__ = ["ZenohTransport"]

log = logging.getLogger(__name__)


class _ZenohHandle:
    """A declared Zenoh entity; :meth:`close` undeclares it once."""

    def __init__(self, owner: ZenohTransport, entity: Any) -> None:
        self._owner = owner
        self._entity = entity
        self._lock = threading.Lock()
        self._closed = False

    def close(self) -> None:
        with self._lock:
            if self._closed:
                return
            self._closed = True
        self._owner._forget(self)
        try:
            self._entity.undeclare()
        except Exception as exc:  # zenoh.ZError after the session closed
            log.debug("undeclare after close: %s", exc)


class ZenohTransport(Transport):
    """A Zenoh session as an mrgs transport.

    Args:
        options: How to join the network (peer mode, endpoints, scouting, lease, auth).

    Raises:
        TransportError: the session cannot be opened (for example a listen port in use).
        ConfigError: the options are invalid.
    """

    def __init__(self, options: ZenohOptions | None = None) -> None:
        import zenoh

        self._z = zenoh
        self.options = options or ZenohOptions()
        config = build_config(self.options)
        try:
            self._session = zenoh.open(config)
        except zenoh.ZError as exc:
            where = ", ".join((*self.options.listen, *self.options.connect)) or "defaults"
            raise TransportError(f"cannot open zenoh session ({where}): {exc}") from exc
        super().__init__(str(self._session.zid()))
        self._zid = self.session_id
        self._lock = threading.Lock()
        self._publishers: dict[tuple[str, QoS], Any] = {}
        self._handles: set[_ZenohHandle] = set()
        self._closed = False

    def _check_open(self) -> None:
        if self._closed:
            raise TransportError(f"zenoh transport {self._zid} is closed")

    def _register(self, entity: Any) -> Handle:
        handle = _ZenohHandle(self, entity)
        with self._lock:
            self._handles.add(handle)
        return handle

    def _forget(self, handle: _ZenohHandle) -> None:
        with self._lock:
            self._handles.discard(handle)

    def _publisher(self, key: str, qos: QoS) -> Any:
        z = self._z
        with self._lock:
            self._check_open()
            publisher = self._publishers.get((key, qos))
            if publisher is None:
                try:
                    publisher = self._session.declare_publisher(
                        key,
                        congestion_control=(z.CongestionControl.BLOCK
                                            if qos.congestion is Congestion.BLOCK
                                            else z.CongestionControl.DROP),
                        reliability=(z.Reliability.RELIABLE if qos.reliable
                                     else z.Reliability.BEST_EFFORT),
                        priority=getattr(z.Priority, qos.priority.name),
                        express=qos.express,
                    )
                except z.ZError as exc:
                    raise TransportError(f"cannot declare a publisher on {key!r}: {exc}") from exc
                self._publishers[(key, qos)] = publisher
            return publisher

    def _put(self, key: str, payload: bytes, qos: QoS) -> None:
        publisher = self._publisher(key, qos)
        try:
            publisher.put(payload)
        except self._z.ZError as exc:
            raise TransportError(f"cannot publish on {key!r}: {exc}") from exc

    def _declare(self, decl: Declaration) -> Handle:
        self._check_open()
        try:
            return self._register(self._entity(decl))
        except self._z.ZError as exc:
            raise TransportError(f"cannot declare {decl!r}: {exc}") from exc

    def _entity(self, decl: Declaration) -> Any:
        s = self._session
        if isinstance(decl, base.Subscriber):
            callback = decl.callback

            def on_sample(sample: Any) -> None:
                callback(base.Sample(str(sample.key_expr), sample.payload.to_bytes()))

            return s.declare_subscriber(decl.key_expr, on_sample)
        if isinstance(decl, Queryable):
            return s.declare_queryable(decl.key_expr, _on_query(decl), complete=False)
        if isinstance(decl, base.Token):
            return s.liveliness().declare_token(decl.key)
        put_kind = self._z.SampleKind.PUT
        watch = decl

        def on_token(sample: Any) -> None:
            key = str(sample.key_expr)
            (watch.on_join if sample.kind == put_kind else watch.on_leave)(key)

        return s.liveliness().declare_subscriber(decl.key_expr, on_token,
                                                 history=decl.history)

    def _query(self, key_expr: str, payload: bytes, timeout: float) -> list[Reply]:
        """Query every matching queryable (no consolidation) and wait for the replies."""
        self._check_open()
        z = self._z
        try:
            replies = self._session.get(
                key_expr,
                target=z.QueryTarget.ALL,
                consolidation=z.ConsolidationMode.NONE,
                payload=payload or None,
                timeout=timeout,
            )
            out: list[Reply] = []
            for reply in replies:
                sample = reply.ok
                if sample is not None:
                    out.append(Reply(str(sample.key_expr), sample.payload.to_bytes()))
        except z.ZError as exc:
            raise TransportError(f"query {key_expr!r} failed: {exc}") from exc
        return out

    def peers(self) -> list[str]:
        """Zenoh ids of the peers and routers this session has a transport to."""
        if self._closed:
            return []
        info = self._session.info
        return sorted({str(z) for z in (*info.peers_zid(), *info.routers_zid())})

    def close(self) -> None:
        """Undeclare everything and close the session; idempotent."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
            handles = list(self._handles)
            publishers = list(self._publishers.values())
            self._publishers.clear()
        for handle in handles:
            handle.close()
        for publisher in publishers:
            try:
                publisher.undeclare()
            except Exception as exc:
                log.debug("publisher undeclare: %s", exc)
        self._session.close()  # type: ignore[no-untyped-call]


def _on_query(decl: Queryable) -> Any:
    """The Zenoh callback of a queryable: answer with the handler's replies."""
    handler = decl.handler

    def on_query(zquery: Any) -> None:
        with zquery:
            raw = zquery.payload
            answers = handler(Query(str(zquery.key_expr),
                                    b"" if raw is None else raw.to_bytes()))
            for key, data in answers:
                try:
                    zquery.reply(key, bytes(data))
                except Exception as exc:  # zenoh.ZError: key outside the query
                    log.warning("queryable %s: cannot reply on %s: %s", decl.key_expr, key,
                                exc)

    return on_query
