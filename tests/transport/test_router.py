"""A real Zenoh router between two sites of peers, on loopback."""

from __future__ import annotations

import socket
import threading
from collections.abc import Callable, Iterator

import pytest

from mrgs.errors import TransportError
from mrgs.transport import Sample, ZenohOptions, ZenohTransport, config_entries
from mrgs.transport.router import ZenohRouter, router_options

from ..waiting import wait_until


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def ep(port: int) -> str:
    return f"tcp/127.0.0.1:{port}"


def wait(pred: Callable[[], bool], timeout: float = 20.0) -> bool:
    return wait_until(pred, timeout, 0.05)


def test_router_options_are_router_mode_without_multicast() -> None:
    entries = config_entries(router_options([ep(7447)], [ep(7448)]))
    assert entries["mode"] == "router"
    assert entries["scouting/multicast/enabled"] is False
    assert entries["scouting/gossip/enabled"] is True
    assert entries["listen/endpoints"] == [ep(7447)]
    assert entries["connect/endpoints"] == [ep(7448)]
    assert entries["adminspace/permissions/write"] is False
    assert config_entries(router_options([ep(1)], multicast=True,
                                         gossip=False))["scouting/gossip/enabled"] is False


def test_a_router_refuses_a_port_in_use() -> None:
    port = free_port()
    with ZenohRouter(router_options([ep(port)])), pytest.raises(TransportError):
        ZenohRouter(router_options([ep(port)]))


def test_peer_mode_options_are_not_a_router() -> None:
    with pytest.raises(TransportError):
        ZenohRouter(ZenohOptions(listen=(ep(free_port()),)))


class Site:
    """Two peers that connect only to their site's router."""

    def __init__(self, router: str) -> None:
        self.peers = [ZenohTransport(ZenohOptions(listen=(ep(free_port()),),
                                                  connect=(router,),
                                                  multicast_scouting=False))
                      for _ in range(2)]
        self.got: list[list[str]] = [[] for _ in self.peers]
        self._arrived = threading.Condition()
        for i, p in enumerate(self.peers):
            p.subscribe("site/**", self._on(i))

    def _on(self, i: int) -> Callable[[Sample], None]:
        def on(sample: Sample) -> None:
            with self._arrived:
                self.got[i].append(sample.key)
                self._arrived.notify_all()
        return on

    def wait_key(self, key: str, timeout: float) -> bool:
        """Whether both peers have received ``key`` within ``timeout`` seconds."""
        with self._arrived:
            return self._arrived.wait_for(lambda: all(key in g for g in self.got), timeout)

    def close(self) -> None:
        for p in self.peers:
            p.close()


@pytest.fixture
def two_sites() -> Iterator[tuple[ZenohRouter, ZenohRouter, Site, Site]]:
    pa, pb = free_port(), free_port()
    ra = ZenohRouter(router_options([ep(pa)]))
    rb = ZenohRouter(router_options([ep(pb)], [ep(pa)]))
    a, b = Site(ep(pa)), Site(ep(pb))
    try:
        yield ra, rb, a, b
    finally:
        a.close()
        b.close()
        rb.close()
        ra.close()


def test_sites_talk_through_their_routers_and_peers_of_a_site_directly(
        two_sites: tuple[ZenohRouter, ZenohRouter, Site, Site]) -> None:
    ra, rb, a, b = two_sites
    assert wait(lambda: ra.snapshot()["connected"] == {"router": 1, "peer": 2})
    assert wait(lambda: rb.snapshot()["connected"] == {"router": 1, "peer": 2})
    a_ids = {p.session_id for p in a.peers}
    # gossip from the router: the two peers of a site hold a transport to each other
    assert wait(lambda: all(a_ids - {p.session_id} <= set(p.peers()) for p in a.peers))
    # and none to the other site's peers or router
    assert not ({p.session_id for p in b.peers} | {rb.zid}) & set(a.peers[0].peers())

    def delivered() -> bool:
        a.peers[0].publish("site/a/0", b"x" * 3000)
        return a.wait_key("site/a/0", 0.2) and b.wait_key("site/a/0", 0.2)

    assert wait(delivered)
    snap = rb.snapshot()
    assert snap["listen"] == [rb.options.listen[0]]
    assert snap["transports_opened"]["router"] == 1
    if snap["tcp_bytes_measured"]:
        # what crossed to the other site, counted on the router's own link
        assert snap["tcp_bytes_by_kind"]["router"]["bytes_received"] >= 3000
        assert snap["tcp_bytes_by_kind"]["peer"]["bytes_sent"] >= 3000


def test_closing_a_router_is_seen_as_a_closed_transport_by_the_other(
        two_sites: tuple[ZenohRouter, ZenohRouter, Site, Site]) -> None:
    ra, rb, _, _ = two_sites
    assert wait(lambda: rb.snapshot()["connected"].get("router") == 1)
    ra.close()
    ra.close()   # idempotent
    assert wait(lambda: rb.snapshot()["transports_closed"].get("router") == 1)
    events = rb.snapshot()["events"]
    assert [e["event"] for e in events if e["zid"] == ra.zid] == ["opened", "closed"]
