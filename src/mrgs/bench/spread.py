"""How far the robots' complete maps are from being the same map: placement spread.

Every fusing robot reports, in its complete map, the transform of each robot's map frame
into its own complete frame. Two robots hold the same complete map when, anchored at one
robot, every placement is the same: for robots ``r`` and ``f`` and each placed ``q``,
``T_r[f]⁻¹ T_r[q]`` equals ``T_f[f]⁻¹ T_f[q]`` (both are q's frame in f's map frame).
:func:`placement_spread` compares every fusing robot with the first one that way; the
acceptance index of the rendered maps (:func:`mrgs.node.mission.maps_agree`) says whether
they look alike, this says whether they *are* alike, and which placements differ.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from mrgs.status import pose_from_dict

__all__ = ["EXACT_M", "EXACT_RAD", "placement_spread"]

#: Placements closer than this are the same (the wire's compact pose rounds finer).
EXACT_M = 1e-3
EXACT_RAD = 1e-3


def placement_spread(statuses: Mapping[str, Any], fusers: list[str] | None = None
                     ) -> dict[str, Any]:
    """Differences of every fusing robot's placements from the first fusing robot's.

    Returns ``{"compared": robots compared, "differing": (robot, placed) pairs whose
    placement differs, "max_shift_m", "max_turn_deg", "worst": the ten largest as
    [robot, placed, metres, degrees]}``; placements are anchored at the first fusing
    robot's map (a robot that has not placed it is skipped).
    """
    ids = fusers if fusers is not None else sorted(
        r for r, s in statuses.items() if getattr(s, "complete", None) is not None)
    out: dict[str, Any] = {"compared": 0, "differing": 0, "max_shift_m": 0.0,
                           "max_turn_deg": 0.0, "worst": []}
    if not ids or statuses[ids[0]].complete is None:
        return out
    first = ids[0]
    ref = statuses[first].complete.transforms
    if first not in ref:
        return out
    anchor = pose_from_dict(ref[first]).inverse()
    theirs = {q: anchor @ pose_from_dict(t) for q, t in ref.items()}
    rows: list[tuple[float, float, str, str]] = []
    for r in ids[1:]:
        c = statuses[r].complete
        if c is None or first not in c.transforms:
            continue
        out["compared"] += 1
        mine = pose_from_dict(c.transforms[first]).inverse()
        for q, t in c.transforms.items():
            if q not in theirs:
                continue
            shift, turn = (mine @ pose_from_dict(t)).distance(theirs[q])
            if shift > EXACT_M or turn > EXACT_RAD:
                rows.append((shift, turn, r, q))
    rows.sort(reverse=True)
    out["differing"] = len(rows)
    if rows:
        out["max_shift_m"] = round(max(s for s, _, _, _ in rows), 4)
        out["max_turn_deg"] = round(math.degrees(max(t for _, t, _, _ in rows)), 3)
    out["worst"] = [[r, q, round(s, 4), round(math.degrees(t), 3)]
                    for s, t, r, q in rows[:10]]
    return out
