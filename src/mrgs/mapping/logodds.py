"""A vectorised known-pose log-odds occupancy mapper.

Each cell keeps the log odds ``l = log(p / (1 - p))`` of being occupied. Every scan
updates the cells it observes with the inverse sensor model, as in Thrun, Burgard &
Fox, *Probabilistic Robotics* (2005), Table 9.1 / eq. (9.7):
``l_t = l_{t-1} + inverse_sensor_model(m_i, x_t, z_t) - l_0`` with prior ``l_0 = 0``.
The model is the usual beam one: ``l_free`` on every cell a beam crosses before
its end point, ``l_occ`` on the end cell of a real return. A cell counts once per
scan, and a cell hit by any beam of a scan is not also cleared by that scan
(walls hit at grazing angles stay thin). Values are clamped to
``[l_min, l_max]`` (OctoMap's clamping, Hornung et al. 2013), so a map stays
responsive to change.

Beams without a return (reading at or beyond the scan's ``max_range``) mark no
hit; they clear free space up to ``no_return_range`` metres (default 0: they
clear nothing, since a window or a glass door also gives no return).
Returns beyond ``max_usable_range`` mark no hit and clear free space up to that
range (GMapping's ``maxUrange``). A return clears free space only up to
``hit_margin`` before its end point (half the obstacle thickness of Thrun et
al.'s Table 9.2), so a wall seen from slightly different poses is not eroded.

The grid lives on the world-aligned lattice of edge ``resolution`` (cell
``(r, c)`` covers ``[c*res, (c+1)*res) x [r*res, (r+1)*res)``), and grows as the
robot explores. So maps built from different scans of one world frame share
cell boundaries.

Scans are integrated in batches; within a batch the per-scan updates are summed
and clamped once, which differs from scan-by-scan clamping only for cells pushed
past a clamp bound and back inside one batch (``batch_size=1`` is exact).

Public API::

    m = Mapper(MapperConfig(resolution=0.05))
    m.integrate(scans)                 # any number of times, any batch size
    grid = m.grid()                    # OccupancyGrid, cropped to the known cells
    grid = build_map(scans, resolution=0.05)
    for update in map_stream(scans, every=50):   # a map every 50 scans, then the last
        update.n_scans, update.stamp, update.pose, update.grid
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass, replace
from typing import Any, NamedTuple

import numpy as np
import numpy.typing as npt

from mrgs.errors import ConfigError
from mrgs.geometry import FloatArray, Pose2
from mrgs.grid import UNKNOWN, OccupancyGrid
from mrgs.io.carmen import Scans
from mrgs.mapping.raycast import cell_of, traversal_counts, traverse

__all__ = ["MapUpdate", "Mapper", "MapperConfig", "build_map", "map_stream", "probability"]


def _logit(p: float) -> float:
    return math.log(p / (1.0 - p))


@dataclass(frozen=True)
class MapperConfig:
    """Parameters of the mapper.

    Attributes:
        resolution: Cell edge in metres.
        p_occ: Inverse sensor model at a beam's end point (probability occupied).
        p_free: Inverse sensor model on cells a beam crosses.
        p_min: Lower clamp of a cell's probability.
        p_max: Upper clamp of a cell's probability.
        max_usable_range: Returns beyond this are cut here and mark no hit (``inf``: none).
        no_return_range: Free space cleared along a beam without a return (0: none).
        min_range: Readings at or below this are ignored.
        hit_margin: A return clears free space only up to ``range - hit_margin``: half
            the obstacle thickness ``alpha / 2`` of Thrun et al.'s Table 9.2, so a
            slightly misregistered wall is not eroded by its neighbours' beams.
        batch_size: Scans integrated per vectorised batch.
        cell_budget: Upper bound on cells traversed per batch (bounds memory use).
        margin: Cells added on each side when the grid grows.
    """

    resolution: float = 0.05
    p_occ: float = 0.7
    p_free: float = 0.4
    p_min: float = 0.12
    p_max: float = 0.97
    max_usable_range: float = math.inf
    no_return_range: float = 0.0
    min_range: float = 0.0
    hit_margin: float = 0.05
    batch_size: int = 32
    cell_budget: int = 4_000_000
    margin: int = 64

    def __post_init__(self) -> None:
        if not (math.isfinite(self.resolution) and self.resolution > 0):
            raise ConfigError(f"mapper resolution must be finite and > 0, got {self.resolution}")
        if not 0.0 < self.p_min < self.p_free < 0.5 < self.p_occ < self.p_max < 1.0:
            raise ConfigError("mapper probabilities need 0 < p_min < p_free < 0.5 < p_occ "
                              f"< p_max < 1, got p_min={self.p_min} p_free={self.p_free} "
                              f"p_occ={self.p_occ} p_max={self.p_max}")
        if not self.max_usable_range > 0:
            raise ConfigError(f"max_usable_range must be > 0, got {self.max_usable_range}")
        if not (math.isfinite(self.no_return_range) and self.no_return_range >= 0):
            raise ConfigError(f"no_return_range must be finite and >= 0, "
                              f"got {self.no_return_range}")
        if not (math.isfinite(self.hit_margin) and self.hit_margin >= 0):
            raise ConfigError(f"hit_margin must be finite and >= 0, got {self.hit_margin}")
        if not self.min_range >= 0:
            raise ConfigError(f"min_range must be >= 0, got {self.min_range}")
        if self.batch_size < 1 or self.cell_budget < 1 or self.margin < 0:
            raise ConfigError("batch_size and cell_budget must be >= 1 and margin >= 0")

    @property
    def l_occ(self) -> float:
        """Log odds added at an end point."""
        return _logit(self.p_occ)

    @property
    def l_free(self) -> float:
        """Log odds added on a crossed cell (negative)."""
        return _logit(self.p_free)


def probability(logodds: npt.ArrayLike) -> FloatArray:
    """Occupancy probability ``1 - 1 / (1 + exp(l))`` of log odds ``l``."""
    out: FloatArray = 1.0 / (1.0 + np.exp(-np.asarray(logodds, dtype=np.float64)))
    return out


class MapUpdate(NamedTuple):
    """One map of :func:`map_stream`: after ``n_scans`` scans, at ``stamp``, robot at ``pose``."""

    n_scans: int
    stamp: float
    pose: Pose2
    grid: OccupancyGrid


class Mapper:
    """Incremental known-pose occupancy mapper over a growing world-aligned grid."""

    def __init__(self, config: MapperConfig | None = None, frame_id: str = "map") -> None:
        """Create an empty map.

        Args:
            config: Mapper parameters (defaults: 0.05 m, see :class:`MapperConfig`).
            frame_id: Frame name written into the output grids.
        """
        self.config = config if config is not None else MapperConfig()
        self.frame_id = frame_id
        self._logodds = np.zeros((0, 0), np.float32)
        self._seen = np.zeros((0, 0), np.bool_)
        self._row0 = 0
        self._col0 = 0
        self._scans = 0
        self._beams = 0
        self._stamp = 0.0
        self._lmin = np.float32(_logit(self.config.p_min))
        self._lmax = np.float32(_logit(self.config.p_max))

    @property
    def scans_integrated(self) -> int:
        """Number of scans integrated so far."""
        return self._scans

    @property
    def beams_integrated(self) -> int:
        """Number of beams (existing, not padding) integrated so far."""
        return self._beams

    @property
    def logodds(self) -> npt.NDArray[np.float32]:
        """The raw log-odds array (rows along +y); cell ``[0, 0]`` is at :attr:`origin`."""
        return self._logodds

    @property
    def origin(self) -> Pose2:
        """World pose of the corner of array cell ``[0, 0]``."""
        res = self.config.resolution
        return Pose2(round(self._col0 * res, 9), round(self._row0 * res, 9), 0.0)

    def integrate(self, scans: Scans) -> None:
        """Add scans (poses in the map's world frame) to the map."""
        if len(scans) == 0:
            return
        start, free_end, end, hit, scan_of = self.segments(scans)
        counts = traversal_counts(start, free_end, self.config.resolution)
        per_scan = np.bincount(scan_of, weights=counts, minlength=len(scans))
        for a, b in self._batches(per_scan):
            i, j = np.searchsorted(scan_of, [a, b])  # scan_of is sorted
            self._integrate_segments(start[i:j], free_end[i:j], end[i:j], hit[i:j],
                                     scan_of[i:j] - a)
        self._scans += len(scans)
        self._beams += int(np.count_nonzero(scans.valid()))
        self._stamp = float(scans.stamps[-1])

    def _batches(self, per_scan: npt.NDArray[Any]) -> Iterator[tuple[int, int]]:
        cfg = self.config
        n = per_scan.size
        a = 0
        while a < n:
            cum = np.cumsum(per_scan[a:min(n, a + cfg.batch_size)])
            b = a + max(1, int(np.searchsorted(cum, cfg.cell_budget, side="right")))
            yield a, min(b, n)
            a = min(b, n)

    def segments(self, scans: Scans) -> tuple[FloatArray, FloatArray, FloatArray,
                                              npt.NDArray[np.bool_], npt.NDArray[np.int64]]:
        """Beams to trace: start, end of free space, end point, whether it is a hit, scan.

        Every cell this configuration's map of ``scans`` knows lies in the bounding box
        of the starts and end points (see :func:`mrgs.mapping.extent.cropped_shape`).
        """
        cfg = self.config
        valid = scans.valid()
        with np.errstate(invalid="ignore"):
            valid &= scans.ranges > cfg.min_range
        ret = scans.returns() & valid
        usable = ret & (scans.ranges <= cfg.max_usable_range)
        cut = ret & ~usable
        no_ret = valid & ~ret
        length = np.where(usable, scans.ranges, 0.0)
        length = np.where(cut, cfg.max_usable_range, length)
        trace = usable | cut
        if cfg.no_return_range > 0:
            length = np.where(no_ret, cfg.no_return_range, length)
            trace |= no_ret
        rows, cols = np.nonzero(trace)
        r = length[rows, cols]
        hit = usable[rows, cols]
        free = np.where(hit, np.maximum(r - cfg.hit_margin, 0.0), r)
        a = scans.angles[rows, cols] + scans.poses[rows, 2]
        direction = np.column_stack((np.cos(a), np.sin(a)))
        start = scans.poses[rows, :2]
        return (start, start + free[:, None] * direction, start + r[:, None] * direction,
                hit, rows.astype(np.int64))

    def _ensure(self, rmin: int, rmax: int, cmin: int, cmax: int) -> None:
        """Grow the arrays so lattice rows ``rmin..rmax`` and cols ``cmin..cmax`` fit."""
        h, w = self._logodds.shape
        if h and rmin >= self._row0 and rmax < self._row0 + h \
                and cmin >= self._col0 and cmax < self._col0 + w:
            return
        m = self.config.margin
        if h == 0:
            r0, c0, r1, c1 = rmin - m, cmin - m, rmax + 1 + m, cmax + 1 + m
        else:
            r0 = min(self._row0, rmin - m) if rmin < self._row0 else self._row0
            c0 = min(self._col0, cmin - m) if cmin < self._col0 else self._col0
            r1 = max(self._row0 + h, rmax + 1 + m) if rmax >= self._row0 + h else self._row0 + h
            c1 = max(self._col0 + w, cmax + 1 + m) if cmax >= self._col0 + w else self._col0 + w
        lo = np.zeros((r1 - r0, c1 - c0), np.float32)
        seen = np.zeros((r1 - r0, c1 - c0), np.bool_)
        if h:
            dr, dc = self._row0 - r0, self._col0 - c0
            lo[dr:dr + h, dc:dc + w] = self._logodds
            seen[dr:dr + h, dc:dc + w] = self._seen
        self._logodds, self._seen, self._row0, self._col0 = lo, seen, r0, c0

    def _integrate_segments(self, start: FloatArray, free_end: FloatArray, end: FloatArray,
                            hit: npt.NDArray[np.bool_], scan: npt.NDArray[np.int64]) -> None:
        """One batch: per-scan unique free and hit cells, summed per cell, then clamped."""
        if start.shape[0] == 0:
            return
        res = self.config.resolution
        e_cells = cell_of(end, res)
        both = np.concatenate((cell_of(start, res), e_cells))
        rmin, cmin = int(both[:, 1].min()), int(both[:, 0].min())
        rmax, cmax = int(both[:, 1].max()), int(both[:, 0].max())
        self._ensure(rmin, rmax, cmin, cmax)
        wh, ww = rmax - rmin + 1, cmax - cmin + 1
        win = wh * ww
        trav = traverse(start, free_end, res)
        free_keys = _unique(scan[trav.segment] * win + (trav.row - rmin) * ww
                            + (trav.col - cmin))
        hit_keys = _unique(scan[hit] * win + (e_cells[hit, 1] - rmin) * ww
                           + (e_cells[hit, 0] - cmin))
        if hit_keys.size:
            pos = np.minimum(np.searchsorted(hit_keys, free_keys), hit_keys.size - 1)
            free_keys = free_keys[hit_keys[pos] != free_keys]
        free_n = np.bincount(free_keys % win, minlength=win)
        hit_n = np.bincount(hit_keys % win, minlength=win)
        touched = (free_n + hit_n) > 0
        delta = (free_n[touched] * self.config.l_free
                 + hit_n[touched] * self.config.l_occ).astype(np.float32)
        r0, c0 = rmin - self._row0, cmin - self._col0
        view = self._logodds[r0:r0 + wh, c0:c0 + ww]
        mask = touched.reshape(wh, ww)
        view[mask] = np.clip(view[mask] + delta, self._lmin, self._lmax)
        self._seen[r0:r0 + wh, c0:c0 + ww] |= mask

    def grid(self, crop: bool = True) -> OccupancyGrid:
        """The current map as an :class:`OccupancyGrid` (int8: -1 unknown, 0..100).

        Args:
            crop: Crop to the bounding box of known cells (else the whole allocated array).
        """
        lo, seen = self._logodds, self._seen
        r0 = c0 = 0
        if crop:
            rows = np.flatnonzero(seen.any(axis=1))
            cols = np.flatnonzero(seen.any(axis=0))
            if rows.size == 0:
                lo, seen = lo[:0, :0], seen[:0, :0]
            else:
                r0, c0 = int(rows[0]), int(cols[0])
                lo = lo[r0:rows[-1] + 1, c0:cols[-1] + 1]
                seen = seen[r0:rows[-1] + 1, c0:cols[-1] + 1]
        data = np.where(seen, np.rint(probability(lo) * 100.0), UNKNOWN).astype(np.int8)
        res = self.config.resolution
        origin = Pose2(round((self._col0 + c0) * res, 9), round((self._row0 + r0) * res, 9), 0.0)
        return OccupancyGrid(data, res, origin, self.frame_id, self._stamp)


def _unique(values: npt.NDArray[np.int64]) -> npt.NDArray[np.int64]:
    """Sorted unique values (sort-based: faster here than numpy's hash-based unique)."""
    v = np.sort(values)
    if v.size == 0:
        return v
    keep = np.empty(v.size, np.bool_)
    keep[0] = True
    np.not_equal(v[1:], v[:-1], out=keep[1:])
    out: npt.NDArray[np.int64] = v[keep]
    return out


def _config(config: MapperConfig | None, overrides: dict[str, Any]) -> MapperConfig:
    base = config if config is not None else MapperConfig()
    try:
        return replace(base, **overrides) if overrides else base
    except TypeError as exc:
        raise ConfigError(f"unknown mapper option: {exc}") from None


def build_map(scans: Scans, resolution: float = 0.05, config: MapperConfig | None = None,
              frame_id: str = "map", **options: Any) -> OccupancyGrid:
    """Build one map from scans with known poses.

    Args:
        scans: Scans with their laser poses in the map's world frame.
        resolution: Cell edge in metres (overrides ``config.resolution``).
        config: Base mapper parameters.
        frame_id: Frame name of the output grid.
        **options: Any other :class:`MapperConfig` field.

    Raises:
        ConfigError: A bad or unknown option.
    """
    mapper = Mapper(_config(config, {"resolution": resolution, **options}), frame_id)
    mapper.integrate(scans)
    return mapper.grid()


def map_stream(scans: Scans, every: int, resolution: float = 0.05,
               config: MapperConfig | None = None, frame_id: str = "map",
               **options: Any) -> Iterator[MapUpdate]:
    """Integrate scans in order and yield the map every ``every`` scans, as a SLAM node would.

    The last map (after all scans) is always yielded, even when ``len(scans)`` is not
    a multiple of ``every``.

    Raises:
        ConfigError: ``every < 1`` or a bad mapper option.
    """
    if every < 1:
        raise ConfigError(f"map_stream: every must be >= 1, got {every}")
    mapper = Mapper(_config(config, {"resolution": resolution, **options}), frame_id)
    n = len(scans)
    for a in range(0, n, every):
        b = min(n, a + every)
        mapper.integrate(scans[a:b])
        yield MapUpdate(b, float(scans.stamps[b - 1]), scans.pose(b - 1), mapper.grid())
