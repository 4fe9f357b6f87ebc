"""The dashboard's traffic view: bytes each robot sent, per channel, and the team total.

Channels are the node's (:data:`mrgs.node.traffic.CHANNELS`): ``map``, ``pose``,
``status``, ``digest``, ``repair``, ``align`` and ``other``; ``framing`` is the header and tag
share of those bytes. The team row puts the total next to what the seed's scheme
(crop + LZ4) would have sent for the maps alone.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

from mrgs.node.traffic import CHANNELS
from mrgs.status import RobotStatus

__all__ = ["traffic_view"]


def traffic_view(statuses: Iterable[RobotStatus]) -> dict[str, Any]:
    """JSON-ready rows: per robot ``{id, by_channel, total, framing}``, and the team's."""
    rows = []
    team = dict.fromkeys(CHANNELS, 0)
    seed = 0
    for st in statuses:
        by = {c: int(st.bytes_sent_by_channel.get(c, 0)) for c in CHANNELS}
        if not any(by.values()):
            by["other"] = int(st.bytes_sent)  # a robot that does not meter its channels
        for c, n in by.items():
            team[c] += n
        seed += st.compression.seed_bytes
        rows.append({"id": st.robot, "by_channel": by, "total": sum(by.values()),
                     "framing": int(st.overhead_bytes)})
    total = sum(team.values())
    return {"channels": list(CHANNELS), "robots": rows,
            "team": {"by_channel": team, "total": total, "seed_maps": seed,
                     "seed_over_sent": seed / total if total else None}}
