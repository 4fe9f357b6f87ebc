"""Refinement of a hypothesis by trimmed point-to-point ICP on occupied cells.

Each iteration pairs B's occupied cell centres with their nearest occupied cell
centre of A within a shrinking gate and refits the rigid transform in closed form
(Kabsch / Arun et al. 1987: SVD of the cross-covariance), which gives sub-cell and
sub-degree accuracy from many cells.
"""

from __future__ import annotations

import cv2
import numpy as np
import numpy.typing as npt

from mrgs.fusion.prepare import MapView
from mrgs.geometry import FloatArray

__all__ = ["icp", "kabsch", "normals", "point_to_line", "sample_points"]


def kabsch(src: FloatArray, dst: FloatArray) -> FloatArray:
    """Least-squares rigid 3x3 matrix mapping ``src`` points onto ``dst`` points.

    In 2-D the SVD solution has a closed form: with the cross-covariance
    ``H = Σ (s - s̄)(d - d̄)ᵀ``, the optimal rotation angle is
    ``atan2(H_xy - H_yx, H_xx + H_yy)`` (a proper rotation, never a reflection).
    """
    n = src.shape[0]
    cs, cd = src.sum(axis=0) / n, dst.sum(axis=0) / n
    h = src.T @ dst - n * np.outer(cs, cd)
    th = np.arctan2(h[0, 1] - h[1, 0], h[0, 0] + h[1, 1])
    c, s = np.cos(th), np.sin(th)
    m = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    m[:2, 2] = cd - m[:2, :2] @ cs
    return m


def sample_points(view: MapView, n: int, seed: int) -> FloatArray:
    """At most ``n`` of the view's occupied points, chosen deterministically."""
    pts = view.points
    if pts.shape[0] <= n:
        return pts
    rng = np.random.default_rng(seed)
    out: FloatArray = pts[np.sort(rng.choice(pts.shape[0], n, replace=False))]
    return out


def icp(a: MapView, b_points: FloatArray, initial: FloatArray, gate: float,
        final_gate: float, iterations: int) -> tuple[FloatArray, float]:
    """Refine a local transform (B local metres into A local metres) by ICP.

    Args:
        a: View of A (its nearest-occupied-cell lookup is used; B points on A's unknown
            cells are not paired).
        b_points: Occupied points of B in its local frame.
        initial: Initial 3x3 transform.
        gate: Initial pairing distance in metres.
        final_gate: Final pairing distance (reached geometrically).
        iterations: Iteration count.

    Returns:
        The refined transform and the share of B points paired at the final gate.
    """
    m = initial.copy()
    if b_points.shape[0] < 3 or a.points.shape[0] < 3:
        return m, 0.0
    ratio = (final_gate / gate) ** (1.0 / max(iterations - 1, 1))
    g = gate
    paired = 0.0
    for _ in range(iterations):
        moved = b_points @ m[:2, :2].T + m[:2, 2]
        dist, idx = a.nearest(moved, g)
        ok = np.isfinite(dist)
        paired = float(ok.mean())
        if int(ok.sum()) < 3:
            break
        new = kabsch(b_points[ok], a.points[idx[ok]])
        step = float(np.abs(new - m).max())
        m = new
        if step < 1e-5 and g <= final_gate * 1.01:
            break
        g = max(final_gate, g * ratio)
    return m, paired


def normals(view: MapView, radius: int = 2) -> FloatArray:
    """``(N, 2)`` unit normals of the view's occupied points (PCA of their neighbourhood).

    The second moments of the occupied cells in each point's ``(2r+1)²`` window come
    from six small correlations of the occupancy image (no neighbour search); the
    normal is perpendicular to the covariance's major axis
    (``φ = ½ atan2(2 c_xy, c_xx − c_yy)``): across the wall the cells are spread least.
    """
    rows, cols = np.nonzero(view.occupied)
    if rows.size == 0:
        return np.zeros((0, 2))
    occ = view.occupied.astype(np.float32)
    r = np.arange(-radius, radius + 1, dtype=np.float32)
    dx = np.tile(r, (r.size, 1))
    dy = np.ascontiguousarray(dx.T)

    def window_sum(kernel: npt.NDArray[np.float32]) -> FloatArray:
        out = cv2.filter2D(occ, cv2.CV_32F, kernel, borderType=cv2.BORDER_CONSTANT)
        return np.asarray(out[rows, cols], np.float64)

    s0 = window_sum(np.ones_like(dx))
    mx, my = window_sum(dx) / s0, window_sum(dy) / s0
    cxx = window_sum(dx * dx) / s0 - mx * mx
    cyy = window_sum(dy * dy) / s0 - my * my
    cxy = window_sum(dx * dy) / s0 - mx * my
    phi = 0.5 * np.arctan2(2.0 * cxy, cxx - cyy)
    return np.column_stack((-np.sin(phi), np.cos(phi)))


def point_to_line(a: MapView, a_normals: FloatArray, b_points: FloatArray,
                  initial: FloatArray, gate: float, iterations: int,
                  ) -> tuple[FloatArray, float]:
    """Refine a local transform by point-to-line ICP (Censi 2008's PL-ICP metric).

    Each B point is paired with its nearest A point within ``gate`` and the
    distance along that point's wall normal is minimised (Gauss-Newton on
    ``(tx, ty, θ)``, linearised about the moved points' centroid). Walls constrain
    the motion across them and leave it free along them, which removes the
    cell-centre bias of point-to-point pairing.

    Returns:
        The refined transform and the *constraint*: the smallest eigenvalue of
        ``Σ n nᵀ`` over the paired points, i.e. how many paired wall points pin
        the translation down in its weakest direction (few in a straight corridor).
    """
    m = initial.copy()
    weak = 0.0
    for _ in range(iterations):
        moved = b_points @ m[:2, :2].T + m[:2, 2]
        dist, idx = a.nearest(moved, gate)
        ok = np.isfinite(dist)
        if int(ok.sum()) < 10:
            break
        q = moved[ok]
        n = a_normals[idx[ok]]
        weak = _smallest_eigenvalue(n)
        r = np.einsum("ij,ij->i", n, q - a.points[idx[ok]])
        c = q.mean(axis=0)
        d = q - c
        jac = np.column_stack((n[:, 0], n[:, 1], n[:, 1] * d[:, 0] - n[:, 0] * d[:, 1]))
        h = jac.T @ jac + 1e-9 * np.eye(3)
        dx = -np.linalg.solve(h, jac.T @ r)
        cth, sth = np.cos(dx[2]), np.sin(dx[2])
        step = np.eye(3)
        step[:2, :2] = [[cth, -sth], [sth, cth]]
        step[:2, 2] = c - step[:2, :2] @ c + dx[:2]
        m = step @ m
        if abs(dx[2]) < 1e-6 and float(np.hypot(dx[0], dx[1])) < 1e-5:
            break
    return m, weak


def _smallest_eigenvalue(n: FloatArray) -> float:
    """Smallest eigenvalue of the symmetric 2x2 ``nᵀ n`` (closed form)."""
    a = float(n[:, 0] @ n[:, 0])
    c = float(n[:, 1] @ n[:, 1])
    b = float(n[:, 0] @ n[:, 1])
    return 0.5 * (a + c) - float(np.hypot(0.5 * (a - c), b))
