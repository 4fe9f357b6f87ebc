"""SE(2) pose-graph optimisation (Grisetti et al. 2010, "A tutorial on graph-based SLAM").

Nodes are poses ``x_i = (x, y, theta)``; an edge ``<i, j, z_ij, Omega_ij>`` says that
pose ``j`` seen from pose ``i`` is ``z_ij`` with information ``Omega_ij``. The
optimiser minimises the tutorial's objective ``F(x) = sum e_ij^T Omega_ij e_ij``
(eq. 3-4) with the 2-D error function

    e_ij = t2v(Z_ij^-1 (X_i^-1 X_j))
         = [ R_z^T (R_i^T (t_j - t_i) - t_z) ;  theta_j - theta_i - theta_z ]

and its Jacobians (tutorial, Sec. "2D SLAM")

    A_ij = de/dx_i = [[-R_z^T R_i^T,  R_z^T dR_i^T/dtheta (t_j - t_i)], [0 0 -1]]
    B_ij = de/dx_j = [[ R_z^T R_i^T,  0], [0 0 1]].

Each Levenberg–Marquardt (or Gauss–Newton) step accumulates the sparse system
``H = sum J^T Omega J``, ``b = sum J^T Omega e`` of the tutorial's Algorithm 1 for
all edges at once with numpy, fixes the first pose (the gauge, Sec. "Least
squares on a manifold" notes that H is rank-deficient otherwise), solves
``(H + lambda I) dx = -b`` with SuperLU, and applies ``x <- x + dx`` (``⊞`` on
SE(2) with the angle wrapped). The damping follows Nielsen's gain-ratio rule.

Raw odometry can be off by tens of degrees (Intel: 39° mean relation error), which
traps Gauss–Newton and LM in local minima; :func:`initial_guess` therefore starts
from a linear LAGO-style estimate (orientations first, then positions). On the
13,631-node Intel graph that converges in about 10 iterations (a few seconds);
from the raw odometry LM does not converge in 100.

Public API::

    edges = Edges.concat([odometry_edges(poses), relation_edges(i, j, z)])
    new_poses, report = optimize(poses, edges)
    trans, rot = relation_errors(new_poses, i, j, z)   # Kümmerle et al. 2009 metric
    scans2, report = correct_scans(scans, relations)   # a whole raw log, in one call
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np
import numpy.typing as npt

from mrgs.errors import GeometryError
from mrgs.geometry import FloatArray

if TYPE_CHECKING:
    from mrgs.io.carmen import Scans
    from mrgs.io.relations import Relations

__all__ = [
    "DEFAULT_NOISE",
    "Edges",
    "OdometryNoise",
    "OptimizationReport",
    "between",
    "chi2",
    "compose",
    "correct_scans",
    "initial_guess",
    "odometry_edges",
    "optimize",
    "relation_edges",
    "relation_errors",
]

IntArray = npt.NDArray[np.int64]
_TWO_PI = 2.0 * math.pi


def _wrap(theta: FloatArray) -> FloatArray:
    out: FloatArray = (theta + math.pi) % _TWO_PI - math.pi
    return out


def _check_poses(poses: npt.ArrayLike, what: str) -> FloatArray:
    p = np.asarray(poses, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise GeometryError(f"{what} must have shape (N, 3), got {p.shape}")
    if not np.isfinite(p).all():
        raise GeometryError(f"{what} holds NaN or infinite values")
    return p


def between(a: npt.ArrayLike, b: npt.ArrayLike) -> FloatArray:
    """Row-wise ``a^-1 ∘ b``: pose ``b`` expressed in the frame of pose ``a``."""
    pa, pb = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    c, s = np.cos(pa[..., 2]), np.sin(pa[..., 2])
    dx, dy = pb[..., 0] - pa[..., 0], pb[..., 1] - pa[..., 1]
    out: FloatArray = np.stack((c * dx + s * dy, -s * dx + c * dy,
                                _wrap(pb[..., 2] - pa[..., 2])), axis=-1)
    return out


def compose(a: npt.ArrayLike, b: npt.ArrayLike) -> FloatArray:
    """Row-wise ``a ∘ b`` (``b`` given in the frame of ``a``)."""
    pa, pb = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    c, s = np.cos(pa[..., 2]), np.sin(pa[..., 2])
    out: FloatArray = np.stack((pa[..., 0] + c * pb[..., 0] - s * pb[..., 1],
                                pa[..., 1] + s * pb[..., 0] + c * pb[..., 1],
                                _wrap(pa[..., 2] + pb[..., 2])), axis=-1)
    return out


@dataclass(frozen=True, eq=False)
class Edges:
    """Pose-graph constraints as ``(M, ...)`` arrays.

    Attributes:
        i: ``(M,)`` index of the reference pose.
        j: ``(M,)`` index of the other pose.
        z: ``(M, 3)`` measured pose of ``j`` in the frame of ``i``.
        info: ``(M, 3, 3)`` symmetric positive-definite information matrices.
    """

    i: IntArray
    j: IntArray
    z: FloatArray
    info: FloatArray

    def __post_init__(self) -> None:
        m = self.i.shape[0]
        if self.i.shape != (m,) or self.j.shape != (m,):
            raise GeometryError(f"Edges.i/j must be (M,) arrays, got {self.i.shape} and "
                                f"{self.j.shape}")
        if self.z.shape != (m, 3) or self.info.shape != (m, 3, 3):
            raise GeometryError(f"Edges.z / Edges.info must be ({m}, 3) / ({m}, 3, 3), got "
                                f"{self.z.shape} / {self.info.shape}")
        if not (np.isfinite(self.z).all() and np.isfinite(self.info).all()):
            raise GeometryError("Edges hold NaN or infinite measurements or information")
        if m and (self.i == self.j).any():
            k = int(np.argmax(self.i == self.j))
            raise GeometryError(f"edge {k} links pose {self.i[k]} to itself")

    def __len__(self) -> int:
        return int(self.i.shape[0])

    @classmethod
    def concat(cls, parts: Sequence[Edges]) -> Edges:
        """All edges of ``parts``, in order."""
        if not parts:
            return cls(np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros((0, 3)),
                       np.zeros((0, 3, 3)))
        return cls(np.concatenate([p.i for p in parts]), np.concatenate([p.j for p in parts]),
                   np.concatenate([p.z for p in parts]), np.concatenate([p.info for p in parts]))


def _diag_info(sigma_xy: FloatArray, sigma_theta: FloatArray) -> FloatArray:
    info = np.zeros((len(sigma_xy), 3, 3))
    info[:, 0, 0] = info[:, 1, 1] = 1.0 / sigma_xy**2
    info[:, 2, 2] = 1.0 / sigma_theta**2
    return info


class OdometryNoise(NamedTuple):
    """Standard deviations of one odometry step, growing with the motion.

    ``sigma_xy = xy0 + xy_per_m * d`` and
    ``sigma_theta = theta0 + theta_per_rad * |dtheta| + theta_per_m * d`` for a step
    of ``d`` metres and ``dtheta`` radians (the usual proportional motion model).
    """

    xy0: float = 0.01
    xy_per_m: float = 0.1
    theta0: float = math.radians(0.5)
    theta_per_rad: float = 0.1
    theta_per_m: float = math.radians(2.0)


#: The default odometry noise model (tuned on the Intel, ACES, FR079 and CSAIL logs).
DEFAULT_NOISE = OdometryNoise()


def odometry_edges(poses: npt.ArrayLike, noise: OdometryNoise = DEFAULT_NOISE) -> Edges:
    """Edges ``k -> k+1`` between consecutive poses, measured by the poses themselves.

    The information of each step is the inverse of the diagonal covariance of
    :class:`OdometryNoise`: long or sharp-turning steps are trusted less.
    """
    p = _check_poses(poses, "odometry poses")
    if len(p) < 2:
        return Edges.concat([])
    z = between(p[:-1], p[1:])
    d = np.hypot(z[:, 0], z[:, 1])
    sxy = noise.xy0 + noise.xy_per_m * d
    sth = noise.theta0 + noise.theta_per_rad * np.abs(z[:, 2]) + noise.theta_per_m * d
    if not (np.all(sxy > 0) and np.all(sth > 0)):
        raise GeometryError(f"odometry noise {noise} gives a non-positive standard deviation")
    k = np.arange(len(p) - 1, dtype=np.int64)
    return Edges(k, k + 1, z, _diag_info(sxy, sth))


def relation_edges(i: npt.ArrayLike, j: npt.ArrayLike, z: npt.ArrayLike,
                   sigma_xy: float = 0.02, sigma_theta: float = math.radians(0.5)) -> Edges:
    """Edges from known relative poses (e.g. ground-truth relations or loop closures)."""
    zz = np.asarray(z, dtype=np.float64).reshape(-1, 3)
    m = len(zz)
    if sigma_xy <= 0 or sigma_theta <= 0:
        raise GeometryError(f"relation sigmas must be positive, got {sigma_xy}, {sigma_theta}")
    return Edges(np.asarray(i, dtype=np.int64).reshape(m), np.asarray(j, dtype=np.int64)
                 .reshape(m), zz, _diag_info(np.full(m, sigma_xy), np.full(m, sigma_theta)))


def _errors(poses: FloatArray, edges: Edges) -> FloatArray:
    """``(M, 3)`` errors ``e_ij = t2v(Z_ij^-1 (X_i^-1 X_j))``."""
    return between(edges.z, between(poses[edges.i], poses[edges.j]))


def chi2(poses: npt.ArrayLike, edges: Edges) -> float:
    """``F(x) = sum_ij e_ij^T Omega_ij e_ij`` (tutorial eq. 3-4)."""
    e = _errors(_check_poses(poses, "poses"), edges)
    return float(np.einsum("mi,mij,mj->", e, edges.info, e))


def _linearise(poses: FloatArray, edges: Edges) -> tuple[FloatArray, FloatArray, FloatArray,
                                                         float]:
    """Errors, Jacobians ``A_ij``, ``B_ij`` of all edges and the total chi²."""
    pi, pj, z = poses[edges.i], poses[edges.j], edges.z
    ci, si = np.cos(pi[:, 2]), np.sin(pi[:, 2])
    cz, sz = np.cos(z[:, 2]), np.sin(z[:, 2])
    dx, dy = pj[:, 0] - pi[:, 0], pj[:, 1] - pi[:, 1]
    m = len(edges)
    # R_z^T R_i^T = R(-(theta_i + theta_z))
    cc, ss = np.cos(pi[:, 2] + z[:, 2]), np.sin(pi[:, 2] + z[:, 2])
    # R_i^T (t_j - t_i) and its derivative by theta_i
    lx, ly = ci * dx + si * dy, -si * dx + ci * dy
    dlx, dly = ly, -lx
    a = np.zeros((m, 3, 3))
    b = np.zeros((m, 3, 3))
    b[:, 0, 0], b[:, 0, 1], b[:, 1, 0], b[:, 1, 1] = cc, ss, -ss, cc
    a[:, :2, :2] = -b[:, :2, :2]
    a[:, 0, 2] = cz * dlx + sz * dly
    a[:, 1, 2] = -sz * dlx + cz * dly
    a[:, 2, 2], b[:, 2, 2] = -1.0, 1.0
    e = np.column_stack((cz * (lx - z[:, 0]) + sz * (ly - z[:, 1]),
                         -sz * (lx - z[:, 0]) + cz * (ly - z[:, 1]),
                         _wrap(pj[:, 2] - pi[:, 2] - z[:, 2])))
    total = float(np.einsum("mi,mij,mj->", e, edges.info, e))
    return e, a, b, total


def _normal_equations(n: int, edges: Edges, e: FloatArray, a: FloatArray, b: FloatArray
                      ) -> tuple[Any, FloatArray]:
    """Sparse ``H`` (3n x 3n, CSC) and ``b`` of Algorithm 1, built without a Python loop."""
    from scipy import sparse

    at_o = np.einsum("mki,mkl->mil", a, edges.info)
    bt_o = np.einsum("mki,mkl->mil", b, edges.info)
    blocks = np.stack((at_o @ a, at_o @ b, bt_o @ a, bt_o @ b))     # (4, M, 3, 3)
    r3 = np.arange(3)
    bi, bj = 3 * edges.i, 3 * edges.j
    row_base = np.stack((bi, bi, bj, bj))                            # (4, M)
    col_base = np.stack((bi, bj, bi, bj))
    rows = row_base[:, :, None, None] + r3[None, None, :, None]
    cols = col_base[:, :, None, None] + r3[None, None, None, :]
    rows, cols = np.broadcast_arrays(rows, cols)
    h = sparse.coo_matrix((blocks.ravel(), (rows.ravel(), cols.ravel())),
                          shape=(3 * n, 3 * n)).tocsc()
    rhs = np.zeros(3 * n)
    np.add.at(rhs, (bi[:, None] + r3).ravel(), np.einsum("mij,mj->mi", at_o, e).ravel())
    np.add.at(rhs, (bj[:, None] + r3).ravel(), np.einsum("mij,mj->mi", bt_o, e).ravel())
    return h, rhs


class OptimizationReport(NamedTuple):
    """What :func:`optimize` did.

    Attributes:
        nodes: Number of poses.
        edges: Number of constraints.
        iterations: Linear solves performed (accepted or rejected steps).
        chi2_initial: ``F(x)`` at the initial guess.
        chi2_final: ``F(x)`` at the result.
        converged: The relative chi² decrease fell below the tolerance.
        seconds: Wall-clock time of the optimisation.
    """

    nodes: int
    edges: int
    iterations: int
    chi2_initial: float
    chi2_final: float
    converged: bool
    seconds: float


def optimize(poses: npt.ArrayLike, edges: Edges, max_iterations: int = 100,
             tolerance: float = 1e-6, method: str = "lm", anchor: int = 0,
             init: str = "lago") -> tuple[FloatArray, OptimizationReport]:
    """Minimise ``F(x)`` over all poses but ``anchor`` (which stays fixed).

    Args:
        poses: ``(N, 3)`` initial guess.
        edges: The constraints; indices must lie in ``[0, N)``.
        max_iterations: Most linear solves.
        tolerance: Stop when ``(F_old - F_new) / F_old`` drops below this.
        method: ``"lm"`` (Levenberg–Marquardt: damped steps, rejected when ``F``
            grows) or ``"gn"`` (plain Gauss–Newton, Algorithm 1 of the tutorial).
        anchor: Index of the pose that fixes the gauge freedom.
        init: ``"lago"`` starts from :func:`initial_guess` (robust to the large
            rotational drift of raw odometry); ``"none"`` starts from ``poses``.

    Returns:
        The optimised ``(N, 3)`` poses (angles wrapped to [-pi, pi)) and a report.

    Raises:
        GeometryError: Malformed poses or edges, an edge index out of range, or a
            singular system (a pose not connected to the anchor).
    """
    t0 = time.perf_counter()
    x = _check_poses(poses, "poses").copy()
    n = len(x)
    _check_options(n, edges, method, anchor, init)
    lin = _linearise(x, edges)
    initial = lin[3]
    if init == "lago":
        x = initial_guess(x, edges, anchor)
        lin = _linearise(x, edges)
    x, current, iterations, converged = _descend(x, lin, edges, anchor, method,
                                                 max_iterations, tolerance)
    return x, OptimizationReport(n, len(edges), iterations, initial, current, converged,
                                 time.perf_counter() - t0)


def _check_options(n: int, edges: Edges, method: str, anchor: int, init: str) -> None:
    """Raise :class:`GeometryError` for an option or edge :func:`optimize` cannot take."""
    if method not in ("lm", "gn"):
        raise GeometryError(f"method must be 'lm' or 'gn', got {method!r}")
    if not 0 <= anchor < n:
        raise GeometryError(f"anchor {anchor} is not a pose index (N = {n})")
    if len(edges) and (min(edges.i.min(), edges.j.min()) < 0
                       or max(edges.i.max(), edges.j.max()) >= n):
        raise GeometryError(f"an edge refers to a pose outside [0, {n})")
    if init not in ("lago", "none"):
        raise GeometryError(f"init must be 'lago' or 'none', got {init!r}")


def _descend(x: FloatArray, lin: tuple[FloatArray, FloatArray, FloatArray, float],
             edges: Edges, anchor: int, method: str, max_iterations: int, tolerance: float
             ) -> tuple[FloatArray, float, int, bool]:
    """Gauss–Newton or Levenberg–Marquardt steps from ``x`` (linearised as ``lin``).

    Returns:
        The poses, their chi², the linear solves performed and whether it converged.
    """
    n = len(x)
    keep = np.ones(3 * n, dtype=bool)
    keep[3 * anchor:3 * anchor + 3] = False
    e, a, b, current = lin
    lam, nu = -1.0, 2.0
    iterations = 0
    while iterations < max_iterations and current > 0:
        iterations += 1
        h, rhs = _normal_equations(n, edges, e, a, b)
        hk = h[keep][:, keep]
        if method == "lm" and lam < 0:
            lam = 1e-5 * float(hk.diagonal().max())
        damp = lam if method == "lm" else 0.0
        dx_k = _solve(hk, damp, -rhs[keep], anchor)
        dx = np.zeros(3 * n)
        dx[keep] = dx_k
        trial = x + dx.reshape(n, 3)
        trial[:, 2] = _wrap(trial[:, 2])
        e_t, a_t, b_t, value = _linearise(trial, edges)
        if method == "gn" or value < current:
            gain = (current - value) / current
            # gain ratio rho = actual / predicted decrease, L(0) - L(dx) = dx^T (lambda dx - b)
            predicted = float(dx_k @ (damp * dx_k - rhs[keep]))
            rho = (current - value) / predicted if predicted > 0 else 0.0
            x, e, a, b, current = trial, e_t, a_t, b_t, value
            lam, nu = lam * max(1.0 / 3.0, 1.0 - (2.0 * min(rho, 1.0) - 1.0) ** 3), 2.0
            if 0 <= gain < tolerance:
                return x, current, iterations, True
        else:
            lam, nu = lam * nu, nu * 2.0
            if lam > 1e12 * max(1.0, float(hk.diagonal().max())):
                # no step reduces F: at a minimum to machine precision
                return x, current, iterations, True
    return x, current, iterations, current == 0


def _solve(hk: Any, damp: float, rhs: FloatArray, anchor: int) -> FloatArray:
    """``(H + damp I) dx = rhs`` by sparse LU.

    Raises:
        GeometryError: ``H`` is singular (a pose not connected to the anchor).
    """
    from scipy.sparse.linalg import splu

    system = (hk + damp * _identity(hk.shape[0])).tocsc()
    try:
        dx: FloatArray = splu(system, permc_spec="MMD_AT_PLUS_A").solve(rhs)
    except RuntimeError as exc:
        raise GeometryError(f"pose graph is singular ({exc}): is every pose connected "
                            f"to the anchor pose {anchor}?") from None
    return dx


def _spanning_angles(n: int, edges: Edges, anchor: int) -> FloatArray:
    """Unwrapped orientations composed along the most certain spanning tree.

    Dijkstra from ``anchor`` with the rotational variance ``1 / Omega_theta`` as the
    edge length; each node's angle is its tree parent's plus the measured rotation,
    accumulated for all nodes at once by pointer jumping.

    Raises:
        GeometryError: A pose is not connected to the anchor.
    """
    from scipy import sparse
    from scipy.sparse.csgraph import dijkstra

    var = 1.0 / np.maximum(edges.info[:, 2, 2], 1e-300)
    rows = np.concatenate((edges.i, edges.j))
    cols = np.concatenate((edges.j, edges.i))
    w = np.concatenate((var, var))
    graph = sparse.coo_matrix((w, (rows, cols)), shape=(n, n)).tocsr()
    # keep the most certain of parallel edges (coo -> csr would sum them)
    order = np.lexsort((w, cols, rows))
    first = np.ones(len(order), dtype=bool)
    first[1:] = (np.diff(rows[order]) != 0) | (np.diff(cols[order]) != 0)
    sel = order[first]
    graph = sparse.csr_matrix((w[sel], (rows[sel], cols[sel])), shape=(n, n))
    _, pred = dijkstra(graph, indices=anchor, return_predecessors=True)
    pred = pred.astype(np.int64)
    reached = pred >= 0
    reached[anchor] = True
    if not reached.all():
        lost = int(np.argmin(reached))
        raise GeometryError(f"pose {lost} is not connected to the anchor pose {anchor} "
                            f"({int((~reached).sum())} poses unconnected)")
    # rotation of each tree edge pred[v] -> v (the edge direction decides the sign)
    fwd = _edge_lookup(edges.i, edges.j, n)
    node = np.flatnonzero(pred >= 0)
    parent = pred[node]
    k_fwd = fwd(parent, node)
    k_bwd = fwd(node, parent)
    step = np.where(k_fwd >= 0, edges.z[np.maximum(k_fwd, 0), 2],
                    -edges.z[np.maximum(k_bwd, 0), 2])
    acc = np.zeros(n)
    acc[node] = step
    up = np.arange(n, dtype=np.int64)
    up[node] = parent
    while (up != anchor).any():
        acc = acc + np.where(up != anchor, acc[up], 0.0)
        up = np.where(up != anchor, up[up], anchor)
    return acc


def _edge_lookup(i: IntArray, j: IntArray, n: int) -> Callable[[IntArray, IntArray], IntArray]:
    """A vectorised ``(a, b) -> index of the edge a -> b (or -1)`` lookup."""
    key = i * n + j
    order = np.argsort(key, kind="stable")
    sorted_keys = key[order]

    def find(a: IntArray, b: IntArray) -> IntArray:
        q = a * n + b
        pos = np.clip(np.searchsorted(sorted_keys, q), 0, max(len(key) - 1, 0))
        hit = sorted_keys[pos] == q if len(key) else np.zeros(len(q), dtype=bool)
        out: IntArray = np.where(hit, order[pos], -1).astype(np.int64)
        return out

    return find


def initial_guess(poses: npt.ArrayLike, edges: Edges, anchor: int = 0) -> FloatArray:
    """A LAGO-style linear initialisation (Carlone et al. 2014, IJRR 33(7)).

    1. Orientations: unwrap every edge's rotation against angles composed along a
       spanning tree (:func:`_spanning_angles`), then solve the linear least-squares
       problem ``theta_j - theta_i = z_theta + 2 pi k_ij`` weighted by ``Omega_theta``.
    2. Positions: with the angles fixed the translational error is linear in the
       positions, so one Gauss–Newton step over ``(x, y)`` alone solves it exactly.

    The anchor keeps its pose from ``poses``.
    """
    from scipy import sparse
    from scipy.sparse.linalg import spsolve

    x = _check_poses(poses, "poses").copy()
    n = len(x)
    if n < 2 or len(edges) == 0:
        return x
    tree = _spanning_angles(n, edges, anchor) + x[anchor, 2]
    d = tree[edges.j] - tree[edges.i]
    target = d - _wrap(d - edges.z[:, 2])           # z_theta + 2 pi k_ij
    m = len(edges)
    w = edges.info[:, 2, 2]
    inc = sparse.coo_matrix((np.concatenate((-np.ones(m), np.ones(m))),
                             (np.tile(np.arange(m), 2), np.concatenate((edges.i, edges.j)))),
                            shape=(m, n)).tocsc()
    free = np.flatnonzero(np.arange(n) != anchor)
    d_free = inc[:, free]
    lhs = (d_free.T @ sparse.diags(w) @ d_free).tocsc()
    rhs = d_free.T @ (w * (target - inc[:, [anchor]].toarray().ravel() * tree[anchor]))
    theta = np.full(n, tree[anchor])
    theta[free] = spsolve(lhs, rhs)
    x[:, 2] = theta
    e, a, b, _ = _linearise(x, edges)
    h, g = _normal_equations(n, edges, e, a, b)
    keep = np.zeros((n, 3), dtype=bool)
    keep[:, :2] = True
    keep[anchor] = False
    k = keep.ravel()
    step = spsolve(h[k][:, k].tocsc(), -g[k])
    flat = x.ravel()
    flat[k] += step
    x = flat.reshape(n, 3)
    x[:, 2] = _wrap(x[:, 2])
    return x


def _identity(size: int) -> Any:
    from scipy import sparse

    return sparse.identity(size, format="csc")


def relation_errors(poses: npt.ArrayLike, i: npt.ArrayLike, j: npt.ArrayLike,
                    z: npt.ArrayLike) -> tuple[FloatArray, FloatArray]:
    """Kümmerle et al. 2009 relation errors of a trajectory.

    For each relation ``delta*_ij`` the estimate ``delta_ij = x_i^-1 x_j`` is
    compared as ``delta_ij ⊖ delta*_ij``; returns the ``(M,)`` absolute
    translational (m) and rotational (rad) parts. Their means are the metric's
    "absolute error" columns.
    """
    p = _check_poses(poses, "poses")
    ii, jj = np.asarray(i, dtype=np.int64), np.asarray(j, dtype=np.int64)
    d = between(np.asarray(z, dtype=np.float64).reshape(-1, 3), between(p[ii], p[jj]))
    trans: FloatArray = np.hypot(d[:, 0], d[:, 1])
    rot: FloatArray = np.abs(d[:, 2])
    return trans, rot


def correct_scans(scans: Scans, relations: Relations, noise: OdometryNoise = DEFAULT_NOISE,
                  sigma_xy: float = 0.02, sigma_theta: float = math.radians(0.5),
                  max_iterations: int = 100) -> tuple[Scans, OptimizationReport]:
    """Optimise a raw log's scan poses with its relations; the scans at the new poses.

    Nodes are the scans' logged (odometry) poses, chained by :func:`odometry_edges`;
    every relation matched by :func:`mrgs.io.relations.match` adds a
    :func:`relation_edges` constraint.
    """
    from mrgs.io.carmen import Scans as _Scans
    from mrgs.io.relations import match

    i, j, z = match(relations, scans)
    edges = Edges.concat([odometry_edges(scans.poses, noise),
                          relation_edges(i, j, z, sigma_xy, sigma_theta)])
    poses, report = optimize(scans.poses, edges, max_iterations=max_iterations)
    out = _Scans(scans.stamps, poses, scans.odom, scans.ranges, scans.angles, scans.max_range)
    return out, report
