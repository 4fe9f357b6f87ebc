"""The JSON rows of a dashboard snapshot: robots, links, time plots, fusion decisions.

Bandwidth is derived from counters, never from single messages (and is 0 for a robot
that is lost, whose last counters stay shown): rates are slopes of the counter series
over :data:`RATE_WINDOW`.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from typing import Any

from mrgs.dashboard.records import LinkRecord, RobotRecord
from mrgs.status import FusionRecord

__all__ = ["RATE_WINDOW", "fusion_row", "link_row", "plot_rows", "robot_row"]

#: Seconds over which a rate is a counter's slope.
RATE_WINDOW = 5.0


def robot_row(name: str, r: RobotRecord, now: float) -> dict[str, Any]:
    """The table row of one robot."""
    st = r.status
    c = st.compression if st is not None else None
    complete = st.complete if st is not None else None
    liveness = "unknown" if r.alive is None else "alive" if r.alive else "lost"
    return {
        "id": name,
        "mode": st.mode if st is not None else "",
        "liveness": liveness,
        "map_version": st.map_version if st is not None else r.local_version,
        "last_seen": r.last_seen,
        "age": None if r.last_seen is None else max(0.0, now - r.last_seen),
        "bytes_sent": int(r.sent.last),
        "bytes_received": int(r.received.last),
        "rate_sent": 0.0 if r.alive is False else r.sent.rate(RATE_WINDOW, now),
        "rate_received": 0.0 if r.alive is False else r.received.rate(RATE_WINDOW, now),
        "messages_sent": st.messages_sent if st is not None else 0,
        "messages_received": st.messages_received if st is not None else 0,
        "rejected": dict(st.rejected) if st is not None else {},
        "compression": None if c is None else {
            "raw": c.raw_bytes, "seed": c.seed_bytes, "sent": c.sent_bytes},
        "placed": list(complete.placed) if complete is not None else [],
        "unplaced": list(complete.unplaced) if complete is not None else [],
        "complete_version": complete.version if complete is not None else None,
        "fusions_total": st.fusions_total if st is not None else 0,
        "source_done": st.source_done if st is not None else False,
    }


def link_row(key: tuple[str, str], link: LinkRecord, robots: Mapping[str, RobotRecord],
             now: float) -> dict[str, Any]:
    """The row of one directed link ``src -> dst``."""
    src, dst = key
    best = link.best()
    lost = any(robots.get(n, RobotRecord()).alive is False for n in key)
    return {"src": src, "dst": dst, "bytes": int(best.last),
            "rate": 0.0 if lost else best.rate(RATE_WINDOW, now),
            "heard": _heard(src, dst, link, robots, now), "last": link.last}


def _heard(src: str, dst: str, link: LinkRecord, robots: Mapping[str, RobotRecord],
           now: float) -> bool:
    """``dst`` hears ``src``: as ``dst`` reports it, else traffic seen lately."""
    d, s = robots.get(dst), robots.get(src)
    if s is not None and s.alive is False:
        return False
    if d is not None and d.status is not None:
        p = d.status.peers.get(src)
        if p is not None:
            return bool(p.alive)
    return link.last is not None and now - link.last < 3 * RATE_WINDOW


def plot_rows(r: RobotRecord, history: int) -> dict[str, list[list[float]]]:
    """One robot's time plots: byte rates and cumulative compression counters."""
    return {
        "sent_rate": _points(r.sent.rates(RATE_WINDOW, history)),
        "received_rate": _points(r.received.rates(RATE_WINDOW, history)),
        "raw": _points(r.raw.points(history)),
        "seed": _points(r.seed.points(history)),
        "sent": _points(r.wire.points(history)),
    }


def _points(points: Iterable[tuple[float, float]]) -> list[list[float]]:
    return [[round(t, 3), v if math.isfinite(v) else 0.0] for t, v in points]


def fusion_row(robot: str, f: FusionRecord) -> dict[str, Any]:
    """One fusion decision a robot reported."""
    return {"robot": robot, "left": list(f.left), "right": list(f.right),
            "accepted": bool(f.accepted), "acceptance": float(f.acceptance),
            "overlap": float(f.overlap), "reason": f.reason, "source": f.source,
            "time": f.time}
