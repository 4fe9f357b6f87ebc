"""The hostile Zenoh session of ``mrgs bench faults``: garbage, mutations, forgeries.

Run in a lab host by :mod:`mrgs.bench.faults`; prints one JSON summary line.
"""

from __future__ import annotations

import argparse
import json
import random
import threading
import time
from collections import Counter
from collections.abc import Sequence
from pathlib import Path
from typing import Any

__all__ = ["forgeries", "inject_main", "mutations"]


def mutations(rng: random.Random, captured: list[tuple[str, bytes]], robots: Sequence[str],
               team: str) -> list[tuple[str, str, bytes]]:
    """One round of hostile ``(kind, key, payload)``: garbage, flips, cuts, replays."""
    keys = [f"mrgs/{team}/{r}/{k}" for r in robots
            for k in ("map", "digest", "pose", "req", "status")]
    out = [("random", rng.choice(keys), rng.randbytes(rng.randrange(0, 3000)))]
    if captured:
        key, msg = rng.choice(captured)
        flipped = bytearray(msg)
        for _ in range(rng.randrange(1, 9)):
            i = rng.randrange(len(flipped))
            flipped[i] ^= 1 << rng.randrange(8)
        cut = msg[: rng.randrange(len(msg))]
        head = bytearray(msg)
        head[rng.randrange(min(len(head), 48))] = rng.randrange(256)
        out += [("bitflip", key, bytes(flipped)), ("truncated", key, cut),
                ("extended", key, msg + rng.randbytes(rng.randrange(1, 64))),
                ("header", rng.choice(keys), bytes(head)), ("replay", key, msg)]
    return out


def forgeries(team: str, robots: Sequence[str], key: bytes, source: str
                    ) -> list[tuple[str, str, bytes]]:
    """Well-formed messages signed with a wrong key, claiming to be each teammate."""
    from mrgs.geometry import Pose2
    from mrgs.node.sources import SourceMap, load_source, parse_source
    from mrgs.wire import Endpoint, MapPublisher

    items = [i for i in load_source(parse_source(source)) if isinstance(i, SourceMap)]
    out = []
    for r in [*robots, "stranger2"]:
        pub = MapPublisher(Endpoint(r, key))
        for item in items[-3:]:
            out += [("forged_map", f"mrgs/{team}/{r}/map", m)
                    for m in pub.publish(item.grid, item.stamp, item.pose)]
        out.append(("forged_pose", f"mrgs/{team}/{r}/pose",
                    pub.pose_message(Pose2(1.0, 2.0, 0.5), time.time())))
        out.append(("forged_digest", f"mrgs/{team}/{r}/digest", pub.digest(time.monotonic())))
    return out


def inject_main(argv: Sequence[str] | None = None) -> int:
    """A raw Zenoh session that attacks a team for ``--seconds`` and prints a JSON summary.

    ``--mode garbage`` first captures real messages on ``mrgs/<team>/**``, then publishes
    random bytes and mutated copies (bit flips, truncations, extensions, header bytes,
    exact replays); ``--mode impersonate`` publishes valid messages signed with
    ``--key-file`` (not the team's) in the name of every teammate.
    """
    import zenoh

    from mrgs.transport.zenoh_config import ZenohOptions, build_config

    ap = argparse.ArgumentParser(prog="mrgs-inject")
    ap.add_argument("--team", required=True)
    ap.add_argument("--mode", choices=("garbage", "impersonate"), required=True)
    ap.add_argument("--seconds", type=float, default=8.0)
    ap.add_argument("--connect", required=True)
    ap.add_argument("--robots", required=True)
    ap.add_argument("--key-file", type=Path)
    ap.add_argument("--source")
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--rate", type=float, default=150.0, help="messages per second")
    args = ap.parse_args(argv)
    robots = args.robots.split(",")
    rng = random.Random(args.seed)
    captured: list[tuple[str, bytes]] = []
    lock = threading.Lock()
    got = threading.Event()

    def on_sample(sample: Any) -> None:
        with lock:
            if len(captured) < 64:
                captured.append((str(sample.key_expr), bytes(sample.payload.to_bytes())))
            if len(captured) >= 8:
                got.set()

    options = ZenohOptions(connect=(args.connect,), multicast_scouting=False, lease_ms=3000)
    session: Any = zenoh.open(build_config(options))
    sent: Counter[str] = Counter()
    try:
        deadline = time.monotonic() + args.seconds
        if args.mode == "garbage":
            sub: Any = session.declare_subscriber(f"mrgs/{args.team}/**", on_sample)
            got.wait(args.seconds / 2)
            sub.undeclare()
        fixed = [] if args.mode == "garbage" else forgeries(
            args.team, robots, args.key_file.read_bytes().strip(), args.source)
        pace = threading.Event()
        while time.monotonic() < deadline:
            with lock:
                batch = fixed or mutations(rng, list(captured), robots, args.team)
            for kind, key, payload in batch:
                session.put(key, payload)
                sent[kind] += 1
                pace.wait(1.0 / args.rate)
    finally:
        session.close()
    print(json.dumps({"sent": sum(sent.values()), "by_kind": dict(sent),
                      "captured": len(captured)}), flush=True)
    return 0
