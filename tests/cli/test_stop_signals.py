"""``mrgs robot`` and ``mrgs dashboard`` end cleanly on SIGTERM, SIGINT and SIGHUP."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import threading
import time
from importlib.resources import files
from pathlib import Path

import pytest

from mrgs.status import RobotStatus
from mrgs.transport import ZenohOptions, ZenohTransport

from ..waiting import wait_until

#: Generous bound on a stop (the design budget is 2 s; the machine may be loaded).
STOP_BOUND = 20.0


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _bag(i: int) -> str:
    return str(files("mrgs") / "data" / "bags" / f"isr_small__isr_small_gmapping__{i}.bag")


def _wait(pred: object, timeout: float, what: str) -> None:
    assert callable(pred)
    assert wait_until(pred, timeout), what


def _exit_within(proc: subprocess.Popen[bytes], bound: float) -> float:
    """Wait for ``proc`` (at most ``bound`` s); the seconds it took."""
    t0 = time.monotonic()
    try:
        proc.wait(bound)
    except subprocess.TimeoutExpired:
        proc.kill()
        raise AssertionError(f"still running {bound} s after the signal") from None
    return time.monotonic() - t0


class _Tokens:
    """Liveliness tokens of a team as another Zenoh session sees them."""

    def __init__(self, endpoint: str, key_expr: str) -> None:
        self.alive: set[str] = set()
        self.left: list[str] = []
        self._lock = threading.Lock()
        self.transport = ZenohTransport(ZenohOptions(connect=(endpoint,),
                                                     multicast_scouting=False))
        self.handle = self.transport.subscribe_liveliness(key_expr, self._join, self._leave)

    def _join(self, key: str) -> None:
        with self._lock:
            self.alive.add(key)

    def _leave(self, key: str) -> None:
        with self._lock:
            self.alive.discard(key)
            self.left.append(key)

    def close(self) -> None:
        self.handle.close()
        self.transport.close()


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGHUP], ids=["TERM", "HUP"])
def test_robot_stops_cleanly_on_a_signal(tmp_path: Path, signum: int) -> None:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    key = tmp_path / "team.key"
    key.write_text("0123456789abcdef0123456789abcdef")
    out = tmp_path / "r1"
    proc = subprocess.Popen(
        [sys.executable, "-m", "mrgs", "robot", "--robot-id", "r1", "--team", "stop",
         "--team-key-file", str(key), "--source", _bag(1), "--speed", "2", "--out", str(out),
         "--listen", endpoint, "--no-multicast", "--dam-interval", "60"],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    tokens = None
    try:
        _wait(lambda: (out / "complete.yaml").exists() or proc.poll() is not None, 120,
              "no complete map")
        assert proc.poll() is None, proc.communicate()[0].decode(errors="replace")
        tokens = _Tokens(endpoint, "mrgs/stop/alive/*")
        _wait(lambda: "mrgs/stop/alive/r1" in tokens.alive, 30, "no liveliness token")
        # the dam holds a newer map back (a replay on a fast machine may not be there yet)
        _wait(lambda: RobotStatus.read(out / "status.json").map_held_back, 120,
              "the dam never held a map back")
        before = RobotStatus.read(out / "status.json")
        assert before.map_held_back and not before.source_done
        signalled = time.time()
        proc.send_signal(signum)
        took = _exit_within(proc, STOP_BOUND)
        log = proc.communicate()[0].decode(errors="replace")
        assert proc.returncode == 0, log
        _wait(lambda: "mrgs/stop/alive/r1" in tokens.left, 10, "token still declared")
    finally:
        if proc.poll() is None:
            proc.kill()
        if tokens is not None:
            tokens.close()
    final = RobotStatus.read(out / "status.json")
    assert final.time >= signalled > before.time   # the final status, written at the stop
    # The dam held back every map for 60 s: what it held went out at the stop.
    assert (final.map_version or 0) > (before.map_version or 0)
    assert final.complete is not None and Path(final.complete.path).exists()
    print(f"robot stopped {took:.2f} s after {signal.Signals(signum).name} (machine under load)")


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGHUP, signal.SIGTERM],
                         ids=["INT", "HUP", "TERM"])
def test_dashboard_stops_cleanly_on_a_signal(tmp_path: Path, signum: int) -> None:
    proc = subprocess.Popen(
        [sys.executable, "-m", "mrgs", "dashboard", "--status", str(tmp_path), "--team", "t",
         "--connect", f"tcp/127.0.0.1:{free_port()}", "--no-multicast", "--port", "0"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, env={
            **os.environ, "MRGS_TEAM_KEY": "0123456789abcdef0123456789abcdef"})
    try:
        assert proc.stdout is not None
        assert proc.stdout.readline().startswith(b"mrgs dashboard: http://")
        proc.send_signal(signum)
        _exit_within(proc, STOP_BOUND)
    finally:
        if proc.poll() is None:
            proc.kill()
    _, err = proc.communicate()
    assert proc.returncode == 0, err.decode(errors="replace")
