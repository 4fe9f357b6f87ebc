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
5. An alignment that passes is checked once more against the runner-ups that the
   search with the maps swapped proposes (:func:`_other_side`): the methods are not
   symmetric, and a wrong placement that one side's search ranks first can stand
   alone there while the other side finds a rival of almost as much evidence.
"""

from __future__ import annotations

from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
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


def evaluate(pair: Pair, methods: tuple[str, ...], pts: FloatArray, a_normals: FloatArray
             ) -> tuple[list[_Scored], int]:
    """Refined and scored hypotheses of ``methods`` (best quality first, the best
    polished), and the count; ``pts``: B's sampled points, ``a_normals``: A's normals."""
    scored, total = _refined(pair, methods, pts, a_normals)
    return _polished(pair, scored, pts, a_normals), total


def _refined(pair: Pair, methods: tuple[str, ...], pts: FloatArray, a_normals: FloatArray
             ) -> tuple[list[_Scored], int]:
    """The methods' distinct hypotheses refined and scored (best first), and the count."""
    scored: list[_Scored] = []
    total = 0
    for name, hyps in _proposals(pair, methods):
        total += len(hyps)
        scored.extend(_refine(pair, _select(pair, hyps, _kept(pair.config, name)), pts,
                              a_normals))
    scored.sort(key=lambda s: _rank(pair, s))
    return scored, total


def _polished(pair: Pair, scored: list[_Scored], pts: FloatArray, a_normals: FloatArray
              ) -> list[_Scored]:
    if scored:
        scored = [_polish(pair, scored[0], pts, a_normals), *scored[1:]]
        scored.sort(key=lambda s: _rank(pair, s))
    return scored


#: Runs the other methods' proposals beside the first one's (OpenCV and numpy release the
#: GIL in their kernels, so on two or more cores the wall time is the longest method's).
_POOL = ThreadPoolExecutor(max_workers=2, thread_name_prefix="mrgs-propose")


Proposals = list[tuple[str, list[Hypothesis]]]


def _proposals(pair: Pair, methods: tuple[str, ...]) -> Proposals:
    """Each method's hypotheses, in ``methods`` order (the same as run one by one)."""
    later: list[tuple[str, Future[list[Hypothesis]]]] = [
        (name, _POOL.submit(METHODS[name], pair)) for name in methods[1:]]
    first = [(methods[0], METHODS[methods[0]](pair))] if methods else []
    return first + [(name, f.result()) for name, f in later]


def _in_turn(pair: Pair, methods: tuple[str, ...]) -> Proposals:
    """:func:`_proposals` one method after the other (for a task of the pool itself)."""
    return [(name, METHODS[name](pair)) for name in methods]


def _kept(cfg: FusionConfig, method: str) -> int:
    """How many distinct hypotheses of ``method`` are refined."""
    return cfg.refine_top if method == "hough" else cfg.feature_max_hypotheses


def _other_side(pair: Pair, scored: list[_Scored], proposals: Proposals,
                pts: FloatArray, a_normals: FloatArray) -> list[_Scored]:
    """Local optima that the search from A's side finds, scored as this pair's.

    The methods are not symmetric: the Hough translation search correlates B rotated onto
    A, pooled to coarse cells, and keeps the best few peaks; the feature matches pass the
    ratio test from B's keypoints to A's. Swapping the maps proposes other placements.
    Each distinct hypothesis of the swapped pair
    that none of ``scored`` already starts from (within half ``distinct_distance``) is
    inverted and refined here, B onto A, so that its evidence is comparable with the
    best's. ``proposals``: the methods' hypotheses for the swapped pair
    (:func:`_swapped`). The views (and their per-map spectra and keypoints) are shared.
    """
    cfg = pair.config
    swapped = _swapped(pair)
    half = 0.5 * cfg.distinct_distance
    done = [s.local for s in scored]
    out: list[_Scored] = []
    for name, hyps in proposals:
        for h in _select(swapped, hyps, _kept(cfg, name)):
            m = pair.to_local(h.transform.inverse())
            if all(pair.displacement(m, d) > half for d in done):
                done.append(m)
                out.append(_refine_one(pair, pts, a_normals, m, f"{h.source}-swapped"))
    return out


def _swapped(pair: Pair) -> Pair:
    """The same problem with the maps' roles swapped (A placed onto B)."""
    return Pair(pair.b, pair.a, pair.config)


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
    ``scored[0]`` is the best; the rest may include the other side's optima
    (:func:`_other_side`).
    """
    best = scored[0]
    e1 = best.stats.evidence
    if e1 <= 0:
        return 0.0
    others = [s.stats.evidence for s in scored[1:]
              if pair.displacement(best.local, s.local) > pair.config.distinct_distance]
    return float(1.0 - max(0.0, *others) / e1) if others else 1.0


def _reason(pair: Pair, scored: list[_Scored]) -> str:
    """Why the best of ``scored`` is rejected (``""``: accepted), margin over the rest."""
    best = scored[0]
    return decide(best.stats, _margin(pair, scored), best.constraint, pair.resolution,
                  pair.config)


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
    pts = sample_points(pair.b, cfg.icp_points, cfg.seed)
    a_normals = normals(pair.a)
    scored, total = _refined(pair, methods, pts, a_normals)
    if not scored:
        return _rejected(method, "no hypothesis was found", total)
    # The swapped pair's proposals are needed only if the best passes; when it already
    # passes before polishing, they are computed beside the polish.
    early = (_POOL.submit(_in_turn, _swapped(pair), methods)
             if not _reason(pair, scored) else None)
    scored = _polished(pair, scored, pts, a_normals)
    best = scored[0]
    reason = _reason(pair, scored)
    if not reason:   # only an acceptance can change: the runner-ups of both sides
        proposals = (early.result() if early is not None
                     else _proposals(_swapped(pair), methods))
        scored = [*scored, *_other_side(pair, scored, proposals, pts, a_normals)]
        reason = _reason(pair, scored)
    margin = _margin(pair, scored)
    used = best.source if method != "auto" else f"auto:{best.source}"
    return Alignment(
        transform=best.world, accepted=not reason, acceptance=best.stats.acceptance,
        overlap=best.stats.overlap, margin=margin, method=used, reason=reason,
        candidates=total,
    )


