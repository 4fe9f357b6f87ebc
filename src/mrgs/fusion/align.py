"""Alignment of two occupancy grids: propose, refine, verify.

Pipeline (``align``):

1. The finer map is resampled to the coarser resolution when they differ; the
   thicker-walled map is peeled to the other's wall thickness
   (:mod:`mrgs.fusion.thickness`); both are cropped to their known cells.
2. Each selected method proposes hypotheses (:data:`METHODS`); ``"auto"`` pools
   all of them.
3. The best few of each method are refined by ICP on occupied cells and scored at
   full resolution (:func:`mrgs.fusion.verify.placement_stats`).
4. The hypothesis of highest quality is verified: overlap, tolerant wall evidence
   (consistency, net evidence), the ω floor and the evidence margin over the best
   *distinct* runner-up (the pair's own wrong hypotheses) must pass the thresholds of
   :class:`FusionConfig`; otherwise the alignment is rejected with the reason.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from mrgs.errors import FusionError
from mrgs.fusion.features import feature_hypotheses
from mrgs.fusion.hough_method import hough_hypotheses
from mrgs.fusion.pair import Pair, views
from mrgs.fusion.refine import icp, normals, point_to_line, sample_points
from mrgs.fusion.types import Alignment, FusionConfig, Hypothesis
from mrgs.fusion.verify import PlacementStats, decide, placement_stats
from mrgs.geometry import FloatArray, Pose2
from mrgs.grid import OccupancyGrid

__all__ = ["AUTO", "METHODS", "Method", "align"]

Method = Callable[[Pair], list[Hypothesis]]

#: Registry of alignment methods: name to hypothesis generator.
METHODS: dict[str, Method] = {
    "hough": hough_hypotheses,
    "features": feature_hypotheses,
}

#: The methods whose hypotheses ``method="auto"`` pools.
AUTO: tuple[str, ...] = ("hough", "features")

_MIN_OCCUPIED = 20


@dataclass(frozen=True)
class _Scored:
    local: FloatArray
    world: Pose2
    stats: PlacementStats
    source: str
    constraint: float


def _rejected(method: str, reason: str, candidates: int = 0) -> Alignment:
    return Alignment(Pose2(), False, 0.0, 0.0, 0.0, method, reason, candidates)


def _refine_one(pair: Pair, pts: FloatArray, a_normals: FloatArray, start: FloatArray,
                source: str) -> _Scored:
    """ICP then point-to-line refinement from ``start``, scored at full resolution."""
    res = pair.resolution
    gate = max(0.3, 2.5 * pair.factor * res)
    m, _ = icp(pair.a, pts, start, gate, 2.0 * res, pair.config.icp_iterations)
    m, weak = point_to_line(pair.a, a_normals, pts, m, 1.5 * res, 10)
    world = pair.to_world(m)
    constraint = weak * res * pair.b.points.shape[0] / max(len(pts), 1)
    return _Scored(m, world, placement_stats(pair.a.grid, pair.b.grid, world), source,
                   constraint)


def _refine(pair: Pair, hyps: list[Hypothesis], pts: FloatArray,
            a_normals: FloatArray) -> list[_Scored]:
    return [_refine_one(pair, pts, a_normals, pair.to_local(h.transform), h.source)
            for h in hyps]


#: Restarts of the best hypothesis: (dx, dy) metres and dθ radians about B's centre.
_RESTARTS = ((0.6, 0.0, 0.0), (-0.6, 0.0, 0.0), (0.0, 0.6, 0.0), (0.0, -0.6, 0.0),
             (0.0, 0.0, 0.025), (0.0, 0.0, -0.025))


def _polish(pair: Pair, best: _Scored, pts: FloatArray, a_normals: FloatArray) -> _Scored:
    """Restart refinement around the best hypothesis; keep the best local optimum.

    ICP from a coarse start can settle a metre or a degree or two from the true
    optimum; restarting from perturbations (about B's centre) and keeping the
    highest quality fixes that.
    """
    centre = pair.b_corners.mean(axis=0)
    out = best
    for dx, dy, dth in _RESTARTS:
        c, s = np.cos(dth), np.sin(dth)
        step = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        step[:2, 2] = centre - step[:2, :2] @ centre + (dx, dy)
        cand = _refine_one(pair, pts, a_normals, best.local @ step, best.source)
        if cand.stats.quality > out.stats.quality:
            out = cand
    return out


def _select(pair: Pair, hyps: list[Hypothesis], n: int) -> list[Hypothesis]:
    """The first ``n`` hypotheses that are pairwise distinct (by B's corner motion)."""
    chosen: list[tuple[Hypothesis, FloatArray]] = []
    half = 0.5 * pair.config.distinct_distance
    for h in hyps:
        m = pair.to_local(h.transform)
        if all(pair.displacement(m, c) > half for _, c in chosen):
            chosen.append((h, m))
        if len(chosen) == n:
            break
    return [h for h, _ in chosen]


def evaluate(pair: Pair, methods: tuple[str, ...]) -> tuple[list[_Scored], int]:
    """Refined and scored hypotheses of ``methods`` (best quality first), and the count."""
    cfg = pair.config
    pts = sample_points(pair.b, cfg.icp_points, cfg.seed)
    a_normals = normals(pair.a)
    scored: list[_Scored] = []
    total = 0
    for name in methods:
        hyps = METHODS[name](pair)
        total += len(hyps)
        n = cfg.refine_top if name == "hough" else cfg.feature_max_hypotheses
        scored.extend(_refine(pair, _select(pair, hyps, n), pts, a_normals))
    if scored:
        scored.sort(key=lambda s: _rank(pair, s))
        scored[0] = _polish(pair, scored[0], pts, a_normals)
        scored.sort(key=lambda s: _rank(pair, s))
    return scored, total


def _rank(pair: Pair, s: _Scored) -> tuple[bool, float]:
    """Sort key: admissible hypotheses first, then by quality (best first).

    A hypothesis is admissible when it passes every check of verification but the
    margin (:func:`mrgs.fusion.verify.decide` with margin 1): one that cannot be
    accepted whatever its runner-ups (a placement of B barely touching A, say, whose
    few walls match and none conflicts) must not displace one that can. The margin
    is still taken over every distinct hypothesis, admissible or not, so a pair
    whose inadmissible hypotheses carry as much net evidence stays ambiguous.
    """
    reason = decide(s.stats, 1.0, s.constraint, pair.resolution, pair.config)
    return (bool(reason), -s.stats.quality)


def _margin(pair: Pair, scored: list[_Scored]) -> float:
    """How far the best hypothesis stands above this pair's wrong hypotheses.

    ``1 - max(E_k, 0) / E_1`` over the refined hypotheses ``k`` that are
    *structurally distinct* from the best (some corner of B moves more than
    ``distinct_distance``), ``E = matched - conflicts`` the net wall evidence: every
    distinct local optimum of the global search is a sample of what a wrong
    placement of these two maps can score, with their noise, wall thickness and
    repetitiveness. 0 when ``E_1 <= 0``; 1 when no distinct hypothesis has any.
    """
    best = scored[0]
    e1 = best.stats.evidence
    if e1 <= 0:
        return 0.0
    others = [s.stats.evidence for s in scored[1:]
              if pair.displacement(best.local, s.local) > pair.config.distinct_distance]
    return float(1.0 - max(0.0, *others) / e1) if others else 1.0


def _check(grid: object, name: str) -> OccupancyGrid:
    if not isinstance(grid, OccupancyGrid):
        raise FusionError(f"map {name} must be an OccupancyGrid, got {type(grid).__name__}")
    return grid


def align(a: OccupancyGrid, b: OccupancyGrid, method: str = "auto",
          config: FusionConfig | None = None) -> Alignment:
    """Find the transform that maps B's world frame into A's world frame.

    Maps of different resolutions are supported: the finer one is resampled to
    the coarser resolution (occupied wins when coarsening), and the alignment and
    its scores are computed there. The transform is between world frames, so it
    does not depend on that choice.

    Args:
        a: The reference map.
        b: The map to place on A.
        method: ``"auto"`` (pool every method in :data:`AUTO`) or a key of :data:`METHODS`.
        config: Thresholds and tuning; defaults to :class:`FusionConfig()`.

    Returns:
        The verified alignment, or a rejected one whose ``reason`` says why (also
        for empty or all-unknown maps).

    Raises:
        FusionError: ``method`` is unknown or an argument is not a grid.
    """
    a, b = _check(a, "A"), _check(b, "B")
    cfg = config if config is not None else FusionConfig()
    if method == "auto":
        methods = AUTO
    elif method in METHODS:
        methods = (method,)
    else:
        known = ", ".join(["auto", *METHODS])
        raise FusionError(f"unknown alignment method {method!r} (known: {known})")
    va, vb = views(a, b)
    for view, name in ((va, "A"), (vb, "B")):
        if view.n_known == 0:
            return _rejected(method, f"map {name} has no known cells")
        if view.points.shape[0] < _MIN_OCCUPIED:
            return _rejected(method, f"map {name} has fewer than {_MIN_OCCUPIED} "
                             "occupied cells")
    pair = Pair(va, vb, cfg)
    scored, total = evaluate(pair, methods)
    if not scored:
        return _rejected(method, "no hypothesis was found", total)
    best = scored[0]
    margin = _margin(pair, scored)
    reason = decide(best.stats, margin, best.constraint, pair.resolution, cfg)
    used = best.source if method != "auto" else f"auto:{best.source}"
    return Alignment(
        transform=best.world, accepted=not reason, acceptance=best.stats.acceptance,
        overlap=best.stats.overlap, margin=margin, method=used, reason=reason,
        candidates=total,
    )


