"""A planar transform buffer, like tf2's, for poses recorded in bags.

Each edge ``parent → child`` keeps its samples sorted by stamp. A lookup between
two frames walks the tree of edges (in either direction, inverting as needed)
and composes the edge transforms, ``T_a_c = T_a_b ∘ T_b_c``.

Per edge, a stamp between two samples is **interpolated** (linear in x, y and,
along the shorter arc, in yaw), as tf2 does. A stamp outside an edge's samples is
answered with the nearest sample only when it lies within ``max_extrapolation``
seconds of it; otherwise the edge, and so the lookup, is unknown (``None`` /
NaN). Static edges (``/tf_static``) hold at every stamp. When a stamp has several
samples, the last one recorded wins.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from mrgs.errors import GeometryError
from mrgs.geometry import FloatArray, Pose2
from mrgs.io.rosmsg import StampedTransform, clean_frame

__all__ = ["DEFAULT_MAX_EXTRAPOLATION", "TfBuffer", "compose_poses", "invert_poses",
           "thin_stamps"]

#: Seconds a lookup may reach beyond an edge's first or last sample.
DEFAULT_MAX_EXTRAPOLATION = 0.5


def _wrap(theta: FloatArray) -> FloatArray:
    out: FloatArray = (theta + np.pi) % (2.0 * np.pi) - np.pi
    return out


def compose_poses(a: FloatArray, b: FloatArray) -> FloatArray:
    """Row-wise ``a ∘ b`` of ``(N, 3)`` pose arrays ``(x, y, theta)``."""
    c, s = np.cos(a[:, 2]), np.sin(a[:, 2])
    return np.column_stack((
        a[:, 0] + c * b[:, 0] - s * b[:, 1],
        a[:, 1] + s * b[:, 0] + c * b[:, 1],
        _wrap(a[:, 2] + b[:, 2]),
    ))


def invert_poses(a: FloatArray) -> FloatArray:
    """Row-wise inverse of an ``(N, 3)`` pose array."""
    c, s = np.cos(a[:, 2]), np.sin(a[:, 2])
    return np.column_stack((
        -c * a[:, 0] - s * a[:, 1],
        s * a[:, 0] - c * a[:, 1],
        _wrap(-a[:, 2]),
    ))


@dataclass
class _Edge:
    stamps: list[float] = field(default_factory=list)
    poses: list[tuple[float, float, float]] = field(default_factory=list)
    static: bool = False
    _times: FloatArray | None = None
    _values: FloatArray | None = None

    def add(self, stamp: float, pose: Pose2) -> None:
        self.stamps.append(stamp)
        self.poses.append((pose.x, pose.y, pose.theta))
        self._times = None

    def arrays(self) -> tuple[FloatArray, FloatArray]:
        if self._times is None or self._values is None:
            t = np.asarray(self.stamps, np.float64)
            v = np.asarray(self.poses, np.float64).reshape(-1, 3)
            order = np.argsort(t, kind="stable")[::-1]
            t, v = t[order], v[order]
            _, first = np.unique(t, return_index=True)
            self._times, self._values = t[first], v[first]
        return self._times, self._values

    def at(self, stamps: FloatArray, max_extrapolation: float) -> FloatArray:
        times, values = self.arrays()
        if self.static:
            return np.repeat(values[-1:], stamps.size, axis=0)
        n = times.size
        idx = np.searchsorted(times, stamps, side="right")
        i0 = np.clip(idx - 1, 0, n - 1)
        i1 = np.clip(idx, 0, n - 1)
        t0, t1 = times[i0], times[i1]
        span = np.where(t1 > t0, t1 - t0, 1.0)
        a = np.clip((stamps - t0) / span, 0.0, 1.0)
        a = np.where(t1 > t0, a, 0.0)
        v0, v1 = values[i0], values[i1]
        out = v0 + a[:, None] * (v1 - v0)
        dtheta = _wrap(v1[:, 2] - v0[:, 2])
        out[:, 2] = np.where(a > 0.0, _wrap(v0[:, 2] + a * dtheta), v0[:, 2])
        before = idx == 0
        after = idx == n
        out[before] = values[0]
        out[after] = values[-1]
        far = (before & (times[0] - stamps > max_extrapolation)) | (
            after & (stamps - times[-1] > max_extrapolation))
        out[far] = np.nan
        return out


class TfBuffer:
    """Transforms between named frames over time (see the module docstring)."""

    def __init__(self, max_extrapolation: float = DEFAULT_MAX_EXTRAPOLATION) -> None:
        self.max_extrapolation = float(max_extrapolation)
        self._edges: dict[tuple[str, str], _Edge] = {}
        self._adjacent: dict[str, set[str]] = {}

    def add(self, transforms: Iterable[StampedTransform], static: bool = False) -> None:
        """Record transforms (frame names lose a leading ``/``).

        Raises:
            GeometryError: A pose or stamp is not finite.
        """
        for tr in transforms:
            parent, child = clean_frame(tr.parent), clean_frame(tr.child)
            if not tr.pose.is_finite() or not math.isfinite(tr.stamp):
                raise GeometryError(f"transform {parent} -> {child} is not finite: {tr}")
            edge = self._edges.get((parent, child))
            if edge is None:
                edge = self._edges[(parent, child)] = _Edge()
                self._adjacent.setdefault(parent, set()).add(child)
                self._adjacent.setdefault(child, set()).add(parent)
            edge.static = edge.static or static
            edge.add(float(tr.stamp), tr.pose)

    @property
    def frames(self) -> set[str]:
        """Every frame named by a transform."""
        return set(self._adjacent)

    def edges(self) -> list[tuple[str, str, int]]:
        """``(parent, child, samples)`` for every edge, sorted by name."""
        return sorted((p, c, len(e.arrays()[0])) for (p, c), e in self._edges.items())

    def time_range(self, parent: str, child: str) -> tuple[float, float] | None:
        """First and last stamp of the edge ``parent → child``, or ``None``."""
        edge = self._edges.get((clean_frame(parent), clean_frame(child)))
        if edge is None:
            return None
        t, _ = edge.arrays()
        return float(t[0]), float(t[-1])

    def _path(self, parent: str, child: str) -> list[tuple[str, str, bool]] | None:
        if parent == child:
            return []
        if parent not in self._adjacent or child not in self._adjacent:
            return None
        previous: dict[str, str] = {parent: parent}
        queue = deque([parent])
        while queue:
            frame = queue.popleft()
            if frame == child:
                break
            for nxt in sorted(self._adjacent[frame]):
                if nxt not in previous:
                    previous[nxt] = frame
                    queue.append(nxt)
        if child not in previous:
            return None
        steps: list[tuple[str, str, bool]] = []
        frame = child
        while frame != parent:
            before = previous[frame]
            forward = (before, frame) in self._edges
            steps.append((before, frame, forward))
            frame = before
        return steps[::-1]

    def lookup_many(self, parent: str, child: str, stamps: npt.ArrayLike) -> FloatArray:
        """``(N, 3)`` poses ``(x, y, theta)`` of ``child`` in ``parent`` at each stamp.

        Rows are NaN where the transform is unknown (no chain of frames, or a stamp
        out of an edge's range).
        """
        s = np.asarray(stamps, np.float64).reshape(-1)
        path = self._path(clean_frame(parent), clean_frame(child))
        if path is None:
            return np.full((s.size, 3), np.nan)
        total: FloatArray | None = None
        for a, b, forward in path:
            if forward:
                step = self._edges[(a, b)].at(s, self.max_extrapolation)
            else:
                step = invert_poses(self._edges[(b, a)].at(s, self.max_extrapolation))
            total = step if total is None else compose_poses(total, step)
        return np.zeros((s.size, 3)) if total is None else total

    def track(self, parent: str, child: str, max_rate: float = 20.0
              ) -> tuple[FloatArray, FloatArray]:
        """The pose stream of ``child`` in ``parent`` at the rate its transforms came in.

        Stamps are the samples of the last dynamic edge of the chain (the robot's own
        ``odom -> base_link``, typically), thinned to at most ``max_rate`` per second;
        stamps where the chain is unknown are left out.

        Returns:
            ``(stamps (N,), poses (N, 3))``.
        """
        path = self._path(clean_frame(parent), clean_frame(child))
        dynamic = [] if path is None else [
            (a, b) if fwd else (b, a) for a, b, fwd in path
            if not self._edges[(a, b) if fwd else (b, a)].static]
        if not dynamic:
            return np.zeros(0), np.zeros((0, 3))
        stamps = thin_stamps(self._edges[dynamic[-1]].arrays()[0], max_rate)
        poses = self.lookup_many(parent, child, stamps)
        ok = np.isfinite(poses).all(axis=1)
        return stamps[ok], poses[ok]

    def lookup(self, parent: str, child: str, stamp: float) -> Pose2 | None:
        """The pose of ``child`` in ``parent`` at ``stamp``, or ``None`` when unknown."""
        row = self.lookup_many(parent, child, [stamp])[0]
        if not np.isfinite(row).all():
            return None
        return Pose2(float(row[0]), float(row[1]), float(row[2]))

    def transforms(self) -> Sequence[StampedTransform]:
        """Every stored sample (deduplicated), edge by edge in stamp order."""
        out: list[StampedTransform] = []
        for (p, c), e in sorted(self._edges.items()):
            t, v = e.arrays()
            out.extend(StampedTransform(p, c, float(ti), Pose2(*map(float, vi)))
                       for ti, vi in zip(t, v, strict=True))
        return out


def thin_stamps(stamps: FloatArray, max_rate: float) -> FloatArray:
    """Sorted ``stamps``, the first of each ``1 / max_rate`` s slot (at most that rate)."""
    s = np.sort(np.asarray(stamps, np.float64))
    if max_rate <= 0 or s.size == 0:
        return s
    _, first = np.unique(np.floor((s - s[0]) * max_rate), return_index=True)
    out: FloatArray = s[first]
    return out
