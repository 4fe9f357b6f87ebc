"""``mrgs dashboard``: the live mission dashboard, as a silent observer of a team."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from mrgs.cli.args import number, port
from mrgs.errors import ConfigError

__all__ = ["register", "run"]


def register(sub: Any) -> None:
    """Add ``mrgs dashboard`` to the top-level subparsers."""
    p: argparse.ArgumentParser = sub.add_parser(
        "dashboard", help="serve the live mission dashboard (a silent observer)",
        description="Serve a web page showing the team, the network (who hears whom, "
                    "bytes/s per robot and link, rejected messages), compression and "
                    "fusion decisions, and the complete map as seen by each robot. It "
                    "joins the team with --team as a silent observer (it publishes "
                    "nothing) and/or polls robots' status folders with --status.",
    )
    p.add_argument("--team", help="team to observe over Zenoh")
    p.add_argument("--team-key-file", type=Path,
                   help="team key (HMAC) that verifies the robots' statuses and maps "
                        "(default: $MRGS_TEAM_KEY)")
    p.add_argument("--connect", action="append", default=[], metavar="ENDPOINT",
                   help="Zenoh endpoint to connect to, e.g. tcp/127.0.0.1:7447 (repeatable)")
    p.add_argument("--no-multicast", action="store_true",
                   help="do not discover peers by UDP multicast")
    p.add_argument("--catch-up", action="store_true",
                   help="ask each robot once for a keyframe (a query answered to the "
                        "dashboard alone) instead of waiting for its next one")
    p.add_argument("--status", nargs="+", type=Path, default=[], metavar="DIR",
                   help="poll status.json in these robot (or mission) output folders")
    p.add_argument("--host", default="127.0.0.1", help="address to bind (default: 127.0.0.1)")
    p.add_argument("--port", type=port, default=8765,
                   help="TCP port (default: 8765; 0 picks a free one)")
    p.add_argument("--lost-after", type=number(float, 0, above=True), default=5.0,
                   help="with --status: seconds without a new status before a robot is lost")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run ``mrgs dashboard`` until interrupted."""
    from mrgs.dashboard import DashboardState, StatusFolderSource, TransportSource, serve
    from mrgs.node.launch import StopSignals

    if not args.team and not args.status:
        raise ConfigError("mrgs dashboard needs --team (observe over Zenoh) or --status DIR")
    if (args.team_key_file is not None or args.catch_up or args.connect) and not args.team:
        raise ConfigError("--team-key-file, --catch-up and --connect need --team")
    for d in args.status:
        if not d.exists():
            raise ConfigError(f"--status {d}: no such file or folder")
    state = DashboardState(team=args.team or "")
    stoppers: list[Any] = []
    signals = StopSignals().install()   # SIGTERM, SIGINT, SIGHUP: close and exit 0
    try:
        if args.status:
            folder = StatusFolderSource(args.status, state, lost_after=args.lost_after)
            stoppers.append(folder.start())
        if args.team:
            from mrgs.cli.robot_cmd import read_team_key
            from mrgs.transport import ZenohOptions, ZenohTransport

            key = read_team_key(args.team_key_file)
            transport = ZenohTransport(ZenohOptions(
                connect=tuple(args.connect), multicast_scouting=not args.no_multicast))
            stoppers.append(transport)
            stoppers.append(TransportSource(transport, args.team, key, state,
                                            catch_up=args.catch_up).start())
        server = serve(state, args.host, args.port)
        stoppers.append(server)
        print(f"mrgs dashboard: {server.url}", flush=True)
        signals.event.wait()
    finally:
        for s in reversed(stoppers):
            (s.stop if hasattr(s, "stop") else s.close)()
        signals.restore()
    return 0
