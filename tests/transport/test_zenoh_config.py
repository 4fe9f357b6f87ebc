"""ZenohOptions -> zenoh.Config: every option lands at the right path."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from mrgs.errors import ConfigError
from mrgs.transport import TlsOptions, ZenohOptions, build_config, config_entries
from mrgs.transport.zenoh_config import parse_endpoint


def _get(config: object, path: str) -> object:
    return json.loads(config.get_json(path))  # type: ignore[attr-defined]


def test_defaults_are_peer_mode_without_shared_memory() -> None:
    config = build_config(ZenohOptions())
    assert _get(config, "mode") == "peer"
    assert _get(config, "scouting/multicast/enabled") is True
    assert _get(config, "transport/shared_memory/enabled") is False
    assert _get(config, "transport/link/tx/lease") == 10_000
    path = "transport/link/tx/queue/congestion_control/block/wait_before_close"
    assert _get(config, path) == 10_000_000
    assert _get(build_config(ZenohOptions(block_timeout_ms=None)), path) == 5_000_000
    assert _get(config, "transport/link/tcp/so_sndbuf") == 65_536
    with pytest.raises(ConfigError, match="tcp_send_buffer"):
        config_entries(ZenohOptions(tcp_send_buffer=100))


def test_endpoints_scouting_lease_and_region() -> None:
    options = ZenohOptions(
        mode="router", listen=("tcp/127.0.0.1:7447",), connect=("tcp/10.77.0.2:7447",),
        multicast_scouting=False, gossip_scouting=False, lease_ms=1500, keep_alive=3,
        region_name="north",
        gateway_south=({"filters": [{"interfaces": ["eth1"]}]},),
        extra={"transport/link/tx/batch_size": 8192},
    )
    config = build_config(options)
    assert _get(config, "mode") == "router"
    assert _get(config, "listen/endpoints") in (["tcp/127.0.0.1:7447"],
                                               {"router": ["tcp/127.0.0.1:7447"],
                                                "peer": ["tcp/127.0.0.1:7447"],
                                                "client": ["tcp/127.0.0.1:7447"]})
    assert _get(config, "connect/endpoints") == ["tcp/10.77.0.2:7447"]
    assert _get(config, "scouting/multicast/enabled") is False
    assert _get(config, "scouting/gossip/enabled") is False
    assert _get(config, "transport/link/tx/lease") == 1500
    assert _get(config, "transport/link/tx/keep_alive") == 3
    assert _get(config, "transport/link/tx/batch_size") == 8192
    assert _get(config, "region_name") == "north"
    gateway = _get(config, "gateway")
    assert isinstance(gateway, dict)
    assert gateway["south"][0]["filters"][0]["interfaces"] == ["eth1"]


def test_user_password_and_dictionary(tmp_path: Path) -> None:
    users = tmp_path / "users.txt"
    users.write_text("robot:secret\n")
    config = build_config(ZenohOptions(user="robot", password="secret", auth_dictionary=users))
    assert _get(config, "transport/auth/usrpwd/user") == "robot"
    assert _get(config, "transport/auth/usrpwd/dictionary_file") == str(users)
    with pytest.raises(ConfigError, match="both user and password"):
        config_entries(ZenohOptions(user="robot"))
    with pytest.raises(ConfigError, match="not a file"):
        config_entries(ZenohOptions(auth_dictionary=tmp_path / "missing.txt"))


def test_tls_paths(tmp_path: Path) -> None:
    files = {}
    for name in ("ca.pem", "cert.pem", "key.pem"):
        files[name] = tmp_path / name
        files[name].write_text("pem")
    tls = TlsOptions(root_ca_certificate=files["ca.pem"], listen_certificate=files["cert.pem"],
                     listen_private_key=files["key.pem"], verify_name_on_connect=False)
    config = build_config(ZenohOptions(listen=("tls/127.0.0.1:0",), tls=tls))
    assert _get(config, "transport/link/tls/root_ca_certificate") == str(files["ca.pem"])
    assert _get(config, "transport/link/tls/listen_certificate") == str(files["cert.pem"])
    assert _get(config, "transport/link/tls/listen_private_key") == str(files["key.pem"])
    assert _get(config, "transport/link/tls/verify_name_on_connect") is False
    with pytest.raises(ConfigError, match="go together"):
        config_entries(ZenohOptions(tls=TlsOptions(listen_certificate=files["cert.pem"])))
    with pytest.raises(ConfigError, match="mutual TLS"):
        config_entries(ZenohOptions(tls=TlsOptions(enable_mtls=True)))
    with pytest.raises(ConfigError, match="not a file"):
        config_entries(ZenohOptions(tls=TlsOptions(root_ca_certificate=tmp_path / "none")))


@pytest.mark.parametrize("endpoint", ["127.0.0.1:7447", "foo/1.2.3.4:1", "tcp/", "tcp",
                                      "tcp/1.2.3.4:x", "tcp/1.2.3.4", "udp/1.2.3.4:70000",
                                      "tcp/:7447"])
def test_bad_endpoints(endpoint: str) -> None:
    with pytest.raises(ConfigError, match="bad Zenoh endpoint"):
        parse_endpoint(endpoint)
    with pytest.raises(ConfigError, match="bad Zenoh endpoint"):
        config_entries(ZenohOptions(connect=(endpoint,)))


@pytest.mark.parametrize("endpoint", ["tcp/127.0.0.1:7447", "tcp/[::1]:0", "udp/10.0.0.1:7447",
                                      "tcp/10.0.0.1:7447#iface=eth0", "unixsock-stream//tmp/z"])
def test_good_endpoints(endpoint: str) -> None:
    assert parse_endpoint(endpoint)[0] == endpoint.split("/", 1)[0]


def test_block_timeout_in_microseconds() -> None:
    config = build_config(ZenohOptions(block_timeout_ms=1500))
    path = "transport/link/tx/queue/congestion_control/block/wait_before_close"
    assert _get(config, path) == 1_500_000
    with pytest.raises(ConfigError, match="block_timeout_ms"):
        config_entries(ZenohOptions(block_timeout_ms=0))


def test_bad_numbers_and_mode() -> None:
    with pytest.raises(ConfigError, match="lease_ms"):
        config_entries(ZenohOptions(lease_ms=10))
    with pytest.raises(ConfigError, match="keep_alive"):
        config_entries(ZenohOptions(keep_alive=0))
    with pytest.raises(ConfigError, match="mode"):
        config_entries(ZenohOptions(mode="broker"))  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="rejected"):
        build_config(ZenohOptions(extra={"no/such/key": 1}))
