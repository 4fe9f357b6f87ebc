"""The Hough peaks refined scale with B's size (``align._kept``): a budget of ICP work."""

from __future__ import annotations

import importlib
import math
from collections.abc import Callable
from functools import cache
from pathlib import Path

import numpy as np
import pytest

from mrgs.fusion import Alignment, FusionConfig, align
from mrgs.geometry import FloatArray, Pose2
from mrgs.grid import OccupancyGrid
from mrgs.io.carmen import read_scans
from mrgs.mapping import map_stream
from mrgs.mapping.runs import RobotRun, relative_truth, split_runs

align_module = importlib.import_module("mrgs.fusion.align")


def test_small_maps_refine_more_peaks_for_the_same_work() -> None:
    cfg = FusionConfig()
    full = np.zeros((cfg.icp_points, 2))
    assert align_module._kept(cfg, "hough", full) == cfg.refine_top
    assert align_module._kept(cfg, "hough", full[: cfg.icp_points // 4]) == 4 * cfg.refine_top
    assert align_module._kept(cfg, "hough", full[:0]) >= cfg.refine_top
    assert align_module._kept(cfg, "features", full[:10]) == cfg.feature_max_hypotheses


def _maps(run: RobotRun) -> list[OccupancyGrid]:
    """The run's maps every 25 scans at 0.1 m, as ``mrgs bench scale`` makes them."""
    return [u.grid for u in map_stream(run.scans, 25, resolution=0.1)]


@cache
def _runs(log: Path) -> list[RobotRun]:
    return split_runs(read_scans(log), 64)


@pytest.fixture
def fr079_64(data_file: Callable[[str], Path]) -> list[RobotRun]:
    """Freiburg 079 (corrected) split into 64 runs of 74 scans (read once)."""
    return _runs(data_file("fr079/freiburg-079-corrected.log.gz"))


def _right(res: Alignment, truth: Pose2) -> bool:
    dt, dr = res.transform.distance(truth)
    return res.accepted and dt <= 0.5 and math.degrees(dr) <= 3.0


def _fixed(cfg: FusionConfig, method: str, pts: FloatArray) -> int:
    return cfg.refine_top if method == "hough" else cfg.feature_max_hypotheses


def test_more_peaks_find_the_placement_a_fixed_count_misses(
        fr079_64: list[RobotRun], monkeypatch: pytest.MonkeyPatch) -> None:
    """r08 and r07's first maps (25 scans of one corridor): the right placement is among
    the Hough peaks, but not among the first six refined."""
    ma, mb = _maps(fr079_64[8])[0], _maps(fr079_64[7])[0]
    truth = relative_truth(fr079_64[8], fr079_64[7])
    assert _right(align(ma, mb), truth)
    monkeypatch.setattr(align_module, "_kept", _fixed)
    assert not _right(align(ma, mb), truth)


def test_more_runner_ups_keep_a_wrong_placement_of_small_maps_out(
        fr079_64: list[RobotRun], monkeypatch: pytest.MonkeyPatch) -> None:
    """r51 and r56's final maps (74 scans each) do not overlap. With six refined peaks the
    search accepts one 10 m / 178 degrees off with no distinct rival (margin 1); refining
    more peaks finds rivals of almost as much evidence, so it is not accepted."""
    ma, mb = _maps(fr079_64[51])[-1], _maps(fr079_64[56])[-1]
    res = align(ma, mb)
    assert not res.accepted, res
    monkeypatch.setattr(align_module, "_kept", _fixed)
    wrong = align(ma, mb)
    truth = relative_truth(fr079_64[51], fr079_64[56])
    assert wrong.accepted and wrong.transform.distance(truth)[0] > 5.0, wrong
