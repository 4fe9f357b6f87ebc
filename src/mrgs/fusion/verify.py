"""Scoring a placement of B on A, and the accept/reject decision.

The acceptance index is the seed's (§2.2.3, after Carpin 2008):
``ω = agr / (agr + dis)``, where over cells known in both maps ``agr`` counts cells
both free or both occupied and ``dis`` cells occupied in one map and free in the
other. Cells between the free and occupied thresholds count as known for the
overlap but neither agree nor disagree. It is reported, and only a low floor on
it is applied: its free-free agreement dominates it, and a wall drawn one cell
thicker or one cell off by another robot's SLAM counts as disagreement, so its
level depends on the pair, not only on whether the placement is right.

The decision rests on *tolerant wall evidence* instead (a chamfer / distance
transform test, Borgefors 1988). Each map's isolated occupied specks (connected
components under :data:`MIN_SPECK` cells: the map's own noise, such as stray
returns) are set aside first. Then an occupied cell of one map

* *matches* when it lies within :data:`TOLERANCE` cells of an occupied cell of the
  other map (inside the other's known area): walls drawn thicker, thinner or a
  cell or two off still match;
* *conflicts* when it lies on the other map's free space farther than that from
  its walls: a wall where the other robot saw through.

``matched`` is the mean of the two maps' matched counts, ``conflicts`` their sum;
the *consistency* ``matched / (matched + conflicts)`` is the share of wall
evidence that agrees, and the *quality* ``q = matched − 2 · conflicts`` ranks the
hypotheses (a wrong placement in a repetitive building matches many walls but
also crosses free space). The margin of ``q`` over the best structurally distinct
runner-up measures how far the best hypothesis stands above this pair's own
wrong hypotheses. Cells count as free at ``<= 25`` % (a log-odds mapper's cell
crossed by a single beam, 40 %, is not yet free) and occupied at ``>= 65`` %.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import cv2
import numpy as np
import numpy.typing as npt

from mrgs.fusion.frames import pixel_transform
from mrgs.fusion.resample import resample
from mrgs.fusion.types import FusionConfig
from mrgs.geometry import Pose2
from mrgs.grid import OccupancyGrid

__all__ = ["PlacementStats", "decide", "placement_stats", "score"]

OCC = 65
FREE = 25
CONFLICT_COST = 2.0
#: Distance (cells) within which an occupied cell matches the other map's walls.
TOLERANCE = 2.0
#: Occupied components smaller than this (cells) are a map's noise, not walls.
MIN_SPECK = 3


@dataclass(frozen=True)
class PlacementStats:
    """Agreement statistics of B placed on A by one transform.

    Attributes:
        acceptance: ω = agr / (agr + dis) (0 when no cell is known in both).
        overlap: Cells known in both / known cells of the smaller map.
        wall_match: Wall cells within :data:`TOLERANCE` of the other map's walls, over the
            wall cells of both maps that fall inside the other's known area.
        matched: Mean of the two maps' matched wall-cell counts.
        conflicts: Wall cells on the other map's free cells, beyond :data:`TOLERANCE` of
            its walls (both maps).
        quality: ``matched - 2 * conflicts`` (ranks hypotheses; the margin compares it).
    """

    acceptance: float
    overlap: float
    wall_match: float
    matched: float
    conflicts: int
    quality: float

    @property
    def evidence(self) -> float:
        """Net wall evidence ``matched - conflicts`` (cells)."""
        return self.matched - self.conflicts

    @property
    def consistency(self) -> float:
        """``matched / (matched + conflicts)`` (0 when both are 0)."""
        total = self.matched + self.conflicts
        return self.matched / total if total else 0.0


_EMPTY = PlacementStats(0.0, 0.0, 0.0, 0.0, 0, 0.0)


def _count(mask: npt.NDArray[np.bool_]) -> int:
    return int(np.count_nonzero(mask))


def walls(data: npt.NDArray[np.int8]) -> npt.NDArray[np.bool_]:
    """Occupied cells of ``data`` without isolated specks (under :data:`MIN_SPECK` cells)."""
    occ = (data >= OCC).view(np.uint8)
    _, labels, stats, _ = cv2.connectedComponentsWithStats(occ, connectivity=8)
    keep = stats[:, cv2.CC_STAT_AREA] >= MIN_SPECK
    keep[0] = False
    out: npt.NDArray[np.bool_] = keep[np.asarray(labels, dtype=np.intp)]
    return out


# Bits of a layer image: one uint8 per cell, 0 = unknown (also outside the map).
_KNOWN, _FREE, _OCC, _WALL, _NEAR = 1, 2, 4, 8, 16
_R = int(TOLERANCE)
_DISK = (np.add.outer(np.arange(-_R, _R + 1) ** 2, np.arange(-_R, _R + 1) ** 2)
         <= TOLERANCE ** 2 + 1e-9).astype(np.uint8)


@lru_cache(maxsize=16)
def _layers(grid: OccupancyGrid) -> tuple[npt.NDArray[np.uint8], int]:
    """The grid's layer image (known, free, occupied, wall, near a wall) and known count.

    Computed once per grid (grids are immutable), then sliced or warped per placement.
    """
    d = grid.data
    wall = walls(d)
    near = cv2.dilate(wall.view(np.uint8), _DISK).view(bool)
    out = ((d >= 0) * _KNOWN | ((d >= 0) & (d <= FREE)) * _FREE | (d >= OCC) * _OCC
           | wall * _WALL | near * _NEAR).astype(np.uint8)
    return out, _count(d >= 0)


def _window(a: OccupancyGrid, b: OccupancyGrid, transform: Pose2,
            ) -> tuple[npt.NDArray[np.uint8], npt.NDArray[np.uint8]] | None:
    """A's layers under B's placed bounding box, and B's warped onto them (nearest cell)."""
    a_from_b = pixel_transform(a, b, transform)
    hb, wb = b.shape
    corners = np.array([[-0.5, -0.5, 1.0], [wb - 0.5, -0.5, 1.0],
                        [-0.5, hb - 0.5, 1.0], [wb - 0.5, hb - 0.5, 1.0]]).T
    pc = a_from_b @ corners
    c0 = max(0, int(np.floor(pc[0].min())) - 1)
    c1 = min(a.width, int(np.ceil(pc[0].max())) + 2)
    r0 = max(0, int(np.floor(pc[1].min())) - 1)
    r1 = min(a.height, int(np.ceil(pc[1].max())) + 2)
    if c1 <= c0 or r1 <= r0:
        return None
    shift = np.array([[1.0, 0.0, c0], [0.0, 1.0, r0], [0.0, 0.0, 1.0]])
    src_from_dst = np.linalg.inv(a_from_b) @ shift
    lb = cv2.warpAffine(_layers(b)[0], src_from_dst[:2], (c1 - c0, r1 - r0),
                        flags=cv2.INTER_NEAREST | cv2.WARP_INVERSE_MAP,
                        borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    return _layers(a)[0][r0:r1, c0:c1], np.asarray(lb, np.uint8)


def placement_stats(a: OccupancyGrid, b: OccupancyGrid, transform: Pose2) -> PlacementStats:
    """Statistics of B placed on A by ``transform`` (B world into A world).

    Maps of different resolutions are first both brought to the coarser one
    (:func:`mrgs.fusion.resample.resample`), so that the wall tolerance is in the
    cells of the coarser map; then B is resampled (nearest cell) onto A's cells.
    """
    res = max(a.resolution, b.resolution)
    a, b = resample(a, res), resample(b, res)
    n_a, n_b = _layers(a)[1], _layers(b)[1]
    win = _window(a, b, transform) if n_a and n_b else None
    if win is None:
        return _EMPTY
    la, lb = win
    ka, kb = (la & _KNOWN) > 0, (lb & _KNOWN) > 0
    n_both = _count(ka & kb)
    if n_both == 0:
        return _EMPTY
    occ_a, occ_b = (la & _OCC) > 0, (lb & _OCC) > 0
    free_a, free_b = (la & _FREE) > 0, (lb & _FREE) > 0
    agr = _count(occ_a & occ_b) + _count(free_a & free_b)
    dis = _count(occ_a & free_b) + _count(free_a & occ_b)
    omega = agr / (agr + dis) if agr + dis else 0.0
    wall_a, wall_b = (la & _WALL) > 0, (lb & _WALL) > 0
    near_a, near_b = (la & _NEAR) > 0, (lb & _NEAR) > 0
    in_a, in_b = wall_a & kb, wall_b & ka
    match_a = _count(in_a & near_b)
    match_b = _count(in_b & near_a)
    conflicts = _count(wall_b & free_a & ~near_a) + _count(wall_a & free_b & ~near_b)
    n_in = _count(in_a) + _count(in_b)
    matched = 0.5 * (match_a + match_b)
    return PlacementStats(
        acceptance=omega,
        overlap=n_both / min(n_a, n_b),
        wall_match=(match_a + match_b) / n_in if n_in else 0.0,
        matched=matched,
        conflicts=conflicts,
        quality=matched - CONFLICT_COST * conflicts,
    )


def score(a: OccupancyGrid, b: OccupancyGrid, transform: Pose2) -> tuple[float, float]:
    """``(acceptance, overlap)`` of B placed on A by ``transform``.

    Args:
        a: The reference map.
        b: The map placed on it.
        transform: Maps B's world frame into A's world frame.

    Returns:
        ω (seed §2.2.3) and the overlap, both in ``[0, 1]``; ``(0, 0)`` when nothing
        known overlaps.
    """
    s = placement_stats(a, b, transform)
    return s.acceptance, s.overlap


def decide(best: PlacementStats, margin: float, constraint: float, resolution: float,
           config: FusionConfig) -> str:
    """The rejection reason for the best hypothesis, or ``""`` to accept it.

    Args:
        best: Statistics of the best hypothesis.
        margin: Its evidence margin over the best distinct runner-up
            (:func:`mrgs.fusion.align.evaluate`).
        constraint: Metres of wall constraining its weakest translation direction.
        resolution: Cell size (m).
        config: The thresholds.
    """
    wall = best.matched * resolution
    net = best.evidence * resolution
    checks = [
        (best.overlap >= config.min_overlap,
         f"overlap {best.overlap:.3f} < {config.min_overlap:g}"),
        (best.acceptance >= config.min_acceptance,
         f"acceptance {best.acceptance:.3f} < {config.min_acceptance:g}"),
        (wall >= config.min_wall_length,
         f"only {wall:.1f} m of matched wall < {config.min_wall_length:g} m"),
        (best.consistency >= config.min_consistency,
         f"wall consistency {best.consistency:.3f} < {config.min_consistency:g} "
         "(walls land on free space)"),
        (net >= config.min_evidence,
         f"net wall evidence {net:.1f} m < {config.min_evidence:g} m"),
        (constraint >= config.min_constraint,
         f"degenerate (corridor-like): only {constraint:.2f} m of wall constrain the "
         f"weakest direction < {config.min_constraint:g} m"),
        (margin >= config.min_margin,
         f"ambiguous: margin {margin:.3f} over a distinct runner-up < {config.min_margin:g}"),
        # The lead E1 - E2 = E1 * margin: what singles this placement out must itself
        # be evidence enough (the net-evidence floor), not only a share of little.
        (net * margin >= config.min_evidence,
         f"ambiguous: only {net * margin:.1f} m of net wall evidence over a distinct "
         f"runner-up < {config.min_evidence:g} m"),
    ]
    for ok, why in checks:
        if not ok:
            return why
    return ""
