"""Whether a join of two components by one member pair is contradicted by the others.

When two components' mosaics do not verify against each other, the merge tree joins
them through one accepted alignment of a member pair (:meth:`PairFuser._fuse_members`).
That single pair is then the only evidence for the whole join: in a symmetric building
(the ACES loop) a pair's 180° twin placement can carry more wall evidence than the true
one and pass verification on its own. Every *other* cross pair of members is then
placed by the composed transform, and their maps are independent evidence: under a
wrong join they land walls on each other's free space (on ACES, 24-70 m of conflicting
wall per pair), under the right one they agree or barely overlap. The join is
contradicted when, summed over the other pairs, the conflicting wall reaches the
aligner's own net-evidence floor and the consistency falls below its floor
(:class:`mrgs.fusion.FusionConfig`: ``min_evidence``, ``min_consistency``): the same
test a single pair must pass, applied to the evidence the pair did not see.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping

from mrgs.complete.types import Component, Join, Leaf
from mrgs.fusion.types import FusionConfig
from mrgs.fusion.verify import placement_stats
from mrgs.geometry import Pose2
from mrgs.grid import OccupancyGrid

__all__ = ["backing", "contradiction", "corroborated", "joined", "repeated"]

#: Most cross pairs scored per join (largest maps first).
MAX_PAIRS = 64


def contradiction(leaves: Mapping[str, Leaf], a: Component, b: Component, t: Pose2,
                  used: tuple[str, str], config: FusionConfig | None = None) -> str:
    """Why the other member pairs contradict joining b into a by ``t``, or ``""``.

    Args:
        leaves: The tree's leaves (each member's own map).
        a: The first component.
        b: The second component.
        t: b's frame into a's frame.
        used: The member pair ``(ra, rb)`` whose alignment gave ``t``; ``("", "")`` when
            the components' mosaics gave it: the pair with the most net wall evidence
            under ``t`` then stands for it.
        config: The floors (defaults to :class:`FusionConfig()`).
    """
    cfg = config if config is not None else FusionConfig()

    pairs = _largest(leaves, ((ra, rb) for ra in a.members for rb in b.members
                              if (ra, rb) != used))
    walls = {(ra, rb): _walls(leaves, ra, rb, a.members[ra].inverse() @ t @ b.members[rb])
             for ra, rb in pairs}
    if not used[0] and walls:  # the mosaics' join stands on its best pair: check the rest
        used = max(walls, key=lambda p: (walls[p][0] - walls[p][1], p))
        del walls[used]
    matched = sum(m for m, _ in walls.values())
    conflicts = sum(k for _, k in walls.values())
    if not walls or conflicts < cfg.min_evidence:
        return ""
    consistency = matched / (matched + conflicts)
    if consistency >= cfg.min_consistency:
        return ""
    return (f"join by {used[0]}-{used[1]} contradicted by the other members: "
            f"{conflicts:.1f} m of wall on free space, consistency {consistency:.2f} "
            f"< {cfg.min_consistency:g}")


def corroborated(leaves: Mapping[str, Leaf], members: Mapping[str, Pose2], join: Join,
                 config: FusionConfig | None = None) -> bool:
    """Whether a join inside a component is backed by two or more member pairs across it.

    ``members``: every member placed in the component's frame; ``join``: one of the joins
    that made it. A cross pair backs the join when the two robots' own maps, placed as
    the component places them, pass the aligner's net-evidence and consistency floors.
    One such pair is the alignment that made the join (or a mosaic's stand-in for it); a
    second is an independent check that closes a cycle through the join (the cycle
    consistency of Jiang et al. 2017, on the robots' own maps). A corroborated join is
    not split by one contradicted pair: on Seattle split 8 ways, a wrong pair of margin
    0.91 was refused against three robots and would otherwise have dissolved joins that
    two right pairs each confirmed.
    """
    p, q = join.parts
    return backing(leaves, {r: members[r] for r in p.members},
                   {r: members[r] for r in q.members}, config) >= 2


def backing(leaves: Mapping[str, Leaf], side_p: Mapping[str, Pose2],
            side_q: Mapping[str, Pose2], config: FusionConfig | None = None,
            enough: int = 2) -> int:
    """How many member pairs across two sides, each placed in one frame, pass the
    aligner's net-evidence and consistency floors on their own maps (counting stops at
    ``enough``; largest maps first, at most :data:`MAX_PAIRS`)."""
    cfg = config if config is not None else FusionConfig()
    count = 0
    for rp, rq in _largest(leaves, ((rp, rq) for rp in side_p for rq in side_q)):
        matched, conflicts = _walls(leaves, rp, rq, side_p[rp].inverse() @ side_q[rq])
        if matched - conflicts >= cfg.min_evidence and matched >= cfg.min_consistency * (
                matched + conflicts):
            count += 1
            if count >= enough:
                break
    return count


def joined(a: Component, b: Component, t: Pose2) -> dict[str, Pose2]:
    """Every member of a and b placed in a's frame, b joined into it by ``t``."""
    return {**a.members, **{r: t @ p for r, p in b.members.items()}}


def repeated(leaves: Mapping[str, Leaf], refusals: Iterable[Mapping[str, Pose2]],
             a: Component, b: Component, t: Pose2, config: FusionConfig | None = None
             ) -> str:
    """Why joining b into a by ``t`` repeats a placement the join check refused, or "".

    ``refusals``: placements of robots (each in one frame) that :func:`contradiction`
    refused. Its sum over the other pairs can be diluted: a larger component may hold
    more members that agree with a wrong placement (ACES split 8 ways: the twin of
    r6-r7, refused against r3, came back through a mosaic of six robots, two of whose
    maps agree with the twin over the part they see). Robots placed the same way again
    (no corner of a map moves more than ``distinct_distance``), some on each side of
    the join, are the same contradiction.
    """
    tol = (config if config is not None else FusionConfig()).distinct_distance
    placed = joined(a, b, t)
    for refused in refusals:
        if not (refused.keys() <= placed.keys() and refused.keys() & a.members.keys()
                and refused.keys() & b.members.keys()):
            continue
        anchor = min(refused)
        if all(_moved(leaves[r].grid, refused[anchor].inverse() @ refused[r],
                      placed[anchor].inverse() @ placed[r]) <= tol for r in refused):
            return ("repeats a placement the join check refused: "
                    + ", ".join(sorted(refused)))
    return ""


def _moved(grid: OccupancyGrid, p: Pose2, q: Pose2) -> float:
    """Largest distance (m) a corner of ``grid`` moves between placements p and q."""
    w, h = grid.width * grid.resolution, grid.height * grid.resolution
    out = 0.0
    for x, y in ((0.0, 0.0), (w, 0.0), (0.0, h), (w, h)):
        c = grid.origin @ Pose2(x, y)
        u, v = p @ c, q @ c
        out = max(out, math.hypot(u.x - v.x, u.y - v.y))
    return out


def _largest(leaves: Mapping[str, Leaf], pairs: Iterable[tuple[str, str]]
             ) -> list[tuple[str, str]]:
    """At most :data:`MAX_PAIRS` member pairs, largest maps first."""
    return sorted(pairs, key=lambda p: (-leaves[p[0]].known - leaves[p[1]].known, p)
                  )[:MAX_PAIRS]


def _walls(leaves: Mapping[str, Leaf], ra: str, rb: str, rel: Pose2) -> tuple[float, float]:
    """Metres of matched and of conflicting wall of rb's map placed on ra's by ``rel``."""
    la, lb = leaves[ra], leaves[rb]
    s = placement_stats(la.grid, lb.grid, rel)
    cell = max(la.grid.resolution, lb.grid.resolution)
    return s.matched * cell, s.conflicts * cell
