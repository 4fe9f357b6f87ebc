"""Zenoh session options and their translation into a ``zenoh.Config``.

:func:`config_entries` is the single place that knows Zenoh's configuration keys;
it returns ``{path: value}`` pairs that :func:`build_config` inserts with
``Config.insert_json5`` (so tests can check the produced config without a session).
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from mrgs.errors import ConfigError

__all__ = ["TlsOptions", "ZenohOptions", "build_config", "config_entries", "parse_endpoint"]

_PROTOCOLS = ("tcp", "udp", "tls", "quic", "ws", "unixsock-stream")


def parse_endpoint(endpoint: str) -> tuple[str, str]:
    """Split a Zenoh endpoint ``proto/address`` (e.g. ``tcp/127.0.0.1:7447``).

    Raises:
        ConfigError: the endpoint lacks a known protocol or an address.
    """
    proto, sep, address = endpoint.partition("/")
    if not sep or not address or proto not in _PROTOCOLS:
        raise ConfigError(
            f"bad Zenoh endpoint {endpoint!r}: expected PROTO/ADDRESS with PROTO in "
            f"{', '.join(_PROTOCOLS)}, e.g. tcp/127.0.0.1:7447"
        )
    if proto != "unixsock-stream":
        host, colon, port = address.split("#", 1)[0].split("?", 1)[0].rpartition(":")
        if not colon or not host or not port.isdigit() or int(port) > 65535:
            raise ConfigError(f"bad Zenoh endpoint {endpoint!r}: the address must end in "
                              ":PORT with PORT 0-65535, e.g. tcp/127.0.0.1:7447")
    return proto, address


@dataclass(frozen=True)
class TlsOptions:
    """TLS material for ``tls/...`` endpoints (PEM files), passed through to Zenoh.

    Attributes:
        root_ca_certificate: CA that signed the peers' certificates (to verify them).
        listen_certificate: This peer's certificate, served on ``tls`` listeners.
        listen_private_key: Its private key.
        connect_certificate: Client certificate for mutual TLS.
        connect_private_key: Its private key.
        enable_mtls: Require and verify client certificates.
        verify_name_on_connect: Check the server name against its certificate.
    """

    root_ca_certificate: Path | None = None
    listen_certificate: Path | None = None
    listen_private_key: Path | None = None
    connect_certificate: Path | None = None
    connect_private_key: Path | None = None
    enable_mtls: bool = False
    verify_name_on_connect: bool = True


@dataclass(frozen=True)
class ZenohOptions:
    """How one robot's Zenoh session joins the network.

    Attributes:
        mode: ``peer`` (default, no infrastructure), ``client`` or ``router``.
        listen: Endpoints to listen on, e.g. ``("tcp/0.0.0.0:7447",)``; empty means
            Zenoh's default for the mode (peers: a random TCP port on every interface).
        connect: Endpoints to connect to (retried in the background until they answer).
        multicast_scouting: Discover peers by UDP multicast on the local network.
        gossip_scouting: Learn peers' locators from the peers already connected.
        lease_ms: Transport lease: a peer silent for this long is declared gone, which
            makes its liveliness tokens leave (crash and partition detection).
        keep_alive: Keep-alive messages sent per lease.
        block_timeout_ms: How long one ``BLOCK`` publication may wait for a full queue
            before Zenoh closes that link (``congestion_control/block/
            wait_before_close``; ``None`` keeps Zenoh's 5 s). While it waits, the
            publisher, and its session's view of that peer, are stuck: a partitioned
            peer is noticed by a blocked publisher only after this timeout, not after
            the lease. mrgs uses 10 s, the default lease.
        tcp_send_buffer: ``SO_SNDBUF`` of TCP links in bytes (``None``: the kernel's
            autotuning). mrgs uses 64 KiB: with autotuning, seconds of data pile up
            in the kernel on a slow link, a ``BLOCK`` publication then waits past
            ``block_timeout_ms`` and Zenoh drops the link with the maps queued on it
            (``mrgs bench transport``: 1-2 of 3 500 KB maps after a burst).
        shared_memory: Let co-located sessions exchange payloads through shared memory.
            Off by default: it would bypass link shaping and byte accounting on one host.
        user: User name for Zenoh's user/password authentication.
        password: Its password.
        auth_dictionary: File of ``user:password`` lines that listeners accept.
        tls: TLS material for ``tls/`` endpoints.
        region_name: This node's Zenoh region name (Zenoh >= 1.9 hierarchical routing).
        gateway_south: Zenoh ``gateway.south`` entries, each ``{"filters": [...]}`` with
            filters on ``interfaces``, ``modes``, ``zids``, ``region_names``, ``negated``.
            A node whose neighbours match different south regions relays between them:
            that is how a chain A-B-C works, since Zenoh peers do not relay otherwise.
        extra: Further ``{config path: value}`` pairs inserted last, verbatim.
    """

    mode: Literal["peer", "client", "router"] = "peer"
    listen: tuple[str, ...] = ()
    connect: tuple[str, ...] = ()
    multicast_scouting: bool = True
    gossip_scouting: bool = True
    lease_ms: int = 10_000
    keep_alive: int = 4
    block_timeout_ms: int | None = 10_000
    tcp_send_buffer: int | None = 65_536
    shared_memory: bool = False
    user: str | None = None
    password: str | None = None
    auth_dictionary: Path | None = None
    tls: TlsOptions | None = None
    region_name: str | None = None
    gateway_south: tuple[Mapping[str, Any], ...] = ()
    extra: Mapping[str, Any] = field(default_factory=dict)


def config_entries(options: ZenohOptions) -> dict[str, Any]:
    """The Zenoh config ``{path: value}`` pairs for ``options``.

    Raises:
        ConfigError: an endpoint is malformed, an option out of range, or auth half given.
    """
    if options.mode not in ("peer", "client", "router"):
        raise ConfigError(f"zenoh mode must be peer, client or router, got {options.mode!r}")
    for endpoint in (*options.listen, *options.connect):
        parse_endpoint(endpoint)
    if options.lease_ms < 100:
        raise ConfigError(f"zenoh lease_ms must be at least 100, got {options.lease_ms}")
    if options.keep_alive < 1:
        raise ConfigError(f"zenoh keep_alive must be at least 1, got {options.keep_alive}")
    if (options.user is None) != (options.password is None):
        raise ConfigError("zenoh user/password authentication needs both user and password")
    entries: dict[str, Any] = {
        "mode": options.mode,
        "connect/endpoints": list(options.connect),
        "scouting/multicast/enabled": options.multicast_scouting,
        "scouting/gossip/enabled": options.gossip_scouting,
        "transport/link/tx/lease": options.lease_ms,
        "transport/link/tx/keep_alive": options.keep_alive,
        "transport/shared_memory/enabled": options.shared_memory,
    }
    if options.listen:
        entries["listen/endpoints"] = list(options.listen)
    if options.tcp_send_buffer is not None:
        if options.tcp_send_buffer < 4096:
            raise ConfigError(
                f"zenoh tcp_send_buffer must be >= 4096 bytes, got {options.tcp_send_buffer}")
        entries["transport/link/tcp/so_sndbuf"] = options.tcp_send_buffer
    if options.block_timeout_ms is not None:
        if options.block_timeout_ms < 1:
            raise ConfigError(
                f"zenoh block_timeout_ms must be >= 1, got {options.block_timeout_ms}")
        entries["transport/link/tx/queue/congestion_control/block/wait_before_close"] = (
            1000 * options.block_timeout_ms)
    if options.user is not None:
        entries["transport/auth/usrpwd/user"] = options.user
        entries["transport/auth/usrpwd/password"] = options.password
    if options.auth_dictionary is not None:
        if not Path(options.auth_dictionary).is_file():
            raise ConfigError(f"zenoh auth dictionary {options.auth_dictionary} is not a file")
        entries["transport/auth/usrpwd/dictionary_file"] = str(options.auth_dictionary)
    if options.tls is not None:
        entries.update(_tls_entries(options.tls))
    if options.region_name is not None:
        entries["region_name"] = options.region_name
    if options.gateway_south:
        entries["gateway"] = {"south": [dict(entry) for entry in options.gateway_south]}
    entries.update(options.extra)
    return entries


def _tls_entries(tls: TlsOptions) -> dict[str, Any]:
    entries: dict[str, Any] = {
        "transport/link/tls/enable_mtls": tls.enable_mtls,
        "transport/link/tls/verify_name_on_connect": tls.verify_name_on_connect,
    }
    for name in ("root_ca_certificate", "listen_certificate", "listen_private_key",
                 "connect_certificate", "connect_private_key"):
        path = getattr(tls, name)
        if path is None:
            continue
        if not Path(path).is_file():
            raise ConfigError(f"zenoh TLS {name} {path} is not a file")
        entries[f"transport/link/tls/{name}"] = str(path)
    if (tls.listen_certificate is None) != (tls.listen_private_key is None):
        raise ConfigError("zenoh TLS listen_certificate and listen_private_key go together")
    if tls.enable_mtls and tls.connect_certificate is None:
        raise ConfigError("zenoh mutual TLS needs connect_certificate and connect_private_key")
    return entries


def build_config(options: ZenohOptions) -> Any:
    """A ``zenoh.Config`` for ``options``.

    Raises:
        ConfigError: as :func:`config_entries`, or Zenoh rejected a value.
    """
    import zenoh

    config = zenoh.Config()
    for path, value in config_entries(options).items():
        try:
            config.insert_json5(path, json.dumps(value))
        except zenoh.ZError as exc:
            raise ConfigError(f"zenoh rejected config {path} = {value!r}: {exc}") from exc
    return config
