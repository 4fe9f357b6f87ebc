"""Start, watch and stop a team of ``mrgs robot`` processes, and make them end with us.

Launcher side, :class:`TeamLauncher` (used by ``mrgs mission`` and ``mrgs bench
faults``): writes team key files, builds each robot's command line
(:func:`robot_argv`), spawns it on this machine or through a ``runner`` (for example
inside a network namespace), reads its ``status.json``, tells which robots died, and
stops them all: SIGTERM, a grace period, then SIGKILL.

A robot also ends on its own when its launcher process dies, however it dies (even
``kill -9``), by two independent means:

* the **lifeline**: a robot's stdin is the read end of a pipe whose write end only the
  launcher holds. The kernel closes it when the launcher process ends; the robot's
  watcher thread reads end-of-file and stops the robot as SIGTERM would. This holds
  through ``ip netns exec`` and on any POSIX system.
* the Linux **parent-death signal** (``prctl(PR_SET_PDEATHSIG, ...)``), which the robot
  sets on itself at start: :data:`PARENT_DEATH_SIGNAL`, which it handles as a stop that
  says why. The kernel sends it when the *thread* that forked the robot ends, not the
  process, so every robot is forked by one launcher thread that lives as long as the
  process (:class:`_Spawner`), never by the caller's thread, which may be short-lived.

Robot side: :func:`watch_parent` arms both; :class:`StopSignals` turns SIGTERM, SIGINT
and SIGHUP into one stop request (``mrgs robot``, ``mrgs dashboard``, ``mrgs mission``).
"""

from __future__ import annotations

import contextlib
import logging
import os
import secrets
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Sequence
from concurrent.futures import Future
from dataclasses import dataclass
from pathlib import Path
from queue import SimpleQueue
from types import FrameType, TracebackType
from typing import IO, Any, Self

from mrgs.errors import DataError
from mrgs.status import RobotStatus

__all__ = [
    "LIFELINE_ENV",
    "PARENT_DEATH_SIGNAL",
    "STOP_SIGNALS",
    "RobotSpec",
    "Runner",
    "StopSignals",
    "TeamLauncher",
    "end_within",
    "robot_argv",
    "watch_parent",
    "write_key",
]

log = logging.getLogger(__name__)

#: Environment variable naming the launcher's pid; set, the robot's stdin is its lifeline.
LIFELINE_ENV = "MRGS_LIFELINE"
STOP_SIGNALS = (signal.SIGTERM, signal.SIGINT, signal.SIGHUP)
#: The parent-death signal of a robot whose stop signals are handled (a stop, with reason).
PARENT_DEATH_SIGNAL = signal.SIGUSR2
_PR_SET_PDEATHSIG = 1

#: Starts a process: ``runner(argv, **popen_kwargs)`` (default :class:`subprocess.Popen`).
Runner = Callable[..., "subprocess.Popen[bytes]"]


def write_key(path: Path) -> Path:
    """Write a fresh random team key (64 hex characters) readable by the owner only."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(secrets.token_hex(32).encode())
    os.chmod(path, 0o600)
    return path


@dataclass(frozen=True)
class RobotSpec:
    """One robot process: what :func:`robot_argv` turns into a command line.

    ``out`` is its ``--out`` (status, complete map, local maps), ``source`` its
    ``--source`` (``None`` for a central robot); ``extra`` arguments come last.
    """

    robot_id: str
    out: Path
    key_file: Path
    mode: str = "distributed"
    source: str | None = None
    listen: Sequence[str] = ()
    connect: Sequence[str] = ()
    speed: float = 1.0
    extra: Sequence[str] = ()
    verbose: bool = False


def robot_argv(team: str, spec: RobotSpec) -> list[str]:
    """The ``mrgs robot`` command line of one robot (multicast scouting off)."""
    argv = [sys.executable, "-m", "mrgs", *(["-v"] if spec.verbose else []), "robot",
            "--robot-id", spec.robot_id, "--team", team, "--team-key-file",
            str(spec.key_file), "--mode", spec.mode, "--out", str(spec.out),
            "--no-multicast", "--speed", str(spec.speed)]
    for ep in spec.listen:
        argv += ["--listen", ep]
    for ep in spec.connect:
        argv += ["--connect", ep]
    if spec.source is not None:
        argv += ["--source", spec.source]
    return argv + list(spec.extra)


class _Spawner:
    """One daemon thread, alive as long as the process, that forks every robot.

    The parent-death signal fires when the forking thread ends; forking here keeps it
    tied to the launcher process, whichever thread asks for a robot.
    """

    def __init__(self) -> None:
        self._jobs: SimpleQueue[tuple[Callable[[], Any], Future[Any]]] = SimpleQueue()
        self._lock = threading.Lock()
        self._thread: threading.Thread | None = None

    def call(self, fn: Callable[[], Any]) -> Any:
        with self._lock:
            if self._thread is None:
                self._thread = threading.Thread(target=self._run, name="mrgs-spawner",
                                                daemon=True)
                self._thread.start()
        if threading.current_thread() is self._thread:
            return fn()
        done: Future[Any] = Future()
        self._jobs.put((fn, done))
        return done.result()

    def _run(self) -> None:
        while True:
            fn, done = self._jobs.get()
            try:
                done.set_result(fn())
            except BaseException as exc:
                done.set_exception(exc)


_SPAWNER = _Spawner()


class TeamLauncher:
    """Robot processes of one team, each writing to ``<root>/<robot>/``.

    Args:
        root: Folder of the key files and of every robot's ``--out`` and ``robot.log``.
        team: Team name (default: ``<prefix>-<random>``).
        prefix: Prefix of the random team name.
    """

    def __init__(self, root: Path, team: str | None = None, prefix: str = "team") -> None:
        self.root = root
        self.team = team or f"{prefix}-{secrets.token_hex(3)}"
        self.procs: dict[str, subprocess.Popen[bytes]] = {}
        self.argv: dict[str, list[str]] = {}
        self._runners: dict[str, Runner] = {}
        self._logs: list[IO[bytes]] = []

    def key(self, name: str = "team.key") -> Path:
        """A fresh key file ``<root>/<name>`` (see :func:`write_key`)."""
        return write_key(self.root / name)

    def out(self, robot: str) -> Path:
        """The output folder of one robot."""
        return self.root / robot

    def start(self, robot: str, argv: Sequence[str],
              runner: Runner | None = None) -> subprocess.Popen[bytes]:
        """Start one robot process (its log appends to ``<root>/<robot>/robot.log``)."""
        self.argv[robot] = list(argv)
        self._runners[robot] = runner or subprocess.Popen
        return self.restart(robot)

    def restart(self, robot: str) -> subprocess.Popen[bytes]:
        """Start ``robot`` again with its last command line (a new epoch)."""
        self.out(robot).mkdir(parents=True, exist_ok=True)
        log_file = (self.out(robot) / "robot.log").open("ab")
        self._logs.append(log_file)
        env = {**os.environ, LIFELINE_ENV: str(os.getpid())}
        argv, runner = self.argv[robot], self._runners[robot]
        proc: subprocess.Popen[bytes] = _SPAWNER.call(lambda: runner(
            argv, stdout=log_file, stderr=subprocess.STDOUT, stdin=subprocess.PIPE, env=env,
            start_new_session=True))
        self.procs[robot] = proc
        return proc

    def dead(self) -> list[str]:
        """Robots whose process has exited."""
        return [r for r, p in self.procs.items() if p.poll() is not None]

    def kill9(self, robot: str) -> None:
        """``kill -9`` one robot and reap it."""
        proc = self.procs[robot]
        proc.kill()
        proc.wait(10)
        _close_lifeline(proc)

    def status(self, robot: str) -> RobotStatus | None:
        """The latest ``status.json`` of one robot, or ``None``."""
        try:
            return RobotStatus.read(self.out(robot) / "status.json")
        except DataError:
            return None

    def statuses(self, robots: Sequence[str]) -> dict[str, RobotStatus]:
        """The latest status of each named robot that has written one."""
        return {r: st for r in robots if (st := self.status(r)) is not None}

    def log_tail(self, robot: str, n: int = 1500) -> str:
        """The end of one robot's log."""
        try:
            return (self.out(robot) / "robot.log").read_text(errors="replace")[-n:]
        except OSError:
            return "(no log)"

    def terminate(self) -> None:
        """SIGTERM every running robot; do not wait (safe from any thread)."""
        for p in list(self.procs.values()):
            if p.poll() is None:
                with contextlib.suppress(OSError):
                    p.send_signal(signal.SIGTERM)

    def stop(self, timeout: float = 10.0) -> None:
        """SIGTERM every robot, wait up to ``timeout`` s for all, then SIGKILL the rest."""
        self.terminate()
        deadline = time.monotonic() + timeout
        for robot, p in self.procs.items():
            try:
                p.wait(max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                log.warning("robot %s did not stop within %.0f s: killing it", robot, timeout)
                p.kill()
                p.wait(5)
        self.close()

    def close(self) -> None:
        """Close the lifelines and log files (the processes are not waited for)."""
        for p in self.procs.values():
            _close_lifeline(p)
        for f in self._logs:
            f.close()
        self._logs.clear()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.stop()


def _close_lifeline(proc: subprocess.Popen[bytes]) -> None:
    if proc.stdin is not None:
        with contextlib.suppress(OSError):
            proc.stdin.close()


# ---------------------------------------------------------------------- robot side


def _set_parent_death_signal(signum: int) -> bool:
    """``prctl(PR_SET_PDEATHSIG, signum)`` on Linux; False elsewhere or on failure."""
    if not sys.platform.startswith("linux"):
        return False
    import ctypes

    try:
        libc = ctypes.CDLL(None, use_errno=True)
        return int(libc.prctl(_PR_SET_PDEATHSIG, signum, 0, 0, 0)) == 0
    except (OSError, AttributeError):
        return False


def end_within(seconds: float, code: int = 1) -> None:
    """Make sure this process is gone ``seconds`` after now, whatever its shutdown waits on.

    Called on a stop request: a graceful stop takes under 2 s, but one blocked step (a
    join on a stuck thread, a session close, interpreter finalization) must not keep a
    robot alive after its launcher is gone. A daemon thread logs and ends the process
    (``os._exit(code)``) at ``0.9 * seconds``; the real-time timer's SIGALRM, whose default
    action ends the process in the kernel, covers the case where no Python code can run
    any more (finalization). Only for a process of its own (``mrgs robot``): the timer is
    process-wide.
    """
    t0 = time.monotonic()

    def last_word() -> None:
        time.sleep(0.9 * seconds)
        log.error("still stopping %.1f s after the stop request: exiting now",
                  time.monotonic() - t0)
        for handler in logging.getLogger().handlers:
            with contextlib.suppress(Exception):
                handler.flush()
        os._exit(code)

    signal.setitimer(signal.ITIMER_REAL, seconds)
    threading.Thread(target=last_word, name="mrgs-stop-deadline", daemon=True).start()


def watch_parent(signals: StopSignals | None = None) -> bool:
    """Stop this process when the launcher that started it ends; False if not launched.

    Reads (and removes) :data:`LIFELINE_ENV`. Then: the parent-death signal is armed
    (Linux; :data:`PARENT_DEATH_SIGNAL` handled by ``signals``, else SIGTERM), and a daemon
    thread waits for end-of-file on stdin, the lifeline. When the
    launcher ends, ``signals`` gets a stop request that names the reason (without
    ``signals``: SIGTERM to this process, so the same graceful path runs as for ``kill``).
    """
    text = os.environ.pop(LIFELINE_ENV, "")
    if not text.isdigit():
        return False
    parent = int(text)
    reason = f"launcher (pid {parent}) is gone"
    # With ``signals``, a signal of its own, so that the stop can say why it happened.
    death = PARENT_DEATH_SIGNAL if signals is not None and signals.also_on(
        PARENT_DEATH_SIGNAL, reason) else signal.SIGTERM
    if os.getppid() == parent:   # else the launcher is already gone: the pipe tells
        _set_parent_death_signal(death)

    def lifeline() -> None:
        try:
            while os.read(0, 4096):
                pass
        except OSError:
            pass
        if signals is not None:
            signals.request(reason)
        else:
            log.warning("%s: stopping", reason)
            os.kill(os.getpid(), signal.SIGTERM)

    threading.Thread(target=lifeline, name="mrgs-lifeline", daemon=True).start()
    return True


class StopSignals:
    """SIGTERM, SIGINT and SIGHUP as one stop request.

    :meth:`install` on the main thread (elsewhere it does nothing, as Python allows
    handlers only there); :meth:`then` runs a callback on the first signal, at once if
    one already came. :attr:`signum` is the signal that came, if any.

    Python runs signal handlers on the main thread between bytecodes, so a main thread
    busy in one long C call (an alignment, a PNG) would hold a stop back. The C-level
    handler also writes the signal number to a wake-up socket
    (:func:`signal.set_wakeup_fd`), and a watcher thread acts on it at once; callbacks
    therefore run on that thread and must be thread-safe (setting an event, sending a
    signal).
    """

    def __init__(self) -> None:
        self.event = threading.Event()
        self.signum: int | None = None
        self._callbacks: list[Callable[[], None]] = []
        self._previous: dict[int, Any] = {}
        self._lock = threading.RLock()
        self._wakeup: socket.socket | None = None
        self._previous_fd = -1
        self._reasons: dict[int, str] = {}

    @property
    def name(self) -> str | None:
        """``SIGTERM``, ``SIGINT``, ... or ``None``."""
        return None if self.signum is None else signal.Signals(self.signum).name

    def install(self) -> Self:
        """Handle the stop signals (until :meth:`restore`)."""
        if threading.current_thread() is not threading.main_thread():
            return self
        for s in STOP_SIGNALS:
            self._previous[s] = signal.signal(s, self._on_signal)
        reader, self._wakeup = socket.socketpair()
        self._wakeup.setblocking(False)
        self._previous_fd = signal.set_wakeup_fd(self._wakeup.fileno(),
                                                 warn_on_full_buffer=False)
        threading.Thread(target=self._watch, args=(reader,), name="mrgs-signals",
                         daemon=True).start()
        return self

    def also_on(self, signum: int, reason: str) -> bool:
        """Stop on ``signum`` too, logging ``reason``; False off the main thread."""
        if threading.current_thread() is not threading.main_thread():
            return False
        self._reasons[signum] = reason
        self._previous[signum] = signal.signal(signum, self._on_signal)
        return True

    def then(self, callback: Callable[[], None]) -> None:
        """Call ``callback`` on the first stop signal (now, if it already came)."""
        with self._lock:
            self._callbacks.append(callback)
            came = self.event.is_set()
        if came:
            callback()

    def _watch(self, reader: socket.socket) -> None:
        with reader:
            while data := reader.recv(64):
                for signum in data:
                    if signum in STOP_SIGNALS or signum in self._reasons:
                        self._stop(signum)

    def _on_signal(self, signum: int, frame: FrameType | None) -> None:
        self._stop(signum)

    def request(self, reason: str) -> None:
        """A stop that is not a signal (the launcher's lifeline); ``reason`` is logged."""
        self._stop(None, reason)

    def _stop(self, signum: int | None, reason: str | None = None) -> None:
        with self._lock:
            if self.event.is_set():
                return
            self.signum = signum
            self.event.set()
            callbacks = list(self._callbacks)
        reason = reason or (None if signum is None else self._reasons.get(signum))
        if reason is not None:
            log.warning("%s: stopping", reason)
        else:
            log.info("%s: stopping", self.name)
        for callback in callbacks:
            callback()

    def restore(self) -> None:
        """Put the previous handlers back."""
        if self._wakeup is not None:
            signal.set_wakeup_fd(self._previous_fd)
            self._wakeup.close()   # the watcher reads end-of-file and ends
            self._wakeup = None
        for s, handler in self._previous.items():
            signal.signal(s, handler)
        self._previous.clear()

    def __enter__(self) -> Self:
        return self.install()

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.restore()
