"""Tracking: re-verify and refine a known alignment on newer maps of the same two robots.

A global search (:func:`mrgs.fusion.align`) is needed the first time two robots' maps are
aligned. Afterwards their map frames stay fixed, so the transform only needs refining as
the maps grow: ICP and point-to-line refinement start from the earlier transform, and the
result is verified with every test of :func:`mrgs.fusion.verify.decide` except the margin
over a runner-up (the earlier, verified alignment already established that), with the
acceptance and consistency thresholds lowered by ``track_hysteresis``. It costs a small
fraction of a global search.
"""

from __future__ import annotations

from dataclasses import replace

from mrgs.fusion.align import _MIN_OCCUPIED, _refine_one, _rejected
from mrgs.fusion.pair import Pair, views
from mrgs.fusion.refine import normals, sample_points
from mrgs.fusion.types import Alignment, FusionConfig
from mrgs.fusion.verify import decide
from mrgs.geometry import Pose2
from mrgs.grid import OccupancyGrid

__all__ = ["track"]


def track(a: OccupancyGrid, b: OccupancyGrid, prior: Pose2,
          config: FusionConfig | None = None) -> Alignment:
    """Refine ``prior`` (B's world frame into A's) on the maps and verify it.

    Returns:
        An alignment with method ``"track"``: accepted when the refined transform passes
        the overlap, acceptance, wall, consistency and constraint tests; else rejected
        with the reason. Never raises for empty maps.
    """
    cfg = config if config is not None else FusionConfig()
    cfg = replace(cfg, min_acceptance=cfg.min_acceptance - cfg.track_hysteresis,
                  min_consistency=cfg.min_consistency - cfg.track_hysteresis)
    va, vb = views(a, b)
    for view, name in ((va, "A"), (vb, "B")):
        if view.n_known == 0:
            return _rejected("track", f"map {name} has no known cells")
        if view.points.shape[0] < _MIN_OCCUPIED:
            return _rejected("track", f"map {name} has fewer than {_MIN_OCCUPIED} "
                             "occupied cells")
    pair = Pair(va, vb, cfg)
    pts = sample_points(pair.b, cfg.icp_points, cfg.seed)
    best = _refine_one(pair, pts, normals(pair.a), pair.to_local(prior), "track")
    reason = decide(best.stats, 1.0, best.constraint, pair.resolution, cfg)
    return Alignment(
        transform=best.world, accepted=not reason, acceptance=best.stats.acceptance,
        overlap=best.stats.overlap, margin=1.0, method="track", reason=reason,
        candidates=1,
    )
