"""Robust 2-D motion averaging: frame poses from pairwise transforms, and cycle residuals.

Given relative transforms ``T_ij`` (frame j into frame i) on a connected graph of
frames, the poses ``P_i`` (frame i into the reference frame, ``P_ref = I``) are
those that best explain every edge, ``T_ij ≈ P_i⁻¹ P_j`` (motion averaging; Jiang
et al. 2013/2017 give the robust form). In 2-D it splits exactly:

1. rotations: ``θ_j − θ_i = θ_ij`` (wrapped about a spanning-tree initialisation),
   linear least squares;
2. translations given the rotations: ``t_j − t_i = R(θ_i) t_ij``, linear least squares.

Robustness comes from iteratively reweighted least squares with Huber weights on
each edge's residual, so one wrong edge in a cycle is down-weighted instead of
bending all poses; the final per-edge residuals say which edges break a cycle.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from mrgs.errors import FusionError
from mrgs.geometry import Pose2, wrap_angle

__all__ = ["Averaged", "Edge", "average_poses"]


@dataclass(frozen=True)
class Edge:
    """A measured transform of frame ``j`` into frame ``i``, with a weight."""

    i: str
    j: str
    transform: Pose2
    weight: float = 1.0


@dataclass(frozen=True)
class Averaged:
    """Averaged poses (frame into the reference frame) and each edge's residual.

    Attributes:
        poses: Frame name to its pose in the reference frame.
        residuals: Per edge (same order as given): ``(metres, radians)`` between the
            measured transform and the one implied by the poses.
    """

    poses: dict[str, Pose2]
    residuals: list[tuple[float, float]]


def _spanning(nodes: list[str], edges: list[Edge], ref: str) -> dict[str, Pose2]:
    adj: dict[str, list[tuple[str, Pose2]]] = {n: [] for n in nodes}
    for e in edges:
        adj[e.i].append((e.j, e.transform))
        adj[e.j].append((e.i, e.transform.inverse()))
    init = {ref: Pose2()}
    todo = deque([ref])
    while todo:
        n = todo.popleft()
        for m, t in adj[n]:
            if m not in init:
                init[m] = init[n] @ t
                todo.append(m)
    if len(init) != len(nodes):
        raise FusionError("motion averaging needs a connected graph of frames")
    return init


def _solve(nodes: list[str], edges: list[Edge], w: np.ndarray, rows: np.ndarray,
           idx: dict[str, int], ref: str) -> np.ndarray:
    n = len(nodes)
    a = np.zeros((rows.shape[0] + 1, n))
    for k, e in enumerate(edges):
        a[k, idx[e.j]] += 1.0
        a[k, idx[e.i]] -= 1.0
    a[-1, idx[ref]] = 1.0
    sw = np.sqrt(np.append(w, 1e3))
    sol, *_ = np.linalg.lstsq(a * sw[:, None], np.append(rows, 0.0) * sw, rcond=None)
    return np.asarray(sol)


def average_poses(edges: list[Edge], ref: str, huber: tuple[float, float] = (0.1, 0.02),
                  iterations: int = 5) -> Averaged:
    """Poses of every frame in ``ref``'s frame that best explain the edges (robust).

    Args:
        edges: Measured transforms; the graph must be connected.
        ref: The reference frame (its pose is the identity).
        huber: Huber thresholds ``(metres, radians)`` of the edge weights.
        iterations: Reweighting iterations.

    Raises:
        FusionError: The graph is not connected, or ``ref`` is not in it.
    """
    nodes = sorted({e.i for e in edges} | {e.j for e in edges} | {ref})
    if not edges and nodes == [ref]:
        return Averaged({ref: Pose2()}, [])
    init = _spanning(nodes, edges, ref)
    idx = {n: k for k, n in enumerate(nodes)}
    base = np.array([e.weight for e in edges], float)
    w = base.copy()
    poses = init
    for _ in range(iterations):
        dth = np.array([wrap_angle(e.transform.theta - (init[e.j].theta - init[e.i].theta))
                        for e in edges])
        th0 = np.array([init[n].theta for n in nodes])
        rows = np.array([th0[idx[e.j]] - th0[idx[e.i]] for e in edges]) + dth
        theta = _solve(nodes, edges, w, rows, idx, ref)
        trans = np.zeros((len(nodes), 2))
        for axis in (0, 1):
            rows_t = np.array([
                (np.array([[math.cos(theta[idx[e.i]]), -math.sin(theta[idx[e.i]])],
                           [math.sin(theta[idx[e.i]]), math.cos(theta[idx[e.i]])]])
                 @ [e.transform.x, e.transform.y])[axis] for e in edges])
            trans[:, axis] = _solve(nodes, edges, w, rows_t, idx, ref)
        poses = {n: Pose2(float(trans[k, 0]), float(trans[k, 1]), float(theta[k]))
                 for n, k in idx.items()}
        res = _residuals(edges, poses)
        w = base * np.array([min(1.0, huber[0] / max(dt, 1e-12), huber[1] / max(dr, 1e-12))
                             for dt, dr in res])
    return Averaged(poses, _residuals(edges, poses))


def _residuals(edges: list[Edge], poses: dict[str, Pose2]) -> list[tuple[float, float]]:
    return [(poses[e.i].inverse() @ poses[e.j]).distance(e.transform) for e in edges]
