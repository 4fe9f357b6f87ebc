"""The team launcher: key files, command lines, and children that end with their launcher."""

from __future__ import annotations

import os
import signal
import stat
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import pytest

from mrgs.node.launch import (
    LIFELINE_ENV,
    RobotSpec,
    StopSignals,
    TeamLauncher,
    robot_argv,
    write_key,
)

from ..waiting import wait_until

LINUX = sys.platform.startswith("linux")

#: A stand-in robot: arms the parent watch as ``mrgs robot`` does, then waits.
_CHILD = textwrap.dedent("""
    import os, signal, sys, threading
    from mrgs.node import launch
    if sys.argv[1] == "lifeline":      # only the pipe: no parent-death signal
        launch._set_parent_death_signal = lambda signum: False
        launch.watch_parent()
    elif sys.argv[1] == "pdeathsig":   # only the parent-death signal: no pipe watcher
        os.environ.pop(launch.LIFELINE_ENV)
        assert launch._set_parent_death_signal(signal.SIGTERM)
    elif sys.argv[1] == "stop-signals":   # as mrgs robot, but without the pipe watcher
        signals = launch.StopSignals().install()
        signals.then(lambda: os._exit(0))
        class NoThread:
            def __init__(self, *args, **kwargs): pass
            def start(self): pass
        launch.threading.Thread = NoThread
        launch.watch_parent(signals)
    else:
        launch.watch_parent()
    print("ready", flush=True)
    threading.Event().wait(60)   # alive until the test stops it
""")

#: A launcher process that starts one stand-in robot and prints its pid.
_LAUNCHER = textwrap.dedent("""
    import sys, threading
    from pathlib import Path
    from mrgs.node.launch import TeamLauncher
    t = TeamLauncher(Path(sys.argv[1]))
    p = t.start("r1", [sys.executable, "-c", sys.argv[2], sys.argv[3]])
    print(p.pid, flush=True)
    threading.Event().wait(60)   # alive until the test stops it
""")


def _alive(pid: int) -> bool:
    """True while ``pid`` runs (a zombie or a reused pid of another program is not it)."""
    try:
        cmdline = Path(f"/proc/{pid}/cmdline").read_bytes()
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return bool(cmdline) and state != "Z"


def _wait_gone(pid: int, timeout: float) -> bool:
    return wait_until(lambda: not _alive(pid), timeout)


def _wait_ready(log: Path, timeout: float = 60.0) -> None:
    assert wait_until(lambda: "ready" in log.read_text(errors="replace"), timeout), \
        log.read_text(errors="replace")


def test_key_file_is_private_and_random(tmp_path: Path) -> None:
    a = write_key(tmp_path / "k" / "team.key")
    b = write_key(tmp_path / "other.key")
    assert stat.S_IMODE(a.stat().st_mode) == 0o600
    assert len(a.read_bytes()) == 64 and a.read_bytes() != b.read_bytes()


def test_robot_argv() -> None:
    argv = robot_argv("t", RobotSpec("r1", Path("out/r1"), Path("k"), "mapper", "a.bag",
                                     listen=["tcp/127.0.0.1:1"], connect=["tcp/127.0.0.1:2"],
                                     speed=4.0, extra=["--lease", "3"], verbose=True))
    assert argv[:5] == [sys.executable, "-m", "mrgs", "-v", "robot"]
    joined = " ".join(argv[5:])
    for part in ("--robot-id r1", "--team t", "--team-key-file k", "--mode mapper",
                 "--out out/r1", "--no-multicast", "--speed 4.0", "--listen tcp/127.0.0.1:1",
                 "--connect tcp/127.0.0.1:2", "--source a.bag", "--lease 3"):
        assert part in joined


@pytest.mark.skipif(not LINUX, reason="the parent-death signal is Linux only")
def test_spawn_from_a_short_lived_thread_outlives_that_thread(tmp_path: Path) -> None:
    """The parent-death signal follows the forking thread: the launcher forks on its own."""
    launcher = TeamLauncher(tmp_path)
    started: list[subprocess.Popen[bytes]] = []

    def spawn() -> None:   # asks for a robot, waits until it armed its watch, and ends
        started.append(launcher.start("r1", [sys.executable, "-c", _CHILD, "both"]))
        _wait_ready(tmp_path / "r1" / "robot.log")

    thread = threading.Thread(target=spawn)
    thread.start()
    thread.join()
    try:
        # The thread that asked is long gone: the robot must still run a second later.
        with pytest.raises(subprocess.TimeoutExpired):
            started[0].wait(1.0)
    finally:
        launcher.stop(5)
    assert started[0].returncode == -signal.SIGTERM


@pytest.mark.parametrize("means", ["lifeline", "pdeathsig", "both", "stop-signals"])
def test_child_ends_when_its_launcher_is_killed(tmp_path: Path, means: str) -> None:
    if means in ("pdeathsig", "stop-signals") and not LINUX:
        pytest.skip("the parent-death signal is Linux only")
    launcher = subprocess.Popen([sys.executable, "-c", _LAUNCHER, str(tmp_path), _CHILD, means],
                                stdout=subprocess.PIPE)
    try:
        assert launcher.stdout is not None
        child = int(launcher.stdout.readline())
        _wait_ready(tmp_path / "r1" / "robot.log")
        assert _alive(child)
        launcher.kill()
        launcher.wait(10)
        assert _wait_gone(child, 5.0), f"{means}: the child outlived its launcher's kill -9"
    finally:
        launcher.kill()
        launcher.wait(10)
    if means in ("lifeline", "stop-signals"):   # the robot says why it stopped
        assert "is gone: stopping" in (tmp_path / "r1" / "robot.log").read_text()


def test_not_launched_means_no_watch(monkeypatch: pytest.MonkeyPatch) -> None:
    from mrgs.node.launch import watch_parent

    monkeypatch.delenv(LIFELINE_ENV, raising=False)
    assert watch_parent() is False


def test_stop_signals_run_callbacks_once_and_restore() -> None:
    before = signal.getsignal(signal.SIGHUP)
    calls: list[str] = []
    with StopSignals() as signals:
        signals.then(lambda: calls.append("a"))
        os.kill(os.getpid(), signal.SIGHUP)
        assert signals.event.wait(5)
        os.kill(os.getpid(), signal.SIGTERM)   # a second signal: no second stop
        signals.then(lambda: calls.append("late"))   # registered after: runs at once
    assert calls == ["a", "late"]
    assert signals.name == "SIGHUP"
    assert signal.getsignal(signal.SIGHUP) is before


def test_stop_signals_act_while_the_main_thread_is_busy_in_c() -> None:
    """A stop must not wait for the main thread to leave a long C call."""
    import hashlib

    acted: list[tuple[float, bool]] = []
    with StopSignals() as signals:
        signals.then(lambda: acted.append(
            (time.monotonic(), threading.current_thread() is threading.main_thread())))
        threading.Timer(0.2, os.kill, (os.getpid(), signal.SIGTERM)).start()
        hashlib.pbkdf2_hmac("sha256", b"busy", b"salt", 3_000_000)   # C, the GIL released
        busy_until = time.monotonic()
        assert signals.event.wait(10)
    assert acted and acted[0][0] < busy_until and acted[0][1] is False


_STUCK = textwrap.dedent("""
    import logging, re, sys, threading
    from mrgs.node.launch import end_within
    logging.basicConfig(stream=sys.stderr)
    end_within(1.0, code=7)
    if sys.argv[1] == "python":   # a shutdown waiting on a thread that never ends
        threading.Event().wait()
    else:                         # one C call that holds the GIL: no Python thread runs
        re.match(r"(a+)+$", "a" * 64 + "b")
""")


@pytest.mark.parametrize("stuck", ["python", "gil"])
def test_a_stopping_process_ends_by_its_deadline_however_it_is_stuck(stuck: str) -> None:
    # (the regular expression alone would run for 2**64 steps: the timeout is the bound)
    proc = subprocess.run([sys.executable, "-c", _STUCK, stuck], capture_output=True, check=False,
                          timeout=60)
    if stuck == "python":   # the daemon thread's last word, then its exit code
        assert proc.returncode == 7, proc.stderr
        assert b"after the stop request: exiting now" in proc.stderr
    else:                   # the timer's SIGALRM, in the kernel
        assert proc.returncode == -signal.SIGALRM, proc.stderr
