"""The runner-ups of the search with the maps swapped (``align._other_side``)."""

from __future__ import annotations

import importlib
from collections.abc import Callable
from functools import cache
from pathlib import Path

import pytest

from mrgs.fusion import FusionConfig, align
from mrgs.fusion.pair import Pair, views
from mrgs.fusion.refine import normals, sample_points
from mrgs.fusion.verify import placement_stats
from mrgs.grid import OccupancyGrid
from mrgs.io.carmen import read_scans
from mrgs.mapping import map_stream
from mrgs.mapping.runs import RobotRun, relative_truth, split_runs

align_module = importlib.import_module("mrgs.fusion.align")


def _first_map(run: RobotRun) -> OccupancyGrid:
    """The run's first map of 25 scans at 0.1 m, as ``mrgs bench scale`` makes it."""
    return next(iter(map_stream(run.scans, 25, resolution=0.1))).grid


@cache
def _runs(log: Path) -> list[RobotRun]:
    return split_runs(read_scans(log), 64)


@pytest.fixture
def fr079_64(data_file: Callable[[str], Path]) -> list[RobotRun]:
    """Freiburg 079 (corrected) split into 64 runs of 74 scans (read once)."""
    return _runs(data_file("fr079/freiburg-079-corrected.log.gz"))


@pytest.mark.parametrize(("a", "b"), [(8, 7), (39, 41)])
def test_a_rival_found_only_from_the_other_side_keeps_a_wrong_placement_out(
        fr079_64: list[RobotRun], monkeypatch: pytest.MonkeyPatch, a: int, b: int) -> None:
    """Small first maps of one corridor: the search from A's side ranks a placement
    12-15 m off first, with no distinct rival of comparable evidence; the search from
    B's side proposes one, so the alignment is ambiguous, not accepted."""
    ma, mb = _first_map(fr079_64[a]), _first_map(fr079_64[b])
    truth = relative_truth(fr079_64[a], fr079_64[b])
    res = align(ma, mb)
    assert not res.accepted and res.reason.startswith("ambiguous"), res
    monkeypatch.setattr(align_module, "_other_side", lambda *args: [])
    one_sided = align(ma, mb)
    assert one_sided.transform.distance(truth)[0] > 5.0, one_sided
    # one-sided, the wrong placement is accepted, or (39-41) kept out by the lead check
    # alone: 3.3 m of net wall over its rival, under the 5 m floor (verify.decide)
    assert one_sided.accepted or one_sided.reason.startswith("ambiguous: only"), one_sided


def test_other_sides_optima_are_scored_as_this_pairs(fr079_64: list[RobotRun]) -> None:
    """Each optimum it adds is B placed onto A (the pair's own scores at its transform),
    named as coming from the swapped search, and distinct from what was refined."""
    cfg = FusionConfig()
    pair = Pair(*views(_first_map(fr079_64[3]), _first_map(fr079_64[6])), cfg)
    pts, a_normals = sample_points(pair.b, cfg.icp_points, cfg.seed), normals(pair.a)
    scored, _ = align_module.evaluate(pair, align_module.AUTO, pts, a_normals)
    swapped = align_module._proposals(align_module._swapped(pair), align_module.AUTO)
    extra = align_module._other_side(pair, scored, swapped, pts, a_normals)
    assert extra and all(s.source.endswith("-swapped") for s in extra)
    for s in extra:
        assert s.stats == placement_stats(pair.a.grid, pair.b.grid, s.world)
    starts = [s.local for s in scored]
    assert any(min(pair.displacement(s.local, m) for m in starts) > cfg.distinct_distance
               for s in extra)
