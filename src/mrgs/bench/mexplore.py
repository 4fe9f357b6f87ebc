"""A re-creation of m-explore's ``multirobot_map_merge`` estimation, the baseline.

As in its ``MergingPipeline::estimateTransforms``: each grid's int8 cells are
read as an 8-bit image (unknown -1 becomes 255, free 0, occupied 100), AKAZE
features are computed (``cv::detail::computeImageFeatures``), matched with
``AffineBestOf2NearestMatcher(full_affine=false, try_gpu=false, match_conf=0.3,
num_matches_thresh1=6)``, whose confidence is ``inliers / (8 + 0.3 · matches)``;
``leaveBiggestComponent`` keeps the pair only with confidence ≥ 1.0 (its default
``estimation_confidence``); then ``AffineBasedEstimator`` and
``BundleAdjusterAffinePartial`` give the image transform, which is a similarity
(its small scale is dropped when converting to a rigid transform).
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from mrgs.fusion import Alignment
from mrgs.fusion.frames import pixel_to_local, world_transform
from mrgs.geometry import Pose2
from mrgs.grid import OccupancyGrid

__all__ = ["CONFIDENCE", "mexplore_align"]

#: m-explore's default ``estimation_confidence``.
CONFIDENCE = 1.0


def _rejected(reason: str) -> Alignment:
    return Alignment(Pose2(), False, 0.0, 0.0, 0.0, "mexplore", reason, 0)


def mexplore_align(a: OccupancyGrid, b: OccupancyGrid) -> Alignment:
    """Estimate B's world frame in A's the way m-explore does (accepted iff confident).

    ``acceptance`` holds the matcher's confidence; ``overlap`` and ``margin`` are 0.
    Maps of different resolutions are rejected (m-explore assumes one resolution), and
    so is a pair on which OpenCV's estimator fails an assertion (as m-explore's would).
    """
    try:
        return _mexplore(a, b)
    except cv2.error as exc:
        return _rejected(f"OpenCV error: {str(exc).splitlines()[-1][:80]}")


def _mexplore(a: OccupancyGrid, b: OccupancyGrid) -> Alignment:
    if not math.isclose(a.resolution, b.resolution, rel_tol=1e-6):
        return _rejected("different resolutions")
    images = [g.data.view(np.uint8) for g in (a, b)]
    finder = cv2.AKAZE.create()
    feats = [cv2.detail.computeImageFeatures2(finder, img) for img in images]
    if any(len(f.keypoints) < 2 for f in feats):
        return _rejected("too few features")
    matcher = cv2.detail.AffineBestOf2NearestMatcher(False, False, 0.3, 6)
    matches = matcher.apply2(feats)
    conf = float(matches[1].confidence)
    kept = cv2.detail.leaveBiggestComponent(feats, matches, CONFIDENCE)
    if len(kept) < 2:
        return Alignment(Pose2(), False, conf, 0.0, 0.0, "mexplore",
                         f"confidence {conf:.2f} < {CONFIDENCE:g}", 1)
    ok, cams = cv2.detail.AffineBasedEstimator().apply(feats, matches, [])
    if not ok:
        return _rejected("estimator failed")
    for cam in cams:
        cam.R = cam.R.astype(np.float32)
    adjuster = cv2.detail.BundleAdjusterAffinePartial()
    adjuster.setConfThresh(CONFIDENCE)
    ok, adjusted = adjuster.apply(feats, matches, cams)
    if ok:
        cams = adjusted
    r0, r1 = (np.asarray(c.R, np.float64) for c in cams)
    if not (np.isfinite(r1).all() and abs(np.linalg.det(r1)) > 1e-12):
        return _rejected("degenerate camera estimate")  # m-explore's would be garbage too
    b_to_a = np.linalg.inv(r1) @ r0
    s = math.hypot(b_to_a[0, 0], b_to_a[1, 0])
    rigid = b_to_a.copy()
    rigid[:2, :2] /= s if s > 0 else 1.0
    px = pixel_to_local(a.resolution)
    local = px @ rigid @ np.linalg.inv(px)
    return Alignment(world_transform(a, b, local), True, conf, 0.0, 0.0, "mexplore", "", 1)
