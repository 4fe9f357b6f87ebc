"""``mrgs router``: a real Zenoh router process that says where it listens, reports what
it holds and stops cleanly on SIGTERM, SIGINT and SIGHUP."""

from __future__ import annotations

import json
import signal
import socket
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from mrgs.transport import ZenohOptions, ZenohTransport

from ..waiting import wait_until

STOP_BOUND = 20.0


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def router(*args: str) -> subprocess.Popen[str]:
    return subprocess.Popen([sys.executable, "-m", "mrgs", "router", *args],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def read_status(path: Path, pred: Any, timeout: float = 30.0) -> dict[str, Any]:
    found: list[dict[str, Any]] = []

    def matched() -> bool:
        try:
            doc: dict[str, Any] = json.loads(path.read_text())
        except (OSError, ValueError):
            return False
        if pred(doc):
            found.append(doc)
        return bool(found)

    assert wait_until(matched, timeout), f"status never matched: {path}"
    return found[0]


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT, signal.SIGHUP],
                         ids=["TERM", "INT", "HUP"])
def test_router_reports_its_peers_and_stops_cleanly(tmp_path: Path, signum: int) -> None:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    status = tmp_path / "status" / "router.json"
    proc = router("--listen", endpoint, "--status", str(status), "--status-interval", "0.2")
    peer = None
    try:
        assert proc.stdout is not None
        first = proc.stdout.readline()
        assert "listening on" in first and endpoint in first, first
        peer = ZenohTransport(ZenohOptions(connect=(endpoint,), multicast_scouting=False))
        doc = read_status(status, lambda d: d["connected"].get("peer") == 1)
        assert doc["sessions"][0]["zid"] == peer.session_id
        assert doc["listen"] == [endpoint] and doc["stopped"] is False
        proc.send_signal(signum)
        out, err = proc.communicate(timeout=STOP_BOUND)
    finally:
        if proc.poll() is None:
            proc.kill()
        if peer is not None:
            peer.close()
    assert proc.returncode == 0, err
    final = json.loads(status.read_text())
    assert final["stopped"] is True and final["reason"] == signal.Signals(signum).name
    assert "stopped" in out


def test_router_ends_after_its_duration(tmp_path: Path) -> None:
    status = tmp_path / "r.json"
    proc = router("--listen", f"tcp/127.0.0.1:{free_port()}", "--duration", "0.5",
                  "--status", str(status))
    _, err = proc.communicate(timeout=STOP_BOUND)
    assert proc.returncode == 0, err
    assert json.loads(status.read_text())["reason"] == "duration"


@pytest.mark.parametrize("args, words", [
    (["--listen", "bogus"], "bad Zenoh endpoint"),
    (["--listen", "tcp/127.0.0.1:1", "--zenoh-config", "mode"], "PATH=JSON"),
])
def test_router_errors_are_one_line(args: list[str], words: str) -> None:
    proc = router(*args, "--duration", "1")
    _, err = proc.communicate(timeout=STOP_BOUND)
    assert proc.returncode == 1
    assert err.count("\n") == 1 and words in err and err.startswith("mrgs router: error:")


def test_a_port_in_use_is_an_error_naming_it() -> None:
    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    first = router("--listen", endpoint)
    try:
        assert first.stdout is not None and "listening" in first.stdout.readline()
        second = router("--listen", endpoint, "--duration", "1")
        _, err = second.communicate(timeout=STOP_BOUND)
        assert second.returncode == 1 and endpoint in err
    finally:
        first.terminate()
        first.communicate(timeout=STOP_BOUND)
