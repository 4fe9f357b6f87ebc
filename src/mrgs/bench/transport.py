"""``mrgs bench transport``: large messages over a slow link, DROP vs BLOCK vs pacing vs tiles.

Two network-namespace hosts (:class:`~mrgs.netlab.NetLab`) share one segment;
the sender's link is shaped with ``tc tbf`` (``--rate``, both directions). A Zenoh
probe on the sender publishes ``--messages`` messages of each ``--sizes`` size in
each mode; a probe on the receiver checks every payload's CRC. Modes:

- ``drop``: Zenoh's default congestion control, publishing as fast as possible.
- ``block``: ``CongestionControl.BLOCK`` (publish waits for the queue).
- ``drop+pace``: DROP, with the application pacing its bytes at ``--pace`` x rate.
- ``drop+tiles``: DROP, each message split into ``--tile``-byte messages that
  Zenoh does not need to fragment (a map is complete only if all its tiles are).
- ``drop+pace+tiles``: both, pacing every tile.

Needs root (network namespaces). Reports per size and mode: messages intact,
time to the last arrival and goodput.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import subprocess
import time
from dataclasses import asdict, dataclass
from functools import partial
from pathlib import Path
from typing import Any

from mrgs.errors import ConfigError
from mrgs.netlab import NetLab
from mrgs.transport.probe import HEADER, ProbeClient, probe_argv

__all__ = ["MODES", "BenchRow", "parse_rate", "register", "run_bench"]

MODES: tuple[str, ...] = ("drop", "block", "drop+pace", "drop+tiles", "drop+pace+tiles")
_PORT = 7447
_UNITS = {"bit": 1, "kbit": 1e3, "mbit": 1e6, "gbit": 1e9}


def parse_rate(rate: str) -> float:
    """Bits per second of a tc rate such as ``1mbit`` or ``500kbit``."""
    for unit in sorted(_UNITS, key=len, reverse=True):
        if rate.endswith(unit):
            try:
                return float(rate[: -len(unit)]) * _UNITS[unit]
            except ValueError:
                break
    raise ConfigError(f"bad --rate {rate!r}: use tc syntax such as 1mbit or 500kbit")


@dataclass(frozen=True)
class BenchRow:
    """One (size, mode) measurement."""

    size: int
    mode: str
    messages: int
    intact: int
    publish_s: float
    last_arrival_s: float
    goodput_kbit_s: float

    @property
    def intact_pct(self) -> float:
        """Share of messages that arrived whole, in %."""
        return 100.0 * self.intact / self.messages if self.messages else 0.0


def _intact_messages(receiver: ProbeClient, key: str) -> tuple[int, float]:
    """Messages on ``key`` whose every tile arrived intact, and the last arrival time."""
    tiles: dict[int, set[int]] = {}
    need: dict[int, int] = {}
    last = 0.0
    for event in list(receiver.events):
        if event.get("event") != "sample" or event.get("key") != key:
            continue
        last = max(last, float(event["t"]))
        if event.get("ok"):
            tiles.setdefault(int(event["seq"]), set()).add(int(event["tile"]))
            need[int(event["seq"])] = int(event["tiles"])
    return sum(1 for seq, got in tiles.items() if len(got) == need[seq]), last


def _more_than(receiver: ProbeClient, key: str, n: int) -> bool:
    return receiver.count("sample", key=key) > n


def _run_one(sender: ProbeClient, receiver: ProbeClient, *, key: str, size: int, mode: str,
             messages: int, rate_bps: float, pace: float, tile: int, timeout: float) -> BenchRow:
    command: dict[str, Any] = {"op": "publish", "key": key, "size": size, "count": messages,
                               "congestion": "block" if mode == "block" else "drop"}
    if "pace" in mode:
        command["pace_bps"] = pace * rate_bps
    if "tiles" in mode:
        command["tile"] = tile
    before = sender.count("published")
    start = time.time()
    sender.send(**command)
    if not sender.wait_until(lambda: sender.count("published") > before, timeout):
        raise ConfigError(f"sender did not finish {mode} x {size} B within {timeout:.0f} s")
    published = [e for e in sender.events if e.get("event") == "published"][-1]
    tiles_per_msg = (math.ceil(max(size - HEADER.size, 1) / (tile - HEADER.size))
                     if "tiles" in mode else 1)
    expected = messages * tiles_per_msg
    idle = 3.0 + 1.5 * 8 * max(size, 65_536) / rate_bps
    deadline = start + timeout
    while time.time() < deadline:
        n = receiver.count("sample", key=key)
        if n >= expected:
            break
        if not receiver.wait_until(partial(_more_than, receiver, key, n), idle):
            break
    intact, last = _intact_messages(receiver, key)
    duration = max(last - start, 1e-9) if last else 0.0
    goodput = 8 * intact * size / duration / 1e3 if duration else 0.0
    return BenchRow(size, mode, messages, intact, float(published["elapsed"]),
                    duration, goodput)


def run_bench(*, rate: str = "1mbit", sizes: tuple[int, ...] = (20_000, 100_000, 500_000),
              messages: int = 20, modes: tuple[str, ...] = MODES, pace: float = 0.9,
              tile: int = 16_384, timeout: float = 600.0,
              probe_log: Path | None = None,
              block_timeout_ms: int | None = None,
              tcp_send_buffer: int | None = None) -> list[BenchRow]:
    """Measure every (size, mode) pair on one shaped netlab link.

    Zenoh's own warnings (link closures...) of both probes go to ``probe_log``;
    ``block_timeout_ms`` and ``tcp_send_buffer`` override both sessions'
    :class:`~mrgs.transport.ZenohOptions` defaults.

    Raises:
        NetLabError: not root or no network namespaces.
        ConfigError: bad arguments, or a run did not finish in ``timeout`` seconds.
    """
    for mode in modes:
        if mode not in MODES:
            raise ConfigError(f"unknown transport bench mode {mode!r}: choose from {MODES}")
    rate_bps = parse_rate(rate)
    rows: list[BenchRow] = []
    with contextlib.ExitStack() as stack:
        log = (stack.enter_context(open(probe_log, "a")) if probe_log
               else subprocess.DEVNULL)
        lab = stack.enter_context(NetLab.star(["tx", "rx"]))
        pipes: dict[str, Any] = {"stdin": subprocess.PIPE, "stdout": subprocess.PIPE,
                                 "stderr": log, "text": True}
        lab.set_rate("tx", rate)
        rx_host = lab.host("rx")
        receiver = ProbeClient(lab.run("rx", probe_argv(
            listen=[rx_host.endpoint(_PORT)], subscribe=["bench/**"],
            block_timeout_ms=block_timeout_ms, tcp_send_buffer=tcp_send_buffer), **pipes))
        sender = ProbeClient(lab.run("tx", probe_argv(
            connect=[rx_host.endpoint(_PORT)], block_timeout_ms=block_timeout_ms,
            tcp_send_buffer=tcp_send_buffer), **pipes))
        try:
            for probe in (receiver, sender):
                if probe.wait_event("ready", 20) is None:
                    raise ConfigError("a bench probe did not start (is eclipse-zenoh installed?)")
            for _ in range(20):
                sender.send(op="publish", key="bench/warmup", size=1000, count=1)
                if receiver.wait_event("sample", 1.0, key="bench/warmup"):
                    break
            else:
                raise ConfigError("the bench probes cannot reach each other")
            for size in sizes:
                for mode in modes:
                    rows.append(_run_one(
                        sender, receiver, key=f"bench/{size}/{mode}", size=size, mode=mode,
                        messages=messages, rate_bps=rate_bps, pace=pace, tile=tile,
                        timeout=timeout))
        finally:
            sender.close()
            receiver.close()
    return rows


def _print_table(rows: list[BenchRow], rate: str) -> None:
    from rich.console import Console
    from rich.table import Table

    table = Table(title=f"Zenoh over a {rate} tbf link (netns), messages intact by mode")
    table.add_column("size", justify="right")
    table.add_column("mode", no_wrap=True)
    for column in ("intact", "intact %", "publish s", "last arrival s", "goodput kbit/s"):
        table.add_column(column, justify="right")
    for r in rows:
        table.add_row(f"{r.size:,}", r.mode, f"{r.intact}/{r.messages}", f"{r.intact_pct:.0f}",
                      f"{r.publish_s:.2f}", f"{r.last_arrival_s:.2f}", f"{r.goodput_kbit_s:.0f}")
    Console().print(table)


def _run(args: argparse.Namespace) -> int:
    from mrgs.cli.args import output_file

    output_file(args.json, "--json")
    try:
        sizes = tuple(int(s) for s in args.sizes.split(","))
    except ValueError:
        raise ConfigError(f"bad --sizes {args.sizes!r}: comma-separated byte counts") from None
    modes = tuple(args.modes.split(","))
    rows = run_bench(rate=args.rate, sizes=sizes, messages=args.messages, modes=modes,
                     pace=args.pace, tile=args.tile, timeout=args.timeout,
                     probe_log=Path(args.probe_log) if args.probe_log else None,
                     block_timeout_ms=args.block_timeout_ms,
                     tcp_send_buffer=args.tcp_send_buffer)
    _print_table(rows, args.rate)
    if args.json:
        Path(args.json).write_text(json.dumps({
            "rate": args.rate, "messages": args.messages, "pace": args.pace, "tile": args.tile,
            "rows": [{**asdict(r), "intact_pct": r.intact_pct} for r in rows],
        }, indent=2))
    return 0


def register(sub: Any) -> None:
    """Add ``mrgs bench transport``."""
    parser: argparse.ArgumentParser = sub.add_parser(
        "transport", help="DROP vs BLOCK vs pacing vs tiles on a slow netns link (root)",
        description=__doc__.split("\n\n")[0] if __doc__ else None)
    parser.add_argument("--rate", default="1mbit", help="tbf rate of the link (default 1mbit)")
    parser.add_argument("--sizes", default="20000,100000,500000",
                        help="message sizes in bytes, comma-separated")
    parser.add_argument("--messages", type=int, default=20, help="messages per size and mode")
    parser.add_argument("--modes", default=",".join(MODES), help="comma-separated subset")
    parser.add_argument("--pace", type=float, default=0.9,
                        help="drop+pace sends at this fraction of the link rate")
    parser.add_argument("--tile", type=int, default=16_384, help="drop+tiles tile size, bytes")
    parser.add_argument("--timeout", type=float, default=600.0, help="seconds per run")
    parser.add_argument("--json", metavar="PATH", help="also write the results as JSON")
    parser.add_argument("--probe-log", metavar="PATH", help="append the probes' Zenoh logs here")
    parser.add_argument("--block-timeout-ms", type=int, default=None,
                        help="Zenoh BLOCK wait_before_close in ms (default: mrgs's 10000; "
                             "Zenoh's own is 5000)")
    parser.add_argument("--tcp-send-buffer", type=int, default=None, metavar="BYTES",
                        help="SO_SNDBUF of the Zenoh TCP links (default: mrgs's)")
    parser.set_defaults(func=_run)
