"""The second method: AKAZE features on wall images, rigid RANSAC (no scale).

Independent of the Hough spectrum. Keypoints and binary descriptors come from
OpenCV's AKAZE (Alcantarilla et al. 2013) on an image of each map's walls; matches
pass Lowe's ratio test; a rigid motion (rotation + translation, scale fixed at 1)
is fitted by RANSAC from two-point samples, rejecting samples whose point
distances differ (a rigid motion preserves them), and refitted on its inliers by
Kabsch. Sequential RANSAC (remove the inliers, repeat) yields several distinct
hypotheses for verification to choose from.
"""

from __future__ import annotations

import cv2
import numpy as np

from mrgs.fusion.pair import Pair
from mrgs.fusion.prepare import MapView
from mrgs.fusion.refine import kabsch
from mrgs.fusion.types import Hypothesis
from mrgs.geometry import FloatArray

__all__ = ["feature_hypotheses", "wall_image"]

_RATIO = 0.85
_INLIER_PX = 3.0
_ITERATIONS = 800
_MIN_INLIERS = 6
_MAX_KEYPOINTS = 4000


def wall_image(view: MapView) -> np.ndarray:
    """8-bit image of the map: occupied cells black on white, lightly blurred."""
    img = np.full(view.grid.shape, 255, np.uint8)
    img[view.occupied] = 0
    img[(view.grid.data < 0)] = 160
    out: np.ndarray = cv2.GaussianBlur(img, (3, 3), 0)
    return out


def _features(view: MapView) -> tuple[FloatArray, np.ndarray | None]:
    """AKAZE keypoints (pixel coordinates) and descriptors of one view (computed once)."""
    return view.memo("akaze", lambda: _detect(view))


def _detect(view: MapView) -> tuple[FloatArray, np.ndarray | None]:
    akaze = cv2.AKAZE.create(threshold=0.0005)
    kps, desc = akaze.detectAndCompute(wall_image(view), None)
    if desc is None or len(kps) < 2:
        return np.zeros((0, 2)), None
    if len(kps) > _MAX_KEYPOINTS:
        order = np.argsort([-k.response for k in kps])[:_MAX_KEYPOINTS]
        kps = [kps[i] for i in order]
        desc = desc[order]
    pts = np.array([k.pt for k in kps], np.float64)
    return pts, desc


def _ransac(src: FloatArray, dst: FloatArray, rng: np.random.Generator,
            ) -> tuple[FloatArray, np.ndarray] | None:
    m = src.shape[0]
    if m < _MIN_INLIERS:
        return None
    i = rng.integers(0, m, _ITERATIONS)
    j = rng.integers(0, m, _ITERATIONS)
    vb = src[j] - src[i]
    va = dst[j] - dst[i]
    lb, la = np.hypot(*vb.T), np.hypot(*va.T)
    ok = (i != j) & (lb > 5.0) & (np.abs(la - lb) < _INLIER_PX)
    if not ok.any():
        return None
    i, vb, va = i[ok], vb[ok], va[ok]
    th = np.arctan2(va[:, 1], va[:, 0]) - np.arctan2(vb[:, 1], vb[:, 0])
    c, s = np.cos(th), np.sin(th)
    tx = dst[i, 0] - (c * src[i, 0] - s * src[i, 1])
    ty = dst[i, 1] - (s * src[i, 0] + c * src[i, 1])
    px = c[:, None] * src[:, 0] - s[:, None] * src[:, 1] + tx[:, None]
    py = s[:, None] * src[:, 0] + c[:, None] * src[:, 1] + ty[:, None]
    err = np.hypot(px - dst[:, 0], py - dst[:, 1])
    counts = (err < _INLIER_PX).sum(axis=1)
    k = int(np.argmax(counts))
    inliers = err[k] < _INLIER_PX
    if int(inliers.sum()) < _MIN_INLIERS:
        return None
    model = kabsch(src[inliers], dst[inliers])
    moved = src @ model[:2, :2].T + model[:2, 2]
    inliers = np.hypot(*(moved - dst).T) < _INLIER_PX
    if int(inliers.sum()) < _MIN_INLIERS:
        return None
    return kabsch(src[inliers], dst[inliers]), inliers


def feature_hypotheses(pair: Pair) -> list[Hypothesis]:
    """Hypotheses of the feature method, most RANSAC inliers first."""
    pa, da = _features(pair.a)
    pb, db = _features(pair.b)
    if da is None or db is None:
        return []
    matcher = cv2.BFMatcher(cv2.NORM_HAMMING)
    knn = matcher.knnMatch(db, da, k=2)
    good = [m[0] for m in knn if len(m) == 2 and m[0].distance < _RATIO * m[1].distance]
    if len(good) < _MIN_INLIERS:
        return []
    src = pb[[g.queryIdx for g in good]]
    dst = pa[[g.trainIdx for g in good]]
    rng = np.random.default_rng(pair.config.seed)
    out: list[Hypothesis] = []
    for _ in range(pair.config.feature_max_hypotheses):
        found = _ransac(src, dst, rng)
        if found is None:
            break
        model, inliers = found
        out.append(Hypothesis(pair.pixel_to_world(model), "features", float(inliers.sum())))
        src, dst = src[~inliers], dst[~inliers]
    return out
