"""g2o SE(2) pose graphs: ``VERTEX_SE2`` and ``EDGE_SE2`` lines, and the scan of each vertex.

Format (g2o's 2-D types; plain, ``.gz`` or ``.bz2``)::

    VERTEX_SE2 id x y theta
    EDGE_SE2   i j dx dy dtheta I11 I12 I13 I22 I23 I33

The edge measures pose ``j`` in the frame of pose ``i``; ``I..`` is the upper
triangle of its 3x3 information matrix. Any other line (``ROBOTLASER1`` scans, as
in the MIT Killian Court file, comments) is left to :mod:`mrgs.io.carmen`. A
``#LOOP EDGES`` comment line marks the edges after it as loop closures.

Public API::

    graph = read_g2o(path)          # PoseGraph: ids, poses (N, 3), edges, loop, scan_vertex
    graph.edges                     # mrgs.mapping.posegraph.Edges, indices into poses
    scans = vertex_scans(path)      # the ROBOTLASER1 scans at the graph's vertex poses
"""

from __future__ import annotations

from pathlib import Path
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from mrgs.errors import LogError
from mrgs.geometry import FloatArray
from mrgs.io.carmen import Scans, _open_text, read_log
from mrgs.mapping.posegraph import Edges, between, compose

__all__ = ["PoseGraph", "read_g2o", "vertex_scans"]

IntArray = npt.NDArray[np.int64]
BoolArray = npt.NDArray[np.bool_]

_VERTEX_FIELDS = 5
_EDGE_FIELDS = 12
_UPPER = np.triu_indices(3)


class PoseGraph(NamedTuple):
    """A g2o SE(2) pose graph.

    Attributes:
        ids: ``(N,)`` vertex ids, in file order.
        poses: ``(N, 3)`` vertex poses ``(x, y, theta)``.
        edges: The constraints, ``i``/``j`` as indices into :attr:`poses` (not ids).
        loop: ``(M,)`` whether each edge follows a ``#LOOP EDGES`` comment.
        scan_vertex: ``(S,)`` index of the vertex each ``ROBOTLASER1`` line follows.
        path: The file read.
    """

    ids: IntArray
    poses: FloatArray
    edges: Edges
    loop: BoolArray
    scan_vertex: IntArray
    path: Path


def _rows(path: Path, rows: list[str], linenos: list[int], width: int, what: str) -> FloatArray:
    if not rows:
        return np.zeros((0, width - 1))
    split = [r.split() for r in rows]
    for lineno, fields in zip(linenos, split, strict=True):
        if len(fields) != width:
            raise LogError(f"{path}:{lineno}: {what} needs {width} fields, got {len(fields)}")
    try:
        out = np.array([f[1:] for f in split], dtype=np.float64)
    except ValueError:
        raise LogError(f"{path}: {what}: a non-numeric field") from None
    bad = ~np.isfinite(out).all(axis=1)
    if bad.any():
        raise LogError(f"{path}:{linenos[int(np.argmax(bad))]}: {what} is not finite")
    return out


def read_g2o(path: str | Path) -> PoseGraph:
    """Read a g2o SE(2) graph (see the module docstring).

    Raises:
        LogError: The file cannot be read, a vertex or edge line is malformed, a vertex
            id repeats, or an edge refers to an unknown vertex (messages name file:line).
    """
    p = Path(path)
    vrows: list[str] = []
    vlines: list[int] = []
    erows: list[str] = []
    elines: list[int] = []
    loop: list[bool] = []
    scan_vertex: list[int] = []
    in_loop = False
    for lineno, line in enumerate(_open_text(p).splitlines(), start=1):
        if line.startswith("VERTEX_SE2"):
            vrows.append(line)
            vlines.append(lineno)
        elif line.startswith("EDGE_SE2"):
            erows.append(line)
            elines.append(lineno)
            loop.append(in_loop)
        elif line.startswith("ROBOTLASER1"):
            if not vrows:
                raise LogError(f"{p}:{lineno}: ROBOTLASER1 before any VERTEX_SE2")
            scan_vertex.append(len(vrows) - 1)
        elif line.startswith("#"):
            in_loop = in_loop or line.replace(" ", "").upper().startswith("#LOOP")
    v = _rows(p, vrows, vlines, _VERTEX_FIELDS, "VERTEX_SE2")
    e = _rows(p, erows, elines, _EDGE_FIELDS, "EDGE_SE2")
    ids = v[:, 0].astype(np.int64)
    if np.unique(ids).size != ids.size:
        raise LogError(f"{p}: repeated VERTEX_SE2 id")
    order = np.argsort(ids)
    ends = e[:, :2].astype(np.int64)
    pos = np.minimum(np.searchsorted(ids[order], ends), max(ids.size - 1, 0))
    known = ids.size > 0 and (ids[order][pos] == ends).all(axis=1)
    if ends.size and not np.all(known):
        bad = int(np.argmax(~np.asarray(known))) if ids.size else 0
        raise LogError(f"{p}:{elines[bad]}: EDGE_SE2 refers to an unknown vertex")
    idx = order[pos] if ends.size else np.zeros((0, 2), np.int64)
    info = np.zeros((len(e), 3, 3))
    info[:, _UPPER[0], _UPPER[1]] = e[:, 5:11]
    info = info + np.triu(info, 1).transpose(0, 2, 1)
    edges = Edges(idx[:, 0].astype(np.int64), idx[:, 1].astype(np.int64), e[:, 2:5].copy(), info)
    return PoseGraph(ids, v[:, 1:4].copy(), edges, np.array(loop, np.bool_),
                     np.array(scan_vertex, np.int64), p)


def vertex_scans(path: str | Path, poses: FloatArray | None = None) -> Scans:
    """The file's ``ROBOTLASER1`` scans, each at the pose of the vertex it follows.

    A vertex is a robot pose; the laser's mounting (its logged laser pose in its logged
    robot pose's frame) is kept, so a scan's pose is ``vertex ∘ (robot⁻¹ ∘ laser)``.

    Args:
        path: A g2o file with one ``ROBOTLASER1`` line after each scanned vertex.
        poses: ``(N, 3)`` vertex poses to use instead of the file's (e.g. optimised).

    Raises:
        LogError: Unreadable file, or the scans and vertices do not correspond.
    """
    graph = read_g2o(path)
    scans = read_log(path).scans
    if len(scans) != graph.scan_vertex.size:
        raise LogError(f"{path}: {len(scans)} scans but {graph.scan_vertex.size} "
                       "ROBOTLASER1 lines after vertices")
    vp = graph.poses if poses is None else np.asarray(poses, dtype=np.float64)
    if vp.shape != graph.poses.shape:
        raise LogError(f"{path}: poses of shape {vp.shape} for {len(graph.poses)} vertices")
    mount = between(scans.odom, scans.poses)
    return Scans(scans.stamps, compose(vp[graph.scan_vertex], mount), scans.odom, scans.ranges,
                 scans.angles, scans.max_range)
