"""Verification: repetitive structure, foreign maps and the public API."""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path

import numpy as np

from mrgs import fusion
from mrgs.bench.pairs import rotated_copy
from mrgs.fusion import FusionConfig, align, placement_stats
from mrgs.fusion.verify import PlacementStats, decide
from mrgs.geometry import Pose2
from mrgs.grid import CellBounds, OccupancyGrid
from mrgs.io.mapfile import load_map


def corridor(length: int, width: int = 24) -> OccupancyGrid:
    """A straight, featureless corridor: two walls and free space between them."""
    data = np.full((width + 10, length), -1, np.int8)
    data[5:width + 5, :] = 0
    data[5, :] = 100
    data[width + 4, :] = 100
    return OccupancyGrid(data, 0.05)


def test_straight_corridor_is_rejected_not_guessed() -> None:
    a = corridor(600)
    b = a.window(CellBounds(0, a.height, 150, 450))
    b = b.with_data(b.data, Pose2())
    result = align(a, b)
    assert not result.accepted
    assert result.reason


def test_maps_of_different_places_are_rejected(data_file: Callable[[str], Path]) -> None:
    root = "mrgs_multirobot/final_maps_pgm/"
    intel = load_map(data_file(root + "intel_outer.yaml"))
    isr = load_map(data_file(root + "isr_small__isr_small_karto__1.yaml"))
    for a, b in ((intel, isr), (isr, intel)):
        result = align(a, b)
        assert not result.accepted, result


def test_decide_names_the_failed_check(data_file: Callable[[str], Path]) -> None:
    grid = load_map(data_file("mrgs_multirobot/final_maps_pgm/intel_outer.yaml")).crop()
    b, truth = rotated_copy(grid, math.radians(30.0), Pose2())
    stats = placement_stats(grid, b, truth)
    cfg = FusionConfig()
    assert decide(stats, 0.9, 10.0, grid.resolution, cfg) == ""
    assert "ambiguous" in decide(stats, 0.01, 10.0, grid.resolution, cfg)
    assert "corridor" in decide(stats, 0.9, 0.1, grid.resolution, cfg)
    assert "acceptance" in decide(stats, 0.9, 10.0, grid.resolution,
                                  FusionConfig(min_acceptance=1.1))


def test_the_lead_over_the_runner_up_must_itself_be_evidence_enough() -> None:
    """A margin is relative: 0.5 of 8 m of net wall is a 4 m lead, below the 5 m floor
    that a placement's own net evidence must reach (Freiburg 079 split 64 ways: small
    maps' wrong accepts stood 0.43-0.50 above their rivals)."""
    cfg = FusionConfig()
    cell = 0.1

    def stats(matched_m: float) -> PlacementStats:
        n = matched_m / cell
        return PlacementStats(acceptance=0.95, overlap=0.8, wall_match=0.9, matched=n,
                              conflicts=0, quality=n)

    assert decide(stats(8.0), 0.5, 10.0, cell, cfg) == (
        "ambiguous: only 4.0 m of net wall evidence over a distinct runner-up < 5 m")
    assert decide(stats(8.0), 0.7, 10.0, cell, cfg) == ""    # a 5.6 m lead
    assert decide(stats(40.0), 0.45, 10.0, cell, cfg) == ""  # 18 m: the margin decides
    assert decide(stats(40.0), 0.35, 10.0, cell, cfg).startswith("ambiguous: margin 0.350")


def test_public_names() -> None:
    for name in fusion.__all__:
        assert hasattr(fusion, name)
    assert {"align", "merge", "score", "Alignment", "FusionConfig", "METHODS"} <= set(
        fusion.__all__)


SEED = "mrgs_multirobot/final_maps_pgm/"


def _reference(a: str, b: str) -> Pose2:
    from mrgs.bench.seedmaps import annotation

    ann = annotation()
    place = ann.place_of(a)
    assert place is not None and place == ann.place_of(b)
    return ann.places[place][a].inverse() @ ann.places[place][b]


def test_seed_pairs_of_other_slams_are_accepted(data_file: Callable[[str], Path]) -> None:
    """Pairs whose ω sits below the old absolute cutoff (0.955, 0.941) are right, and pass."""
    for a, b in (("arena__arena_gmapping__1", "arena__arena_gmapping__2"),
                 ("isr_small__isr_small_gmapping__1", "isr_small__isr_small_karto__1"),
                 ("arena__arena_gmapping__1", "prelim_karto_arena__2")):  # 0.05 vs 0.01 m
        result = align(load_map(data_file(f"{SEED}{a}.yaml")),
                       load_map(data_file(f"{SEED}{b}.yaml")))
        assert result.accepted, (a, b, result.reason)
        dt, dr = result.transform.distance(_reference(a, b))
        assert dt < 0.15 and dr < math.radians(1.5), (a, b, dt, dr)


def test_different_building_with_high_overlap_is_rejected(
        data_file: Callable[[str], Path]) -> None:
    isr = load_map(data_file(SEED + "isr_small__isr_small_gmapping__2.yaml"))
    intel = load_map(data_file(SEED + "intel_inner.yaml"))
    result = align(isr, intel)
    assert not result.accepted, result
