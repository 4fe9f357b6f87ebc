"""Robots' trajectories for the footprint filter: thinned, bounded, rendered into the map."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mrgs.cli.node_options import DEFAULT_RADIUS as CLI_RADIUS
from mrgs.errors import ConfigError
from mrgs.footprint import DEFAULT_RADIUS
from mrgs.geometry import Pose2
from mrgs.grid import OccupancyGrid
from mrgs.node.fusion_worker import FusionResult
from mrgs.node.trails import Trail, Trails, render_footprints
from mrgs.tree import CompleteMap

RES = 0.05


def _steps(trail: Trail) -> np.ndarray:
    return np.hypot(*np.diff(trail.points(), axis=0).T)


def test_points_closer_than_the_spacing_are_not_kept() -> None:
    trail = Trail(0.15)
    for x in np.arange(0.0, 3.0, 0.01):     # 300 poses 1 cm apart along 3 m
        trail.add(float(x), 1.0)
    n = len(trail)
    assert 3.0 / 0.17 < n < 3.0 / 0.15 + 2
    assert (_steps(trail) > 0.15).all() and (_steps(trail) < 0.17).all()
    assert not trail.add(float(trail.points()[-1, 0]) + 0.1, 1.0)   # too close
    assert not trail.add(math.nan, 0.0) and not trail.add(0.0, math.inf)
    assert len(trail) == n


def test_a_long_mission_stays_bounded_and_covers_its_start() -> None:
    trail = Trail(0.15, limit=100)
    t = np.arange(0.0, 2000.0, 0.1)         # 2 km of a circle-and-drift path
    xy = np.column_stack((20 * np.cos(t / 20) + 0.01 * t, 20 * np.sin(t / 20)))
    for x, y in xy:
        trail.add(float(x), float(y))
        assert len(trail) <= 100
    pts = trail.points()
    assert len(pts) >= 50                    # thinned to half the limit at worst
    assert np.allclose(pts[0], xy[0])        # the oldest part is still covered
    assert np.hypot(*(pts[-1] - xy[-1])) <= trail.spacing
    assert trail.spacing > 0.15              # coarser, as the bound needs
    assert (_steps(trail)[:-1] > trail.spacing).all()


def test_bad_settings_are_refused() -> None:
    with pytest.raises(ConfigError):
        Trail(0.0)
    with pytest.raises(ConfigError):
        Trail(0.1, limit=1)
    with pytest.raises(ConfigError):
        Trails(-0.1)
    assert CLI_RADIUS == DEFAULT_RADIUS


def test_trails_per_robot_off_and_bounded_in_robots() -> None:
    off = Trails(0.0)
    off.add("a", Pose2(1, 1, 0))
    assert not off.enabled and off.sizes() == {} and off.points("a").shape == (0, 2)
    trails = Trails(0.3, max_robots=2)
    for r in ("a", "b", "c"):
        trails.add(r, Pose2(0, 0, 0))
        trails.add(r, Pose2(1, 0, 0))
    assert trails.sizes() == {"a": 2, "b": 2}
    assert np.allclose(trails.points("a"), [[0, 0], [1, 0]])


def _result(complete: OccupancyGrid, grids: dict[str, OccupancyGrid],
            transforms: dict[str, Pose2]) -> FusionResult:
    c = CompleteMap("a", complete, transforms, (), (tuple(sorted(grids)),))
    return FusionResult(c, {r: 1 for r in grids}, 0, [], 0.0, grids)


def test_render_clears_a_teammate_body_in_the_complete_frame_only() -> None:
    # b's frame is a's shifted by 1 m in x; b drove along y = 1.0 (b frame), x 0.5..2.5
    wall = np.zeros((60, 100), np.int8)
    wall[24, :] = 100                               # y = 1.225: inside b's 0.3 m radius
    a_map = OccupancyGrid(wall.copy(), RES)
    a_map.data[19:21, 49:51] = 100                  # b's body seen by a at (2.5, 1.0)
    b_map = OccupancyGrid(wall[:, 20:].copy(), RES, Pose2(0.0, 0.0, 0.0))
    t_b = Pose2(1.0, 0.0, 0.0)
    trails = Trails(0.3)
    for x in np.linspace(0.5, 2.5, 41):
        trails.add("b", Pose2(float(x), 1.0, 0.0))
    complete = OccupancyGrid(a_map.data.copy(), RES)
    res = _result(complete, {"a": a_map, "b": b_map}, {"a": Pose2(), "b": t_b})
    out, fp = render_footprints(res, trails)
    assert fp is not None and fp.cleared == {"b": 4} and fp.protected["b"] > 0
    assert (out.complete.grid.data[19:21, 49:51] == 0).all()
    assert (out.complete.grid.data[24, :] == 100).all()           # the wall stays
    assert out.grids is res.grids and (a_map.data[19:21, 49:51] == 100).all()
    assert (res.complete.grid.data[19:21, 49:51] == 100).all()    # the input untouched
    assert out.complete.transforms == res.complete.transforms


def test_render_without_trails_or_radius_is_the_input() -> None:
    grid = OccupancyGrid(np.zeros((10, 10), np.int8), RES)
    res = _result(grid, {"a": grid}, {"a": Pose2()})
    assert render_footprints(res, Trails(0.3)) == (res, None)
    off = Trails(0.0)
    off.add("a", Pose2())
    assert render_footprints(res, off) == (res, None)
