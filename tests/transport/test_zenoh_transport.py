"""ZenohTransport over real Zenoh sessions on loopback (explicit endpoints, no multicast)."""

from __future__ import annotations

import datetime
import ipaddress
import signal
import socket
import subprocess
import threading
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from mrgs.errors import TransportError
from mrgs.transport import (
    Congestion,
    Inbox,
    QoS,
    Query,
    Sample,
    TeamKeys,
    TlsOptions,
    ZenohOptions,
    ZenohTransport,
)
from mrgs.transport.probe import ProbeClient, probe_argv

KEYS = TeamKeys("t")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def eventually(check: Callable[[], bool], timeout: float = 10.0) -> bool:
    """Poll ``check`` (waiting on an event between polls) until true or ``timeout``."""
    tick = threading.Event()
    deadline = timeout / 0.05
    for _ in range(int(deadline)):
        if check():
            return True
        tick.wait(0.05)
    return check()


def options(**kw: object) -> ZenohOptions:
    return ZenohOptions(multicast_scouting=False, gossip_scouting=False, **kw)  # type: ignore[arg-type]


@pytest.fixture
def pair() -> Iterator[tuple[ZenohTransport, ZenohTransport]]:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    a = ZenohTransport(options(listen=(endpoint,)))
    b = ZenohTransport(options(connect=(endpoint,)))
    try:
        assert eventually(lambda: bool(a.peers()) and bool(b.peers()))
        yield a, b
    finally:
        b.close()
        a.close()


def publish_until(sender: ZenohTransport, key: str, payload: bytes, got: threading.Event,
                  qos: QoS | None = None) -> bool:
    """Publish until the receiver saw one (declarations take a moment to propagate)."""
    return eventually(lambda: (sender.publish(key, payload, qos=qos), got.is_set())[1])


def test_publish_subscribe_large_block_message(pair: tuple[ZenohTransport, ZenohTransport]
                                               ) -> None:
    a, b = pair
    inbox: Inbox[Sample] = Inbox(64)
    got = threading.Event()
    b.subscribe(KEYS.all("map"), lambda s: (inbox.put(s), got.set()))
    assert publish_until(a, KEYS.map("a"), b"hello", got)
    big = bytes(range(256)) * 4096
    a.publish(KEYS.map("a"), big, qos=QoS(congestion=Congestion.BLOCK))
    received: list[Sample] = []

    def drained_big() -> bool:
        received.extend(inbox.drain())
        return any(s.payload == big for s in received)

    assert eventually(drained_big)
    snap = b.stats.snapshot()
    assert snap.received_by_channel["map"] >= len(big) + 5
    assert a.stats.snapshot().sent_by_channel["map"] >= len(big) + 5
    assert a.session_id in b.peers()


def test_queryable_and_get(pair: tuple[ZenohTransport, ZenohTransport]) -> None:
    a, b = pair
    asked: list[Query] = []

    def answer(query: Query) -> list[tuple[str, bytes]]:
        asked.append(query)
        return [(f"{KEYS.map('a')}/tile/{i}", bytes([i]) * 10) for i in range(3)]

    a.declare_queryable(KEYS.map_query("a"), answer)
    replies: list[tuple[str, bytes]] = []

    def ask() -> bool:
        replies[:] = [(r.key, r.payload)
                      for r in b.get(KEYS.map_query("a"), b"since=2", timeout=1)]
        return bool(replies)

    assert eventually(ask)
    assert sorted(replies) == [(f"mrgs/t/a/map/tile/{i}", bytes([i]) * 10) for i in range(3)]
    assert asked[-1] == Query("mrgs/t/a/map/**", b"since=2")
    assert a.stats.snapshot().bytes_sent >= 30


def test_liveliness_history_join_and_leave_on_close() -> None:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    with ZenohTransport(options(listen=(endpoint,))) as watcher:
        joined, left = threading.Event(), threading.Event()
        robot = ZenohTransport(options(connect=(endpoint,)))
        robot.declare_token(KEYS.alive("r1"))
        assert eventually(lambda: bool(watcher.peers()))
        keys: list[str] = []
        watcher.subscribe_liveliness(KEYS.all_alive(),
                                     lambda k: (keys.append(k), joined.set()),
                                     lambda k: (keys.append("-" + k), left.set()))
        assert joined.wait(10)
        robot.close()
        robot.close()
        assert left.wait(10)
        assert keys == ["mrgs/t/alive/r1", "-mrgs/t/alive/r1"]
        with pytest.raises(TransportError, match="closed"):
            robot.publish(KEYS.map("r1"), b"x")


def test_kill_9_of_a_peer_process_is_reported_as_leave() -> None:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    with ZenohTransport(options(listen=(endpoint,))) as watcher:
        joined, left = threading.Event(), threading.Event()
        watcher.subscribe_liveliness(KEYS.all_alive(), lambda k: joined.set(),
                                     lambda k: left.set())
        process = subprocess.Popen(
            probe_argv(connect=[endpoint], token=KEYS.alive("r9"), lease_ms=1000),
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
        client = ProbeClient(process)
        try:
            assert client.wait_event("ready", 20) is not None
            assert joined.wait(10)
            process.send_signal(signal.SIGKILL)
            process.wait(10)
            assert left.wait(10)
        finally:
            client.close()


def test_busy_listen_port_is_a_transport_error() -> None:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    with ZenohTransport(options(listen=(endpoint,))), \
            pytest.raises(TransportError, match="cannot open zenoh session"):
        ZenohTransport(options(listen=(endpoint,)))


def test_user_password_auth(tmp_path: Path) -> None:
    users = tmp_path / "users.txt"
    users.write_text("robot:right\n")
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    with ZenohTransport(options(listen=(endpoint,), user="robot", password="right",
                                auth_dictionary=users)) as server, \
            ZenohTransport(options(connect=(endpoint,), user="robot", password="wrong")) as bad, \
            ZenohTransport(options(connect=(endpoint,), user="robot", password="right")) as ok:
        assert eventually(lambda: server.session_id in ok.peers())
        assert bad.peers() == []
        assert server.peers() == [ok.session_id]


def _certificates(tmp_path: Path) -> tuple[Path, Path, Path]:
    """A self-signed CA and a server certificate it signed for 127.0.0.1 / localhost."""
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes, serialization
    from cryptography.hazmat.primitives.asymmetric import ec
    from cryptography.x509.oid import NameOID

    now = datetime.datetime.now(datetime.UTC)

    def build(subject: str, issuer: str, public: ec.EllipticCurvePublicKey,
              signer: ec.EllipticCurvePrivateKey, ca: bool) -> x509.Certificate:
        builder = (x509.CertificateBuilder()
                   .subject_name(x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, subject)]))
                   .issuer_name(x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, issuer)]))
                   .public_key(public).serial_number(x509.random_serial_number())
                   .not_valid_before(now - datetime.timedelta(days=1))
                   .not_valid_after(now + datetime.timedelta(days=1))
                   .add_extension(x509.BasicConstraints(ca=ca, path_length=None), critical=True))
        if not ca:
            builder = builder.add_extension(x509.SubjectAlternativeName(
                [x509.DNSName("localhost"), x509.IPAddress(ipaddress.ip_address("127.0.0.1"))]),
                critical=False)
        return builder.sign(signer, hashes.SHA256())

    ca_key, key = ec.generate_private_key(ec.SECP256R1()), ec.generate_private_key(ec.SECP256R1())
    ca = build("mrgs-test-ca", "mrgs-test-ca", ca_key.public_key(), ca_key, True)
    cert = build("localhost", "mrgs-test-ca", key.public_key(), ca_key, False)
    paths = tmp_path / "ca.pem", tmp_path / "cert.pem", tmp_path / "key.pem"
    paths[0].write_bytes(ca.public_bytes(serialization.Encoding.PEM))
    paths[1].write_bytes(cert.public_bytes(serialization.Encoding.PEM))
    paths[2].write_bytes(key.private_bytes(serialization.Encoding.PEM,
                                           serialization.PrivateFormat.PKCS8,
                                           serialization.NoEncryption()))
    return paths


def test_tls_session_with_a_self_signed_certificate(tmp_path: Path) -> None:
    ca, cert, key = _certificates(tmp_path)
    endpoint = f"tls/localhost:{free_port()}"
    server_tls = TlsOptions(listen_certificate=cert, listen_private_key=key)
    client_tls = TlsOptions(root_ca_certificate=ca)
    with ZenohTransport(options(listen=(endpoint,), tls=server_tls)) as server, \
            ZenohTransport(options(connect=(endpoint,), tls=client_tls)) as client:
        got = threading.Event()
        server.subscribe(KEYS.all("pose"), lambda s: got.set())
        assert eventually(lambda: bool(client.peers()))
        assert publish_until(client, KEYS.pose("c"), b"over tls", got)
