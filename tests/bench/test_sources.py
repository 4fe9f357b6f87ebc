"""Pair sources of ``mrgs bench fusion``: perturbations, seed-map annotation, halmstad."""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from mrgs.bench.halmstad import halmstad_pairs
from mrgs.bench.perturb import PERTURBATIONS, perturb
from mrgs.bench.seedmaps import annotation, check_image, seed_map_pairs
from mrgs.bench.sources import (
    CHECK_LOGS,
    CHECK_MAPS,
    HOLDOUT_LOGS,
    HOLDOUT_MAPS,
    SOURCES,
    TUNE_LOGS,
    TUNE_MAPS,
    source_pairs,
)
from mrgs.errors import ConfigError
from mrgs.fusion import placement_stats
from mrgs.geometry import Pose2
from mrgs.grid import OccupancyGrid


def room(res: float = 0.05) -> OccupancyGrid:
    data = np.full((120, 160), -1, np.int8)
    data[10:110, 10:150] = 0
    data[10, 10:150] = data[109, 10:150] = 100
    data[10:110, 10] = data[10:110, 149] = 100
    data[40:80, 60] = 100
    data[40:80, 100:102] = 100          # a 2-cell wall
    data[40:80, 120:125] = 100          # a 5-cell pillar
    return OccupancyGrid(data, res)


def test_every_perturbation_keeps_the_frame_and_changes_walls() -> None:
    g = room()
    rng = np.random.default_rng(0)
    for name in PERTURBATIONS:
        p = perturb(g, name, rng)
        assert p.origin == g.origin
        if name.startswith("resample"):
            assert not math.isclose(p.resolution, g.resolution)
        else:
            assert p.shape == g.shape
            assert not np.array_equal(p.data >= 65, g.data >= 65), name
    with pytest.raises(ValueError, match="unknown perturbation"):
        perturb(g, "melt", rng)


def test_thin_peels_thick_walls_and_never_removes_a_thin_one() -> None:
    g = room()
    thin = perturb(g, "thin", np.random.default_rng(0)).data >= 65
    walls = g.data >= 65
    assert not (thin & ~walls).any()
    assert thin[10, 10:150].all() and thin[109, 10:150].all()    # 1-cell walls kept
    assert thin[41:79, 60].all() and thin[41:79, 100:102].all()   # (free ends shortened)
    assert thin[40:80, 100:102].sum() >= 2 * 38                   # 2-cell wall kept
    # the pillar loses its free faces: columns 120 and 124, rows 40 and 79
    assert not thin[45:75, 120].any() and not thin[45:75, 124].any()
    assert thin[41:79, 121:124].all()
    assert not thin[40, 121:124].any() and not thin[79, 121:124].any()


def test_walls_two_cells_thicker_still_agree_at_the_truth() -> None:
    g = room()
    thick = perturb(g, "dilate-2", np.random.default_rng(0))
    right = placement_stats(g, thick, Pose2())
    wrong = placement_stats(g, thick, Pose2(0.0, 0.0, math.pi / 2))
    assert right.consistency > 0.95
    assert right.evidence > wrong.evidence


def test_splits_are_disjoint_and_holdout_is_reported_first() -> None:
    held = set(HOLDOUT_LOGS) | set(HOLDOUT_MAPS)
    assert not held & (set(TUNE_LOGS) | set(CHECK_LOGS) | set(TUNE_MAPS) | set(CHECK_MAPS))
    assert SOURCES[0] == "holdout"
    with pytest.raises(ConfigError, match="unknown source"):
        next(source_pairs("nowhere", "all", 1, 0, Path(".")))


def test_annotation_covers_places_and_gives_reasons() -> None:
    ann = annotation()
    assert {"arena", "isr_small", "intel", "jm"} <= set(ann.places)
    for place, reason in ann.excluded.values():
        assert place in ann.places and reason


def test_seed_map_references_place_b_on_a(shared_data: Path) -> None:
    pairs = list(seed_map_pairs(shared_data))
    positives = [p for p in pairs if p.truth is not None]
    assert len(positives) >= 30 and len(pairs) > 2 * len(positives)
    for p in positives[:: max(1, len(positives) // 6)]:
        assert p.truth is not None
        stats = placement_stats(p.a, p.b, p.truth)
        assert stats.consistency > 0.8, p.name
        assert check_image(p.a, p.b, p.truth).ndim == 3


def test_halmstad_pairs_have_keypoint_truth(data_file: Callable[[str], Path]) -> None:
    root = data_file("halmstad_maps").parent
    pairs = list(halmstad_pairs(root, 2, 0))
    assert any(p.truth is not None for p in pairs)
    assert any(p.truth is None for p in pairs)
