"""A Zenoh router (the zenoh library in ``router`` mode), as ``mrgs router`` runs it.

Robots at one site are Zenoh peers that talk directly; each site has a router that its
robots also connect to, and the sites' routers connect to each other. Zenoh >= 1.9 puts
the peers south of their router (``gateway.south = "auto"``), so a router relays
between its site and the other routers, and nothing else crosses the inter-site link.
Between sites, multicast scouting is off (:func:`router_options`): a router only knows
the endpoints it was given. Gossip stays on, so the peers of a site learn each other's
locators from their router and connect directly.

:class:`ZenohRouter` opens the router and reports what it can measure itself
(:meth:`ZenohRouter.snapshot`): where it listens, the sessions it holds (Zenoh id,
peer / router / client, the links and their interfaces), the transports opened and
closed by kind, and the TCP payload bytes of its links from the kernel
(:mod:`mrgs.transport.tcpstats`), per remote node and per kind.
"""

from __future__ import annotations

import json
import logging
import threading
import time
from collections import Counter
from collections.abc import Mapping, Sequence
from typing import Any

from mrgs.errors import TransportError
from mrgs.transport.tcpstats import FIELDS, LinkBytes, normalize, read_sockets
from mrgs.transport.zenoh_config import ZenohOptions, build_config

__all__ = ["ZenohRouter", "router_options"]

log = logging.getLogger(__name__)

#: Transport events kept in the status (the most recent).
EVENTS_KEPT = 50


def router_options(listen: Sequence[str], connect: Sequence[str] = (), *,
                   multicast: bool = False, gossip: bool = True, lease_ms: int = 10_000,
                   extra: Mapping[str, Any] | None = None) -> ZenohOptions:
    """The :class:`ZenohOptions` of a router: router mode, multicast scouting off unless
    asked (between sites nothing is discovered by multicast), its admin space readable
    (where it listens), ``extra`` entries last.

    Raises:
        ConfigError: an endpoint is malformed (when the config is built).
    """
    entries: dict[str, Any] = {"adminspace/enabled": True,
                               "adminspace/permissions/read": True,
                               "adminspace/permissions/write": False}
    entries.update(extra or {})
    return ZenohOptions(mode="router", listen=tuple(listen), connect=tuple(connect),
                        multicast_scouting=multicast, gossip_scouting=gossip,
                        lease_ms=lease_ms, extra=entries)


def _kind(whatami: Any) -> str:
    """``peer``, ``router`` or ``client`` from a ``zenoh.WhatAmI``."""
    return str(whatami).rsplit(".", 1)[-1].lower()


class ZenohRouter:
    """One running Zenoh router.

    Args:
        options: Its options (see :func:`router_options`); ``mode`` must be ``router``.

    Raises:
        TransportError: the router cannot start (a listen port in use, a bad address).
        ConfigError: the options are invalid.
    """

    def __init__(self, options: ZenohOptions) -> None:
        import zenoh

        if options.mode != "router":
            raise TransportError(f"a router needs mode 'router', got {options.mode!r}")
        self.options = options
        self._z = zenoh
        try:
            self._session = zenoh.open(build_config(options))
        except zenoh.ZError as exc:
            where = ", ".join(options.listen) or "defaults"
            raise TransportError(f"cannot start the zenoh router ({where}): {exc}") from exc
        self.zid = str(self._session.zid())
        self.started = time.time()
        self._lock = threading.Lock()
        self._opened: Counter[str] = Counter()
        self._closed: Counter[str] = Counter()
        self._events: list[dict[str, Any]] = []
        self._kinds: dict[str, str] = {}
        self._bytes = LinkBytes()
        self._listener = self._session.info.declare_transport_events_listener(
            self._on_transport, history=True)

    def _on_transport(self, event: Any) -> None:
        t = event.transport
        zid, kind = str(t.zid), _kind(t.whatami)
        opened = event.kind == self._z.SampleKind.PUT
        with self._lock:
            (self._opened if opened else self._closed)[kind] += 1
            self._kinds[zid] = kind
            self._events.append({"t": round(time.time() - self.started, 3), "zid": zid,
                                 "kind": kind, "event": "opened" if opened else "closed"})
            del self._events[:-EVENTS_KEPT]
        log.info("router %s: %s %s %s", self.zid, kind, zid, "up" if opened else "down")

    def locators(self) -> list[str]:
        """The endpoints it listens on, as bound (from its admin space)."""
        try:
            for reply in self._session.get(f"@/{self.zid}/router", timeout=5.0):
                if reply.ok is not None:
                    doc = json.loads(reply.ok.payload.to_bytes())
                    return [str(loc) for loc in doc.get("locators", [])]
        except (self._z.ZError, ValueError) as exc:
            log.debug("router admin space: %s", exc)
        return list(self.options.listen)

    def sessions(self) -> list[dict[str, Any]]:
        """The nodes it holds a transport to, each with its links."""
        info = self._session.info
        links: dict[str, list[dict[str, Any]]] = {}
        for link in info.links():
            links.setdefault(str(link.zid), []).append(
                {"src": str(link.src), "dst": str(link.dst),
                 "interfaces": [str(i) for i in link.interfaces]})
        return [{"zid": str(t.zid), "kind": _kind(t.whatami),
                 "links": links.get(str(t.zid), [])} for t in info.transports()]

    def sample_bytes(self, sessions: Sequence[Mapping[str, Any]] | None = None) -> bool:
        """Add its links' TCP byte growth since the last sample; False without ``ss``."""
        sockets = read_sockets()
        if sockets is None:
            return False
        owners = {(normalize(link["src"]), normalize(link["dst"])): s["zid"]
                  for s in (self.sessions() if sessions is None else sessions)
                  for link in s["links"] if str(link["src"]).startswith("tcp/")}
        self._bytes.sample(sockets, owners)
        return True

    def snapshot(self) -> dict[str, Any]:
        """Its status: identity, listeners, sessions, transport events and link bytes."""
        sessions = self.sessions()
        measured = self.sample_bytes(sessions)
        per_node = self._bytes.totals()
        with self._lock:
            kinds = dict(self._kinds)
            opened, closed = dict(self._opened), dict(self._closed)
            events = list(self._events)
        by_kind: dict[str, dict[str, int]] = {}
        for zid, counts in per_node.items():
            total = by_kind.setdefault(kinds.get(zid, "unknown"), dict.fromkeys(FIELDS, 0))
            for f in FIELDS:
                total[f] += counts[f]
        return {
            "zid": self.zid, "mode": "router", "time": time.time(),
            "uptime_s": round(time.time() - self.started, 3),
            "listen": self.locators(), "connect": list(self.options.connect),
            "sessions": sessions,
            "connected": dict(Counter(s["kind"] for s in sessions)),
            "transports_opened": opened, "transports_closed": closed, "events": events,
            "tcp_bytes_measured": measured,
            "tcp_bytes_by_kind": by_kind, "tcp_bytes_by_node": per_node,
        }

    def close(self) -> None:
        """Stop the router (its transports close); idempotent."""
        if self._session.is_closed():
            return
        try:
            self._listener.undeclare()  # type: ignore[no-untyped-call]
        except self._z.ZError as exc:
            log.debug("transport listener: %s", exc)
        self._session.close()  # type: ignore[no-untyped-call]

    def __enter__(self) -> ZenohRouter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
