"""``mrgs router``: a Zenoh router that links the robots of one site to other sites."""

from __future__ import annotations

import argparse
import json
import logging
import os
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

from mrgs.cli.args import number, output_file

if TYPE_CHECKING:
    from mrgs.node.launch import StopSignals
    from mrgs.transport.router import ZenohRouter

__all__ = ["register", "run", "write_status"]

log = logging.getLogger(__name__)

DEFAULT_LISTEN = "tcp/[::]:7447"


def register(sub: Any) -> None:
    """Add ``mrgs router``."""
    p: argparse.ArgumentParser = sub.add_parser(
        "router", help="run a Zenoh router between sites",
        description=("A Zenoh router (the zenoh library in router mode). The robots of a "
                     "site are Zenoh peers that also --connect to their site's router; the "
                     "routers of the sites --connect to each other. Runs until SIGINT, "
                     "SIGTERM or SIGHUP; --status writes what it measures."),
    )
    p.add_argument("--listen", action="append", default=[], metavar="ENDPOINT",
                   help=f"endpoint to listen on (repeatable; default: {DEFAULT_LISTEN})")
    p.add_argument("--connect", action="append", default=[], metavar="ENDPOINT",
                   help="another site's router to connect to (repeatable; retried forever)")
    p.add_argument("--multicast", action="store_true",
                   help="answer multicast scouting on the site's network (default: off)")
    p.add_argument("--no-gossip", action="store_true",
                   help="do not tell a site's peers about each other (default: gossip on)")
    p.add_argument("--lease", type=number(float, 0.1), default=10.0,
                   help="seconds of silence before a link is declared dead (default: 10)")
    p.add_argument("--status", type=Path, metavar="PATH",
                   help="write the router's status as JSON here, periodically and on exit")
    p.add_argument("--status-interval", type=number(float, 0, above=True), default=5.0,
                   metavar="SECONDS", help="seconds between status writes (default: 5)")
    p.add_argument("--duration", type=number(float, 0, above=True),
                   help="stop after this many seconds")
    p.add_argument("--zenoh-config", action="append", default=[], metavar="PATH=JSON",
                   help="extra Zenoh config entry, inserted last (repeatable)")
    p.set_defaults(func=run)


def write_status(path: Path, doc: dict[str, Any]) -> None:
    """Write ``doc`` to ``path`` atomically (a reader never sees half a file)."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps(doc, indent=1, sort_keys=True))
    os.replace(tmp, path)


def run(args: argparse.Namespace) -> int:
    """Run ``mrgs router``."""
    from mrgs.cli.robot_cmd import _zenoh_extra
    from mrgs.node.launch import StopSignals, watch_parent
    from mrgs.transport.router import ZenohRouter, router_options

    status = output_file(args.status, "--status")
    options = router_options(args.listen or [DEFAULT_LISTEN], args.connect,
                             multicast=args.multicast, gossip=not args.no_gossip,
                             lease_ms=int(args.lease * 1000),
                             extra=_zenoh_extra(args.zenoh_config))
    signals = StopSignals().install()
    watch_parent(signals)
    try:
        with ZenohRouter(options) as router:
            print(f"router {router.zid} listening on {', '.join(router.locators())}"
                  + (f"; connecting to {', '.join(args.connect)}" if args.connect else ""),
                  flush=True)
            reason = _serve(router, args, signals, status)
            final = router.snapshot()
        final.update(stopped=True, reason=reason)
        if status is not None:
            write_status(status, final)
        print(f"router {final['zid']} stopped ({reason}): "
              f"{_summary(final)}", flush=True)
    finally:
        signals.restore()
    return 0


def _serve(router: ZenohRouter, args: argparse.Namespace, signals: StopSignals,
           status: Path | None) -> str:
    """Write the status every interval until a stop signal or ``--duration``; the reason."""
    end = None if args.duration is None else time.monotonic() + args.duration
    while True:
        if status is not None:
            doc = router.snapshot()
            doc.update(stopped=False, reason=None)
            write_status(status, doc)
        wait = args.status_interval
        if end is not None:
            wait = min(wait, end - time.monotonic())
        if signals.event.wait(max(0.0, wait)):
            return signals.name or "stop requested"
        if end is not None and time.monotonic() >= end:
            return "duration"


def _summary(doc: dict[str, Any]) -> str:
    """One line: sessions held and bytes carried, by kind."""
    held = ", ".join(f"{n} {k}(s)" for k, n in sorted(doc["connected"].items())) or "none"
    moved = "; ".join(f"{k} sent {v['bytes_sent']:,} B, received {v['bytes_received']:,} B"
                      for k, v in sorted(doc["tcp_bytes_by_kind"].items()))
    return f"sessions {held}" + (f"; {moved}" if moved else "")
