"""The network-namespace lab, with real Zenoh probes inside its hosts (needs root)."""

from __future__ import annotations

import select
import subprocess
import sys
from collections.abc import Iterator
from typing import Any

import pytest

from mrgs.errors import ConfigError
from mrgs.netlab import PREFIX, NetLab, _namespaces, cleanup_stale
from mrgs.transport.probe import ProbeClient, probe_argv

pytestmark = pytest.mark.netns

PIPES: dict[str, Any] = {"stdin": subprocess.PIPE, "stdout": subprocess.PIPE,
                         "stderr": subprocess.DEVNULL, "text": True}
LEASE_MS = 1000


@pytest.fixture
def star(netns_ok: None) -> Iterator[NetLab]:
    with NetLab.star(["a", "b"]) as lab:
        yield lab


def probe(lab: NetLab, host: str, **options: Any) -> ProbeClient:
    options.setdefault("lease_ms", LEASE_MS)
    client = ProbeClient(lab.run(host, probe_argv(**options), **PIPES))
    assert client.wait_event("ready", 20) is not None, f"probe on {host} did not start"
    return client


def deliver(sender: ProbeClient, receiver: ProbeClient, first_seq: int, tries: int = 30) -> int:
    """Publish ``first_seq``, ``first_seq + 1``... until one arrives (routes take a moment)."""
    for seq in range(first_seq, first_seq + tries):
        sender.send(op="publish", key="t/a/map", size=5000, count=1, seq0=seq)
        if receiver.wait_event("sample", 1.0, seq=seq, ok=True):
            return seq
    raise AssertionError(f"nothing from seq {first_seq} on arrived")


def test_partition_stops_traffic_lease_reports_leave_and_heal_restores(star: NetLab) -> None:
    a = star.host("a")
    pa = probe(star, "a", listen=[a.endpoint(7447)], token="t/alive/a")
    pb = probe(star, "b", connect=[a.endpoint(7447)], subscribe=["t/**"], watch="t/alive/*")
    assert pb.wait_event("join", 10, key="t/alive/a")
    deliver(pa, pb, 0)

    star.partition("a")
    assert pb.wait_event("leave", 10 * LEASE_MS / 1000, key="t/alive/a")
    before = pa.count("published")
    pa.send(op="publish", key="t/a/map", size=5000, count=1, seq0=100, congestion="drop")
    assert pa.wait_until(lambda: pa.count("published") == before + 1, 10)

    star.heal("a")
    assert pb.wait_until(lambda: pb.count("join", key="t/alive/a") == 2, 30)
    deliver(pa, pb, 200)
    assert pb.count("sample", seq=100) == 0


def test_block_timeout_frees_a_publisher_stuck_on_a_partitioned_peer(star: NetLab) -> None:
    a = star.host("a")
    pa = probe(star, "a", listen=[a.endpoint(7447)], token="t/alive/a", watch="t/alive/*",
               block_timeout_ms=2000)
    pb = probe(star, "b", connect=[a.endpoint(7447)], subscribe=["t/**"], watch="t/alive/*",
               token="t/alive/b")
    assert pb.wait_event("join", 10, key="t/alive/a")
    assert pa.wait_event("join", 10, key="t/alive/b")
    star.partition("a")
    pa.send(op="publish", key="t/a/map", size=500_000, count=40, congestion="block")
    assert pb.wait_event("leave", 10, key="t/alive/a")
    assert pa.wait_event("published", 30), "BLOCK publisher still stuck after its timeout"
    assert pa.wait_event("leave", 10, key="t/alive/b")


def test_udp_loss_rule_drops_about_that_share_and_tcp_still_delivers(star: NetLab) -> None:
    b = star.host("b")
    star.set_loss("a", 30)
    rules = star.loss_rules("a")
    assert "numgen random mod 100 < 30" in rules and "drop" in rules
    receiver = star.run("b", [sys.executable, "-c", _UDP_RECEIVER, b.address],
                        stdout=subprocess.PIPE, text=True)
    assert receiver.stdout is not None
    ready, _, _ = select.select([receiver.stdout], [], [], 30.0)  # bound, or the datagrams
    assert ready and receiver.stdout.readline().strip() == "ready"  # would go nowhere
    sender = star.run("a", [sys.executable, "-c", _UDP_SENDER, b.address])
    out, _ = receiver.communicate(timeout=30)
    sender.wait(10)
    received = int(out.strip())
    assert 0.60 * 2000 < received < 0.80 * 2000
    # A 1 s lease does not survive 30 % loss (keep-alives wait out TCP back-off and the
    # session flaps, losing what was queued): lossy links need the default 10 s lease.
    pb = probe(star, "b", listen=[b.endpoint(7447)], subscribe=["t/**"], lease_ms=10_000)
    pa = probe(star, "a", connect=[b.endpoint(7447)], token="t/alive/a", lease_ms=10_000)
    pb.send(op="stats")
    assert pb.wait_until(lambda: pb.count("stats") == 1, 10)
    for _ in range(60):
        pa.send(op="publish", key="t/a/warm", size=100, count=1)
        if pb.wait_event("sample", 1.0, key="t/a/warm"):
            break
    # 50 kB, not more: at 30 % loss each way TCP's back-off makes the time to move a
    # large burst vary widely (200 kB once took over 60 s on a loaded machine).
    pa.send(op="publish", key="t/a/map", size=5_000, count=10)
    assert pb.wait_until(lambda: pb.count("sample", key="t/a/map", ok=True) == 10, 90)
    assert pb.count("sample", ok=False) == 0
    star.set_loss("a", 0)
    assert "numgen" not in star.loss_rules("a")


_UDP_RECEIVER = """
import socket, sys
s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
s.bind((sys.argv[1], 9999)); s.settimeout(3.0)
print("ready", flush=True)
n = 0
try:
    while True:
        data = s.recv(100)
        if data == b"end":
            break
        n += 1
except socket.timeout:
    pass
print(n)
"""
_UDP_SENDER = """
import socket, sys, threading
s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
for i in range(2000):
    s.sendto(b"x", (sys.argv[1], 9999))
    if i % 100 == 0:   # pacing: bursts of 100 datagrams
        threading.Event().wait(0.01)
for _ in range(50):
    s.sendto(b"end", (sys.argv[1], 9999))
"""


def test_rate_shaping_installs_and_clears_tbf(star: NetLab) -> None:
    star.set_rate("a", "1mbit")
    assert "tbf" in star.exec("a", ["tc", "qdisc", "show", "dev", "eth0"]).stdout
    star.set_rate("a", None)
    assert "tbf" not in star.exec("a", ["tc", "qdisc", "show", "dev", "eth0"]).stdout
    with pytest.raises(ConfigError, match="tc syntax"):
        star.set_rate("a", "fast")
    with pytest.raises(ConfigError, match="loss"):
        star.set_loss("a", 120)
    with pytest.raises(ConfigError, match="no host"):
        star.partition("zz")


def _chain_delivery(lab: NetLab, b_config: dict[str, Any] | None) -> tuple[bool, bool]:
    """(whether B got A's message, whether C got it), C also waiting for B's own."""
    b = lab.host("b")
    pb = probe(lab, "b", listen=[b.endpoint(7447, 0), b.endpoint(7447, 1)],
               subscribe=["t/a/**"], zconfig=b_config)
    pa = probe(lab, "a", connect=[b.endpoint(7447, 0)], token="t/alive/a")
    pc = probe(lab, "c", connect=[b.endpoint(7447, 1)], subscribe=["t/**"], watch="t/alive/*")
    pb.send(op="publish", key="t/b/map", size=1000, count=1, seq0=99)
    tries_after_b = 0
    for seq in range(30):
        pa.send(op="publish", key="t/a/map", size=1000, count=1, seq0=seq)
        if not pb.wait_event("sample", 0.5, seq=seq):
            continue
        if pc.wait_event("sample", 1.0, key="t/a/map") or tries_after_b == 5:
            break
        tries_after_b += 1
    # B's first message may have gone out before C's subscription reached it: repeat it.
    for k in range(20):
        if pc.wait_event("sample", 1.0, key="t/b/map"):
            break
        pb.send(op="publish", key="t/b/map", size=1000, count=1, seq0=100 + k)
    assert pc.wait_event("sample", 2.0, key="t/b/map"), "C must hear its neighbour B"
    return pb.count("sample", key="t/a/map") > 0, pc.count("sample", key="t/a/map") > 0


def test_chain_peers_do_not_relay_but_a_gateway_does(netns_ok: None) -> None:
    with NetLab.chain(["a", "b", "c"]) as lab:
        assert lab.exec("a", ["ip", "route", "get", lab.host("c").address]).returncode != 0
        assert _chain_delivery(lab, None) == (True, False)
    with NetLab.chain(["a", "b", "c"]) as lab:
        gateway = {"gateway": {"south": [{"filters": [{"interfaces": ["eth1"]}]}]}}
        assert _chain_delivery(lab, gateway) == (True, True)


def test_teardown_on_error_and_stale_cleanup(netns_ok: None) -> None:
    with pytest.raises(RuntimeError, match="boom"), NetLab.star(["a"]) as lab:
        names = [h.netns for h in lab.hosts.values()]
        assert set(names) <= set(_namespaces())
        raise RuntimeError("boom")
    assert not set(names) & set(_namespaces())
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    stale = f"{PREFIX}-{dead.pid}-dead00-x"
    subprocess.run(["ip", "netns", "add", stale], check=True)
    with NetLab() as live:
        assert stale not in _namespaces()
        assert live._switch in _namespaces()
        assert cleanup_stale() == []
    with pytest.raises(ConfigError, match="host name"):
        NetLab.star(["Bad_Name"])


def test_one_link_of_a_two_link_host_is_shaped_dropped_counted_and_cut(netns_ok: None
                                                                       ) -> None:
    with NetLab() as lab:
        for seg in ("lan", "wan"):
            lab.add_segment(seg)
        lab.add_host("r", ["lan", "wan"])
        lab.add_host("a", ["lan"])
        lab.add_host("b", ["wan"])
        assert lab.device("r", "wan") == "eth1"
        with pytest.raises(ConfigError):
            lab.device("a", "wan")
        lab.set_rate("r", "1mbit", segment="wan")
        qdiscs = {d: lab.exec("r", ["tc", "qdisc", "show", "dev", d]).stdout
                  for d in ("eth0", "eth1")}
        assert "tbf" in qdiscs["eth1"] and "tbf" not in qdiscs["eth0"]
        lab.set_loss("r", 10, "both", segment="wan")
        rules = lab.loss_rules("r")
        assert '"r-1"' in rules and '"eth1"' in rules
        assert '"r-0"' not in rules and '"eth0"' not in rules
        before = lab.link_bytes("r", "wan")
        target = lab.host("r").addresses[1]
        # one datagram first, until the address is resolved (the neighbour table says
        # so, 5 s at most), then 20 spaced below the shaped rate (pacing, not a wait)
        send = ("import socket, threading, time; "
                "s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM); "
                f"s.sendto(b'x', ('{target}', 9)); end = time.monotonic() + 5; "
                f"[threading.Event().wait(0.01) for _ in iter(lambda: '{target} ' in "
                "open('/proc/net/arp').read() or time.monotonic() > end, True)]; "
                f"[(s.sendto(b'x' * 1000, ('{target}', 9)), threading.Event().wait(0.02)) "
                "for _ in range(20)]")
        lab.exec("b", [sys.executable, "-c", send])
        after = lab.link_bytes("r", "wan")
        # 20 datagrams of 1000 B towards r; the 10 % loss drops a few
        assert after["rx_packets"] - before["rx_packets"] >= 10
        assert after["rx_bytes"] - before["rx_bytes"] >= 10 * 1000
        assert lab.link_bytes("r", "lan")["rx_bytes"] < 10 * 1000
        lab.partition("r", "wan")
        links = lab.exec("r", ["ip", "-o", "link", "show"]).stdout
        assert "eth1" in links and any("eth0" in ln and "state UP" in ln
                                       for ln in links.splitlines())
        assert not any("eth1" in ln and "state UP" in ln for ln in links.splitlines())
        lab.heal("r", "wan")
        assert "state UP" in lab.exec("r", ["ip", "-o", "link", "show", "eth1"]).stdout
