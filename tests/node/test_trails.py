"""Robots' trajectories for the footprint filter: thinned, bounded, rendered into the map."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from mrgs.cli.node_options import DEFAULT_RADIUS as CLI_RADIUS
from mrgs.complete.footprint import DEFAULT_RADIUS
from mrgs.complete.tree import CompleteMap
from mrgs.errors import ConfigError
from mrgs.geometry import Pose2
from mrgs.grid import OccupancyGrid
from mrgs.node.fusion_worker import FusionResult
from mrgs.node.trails import Trail, Trails, render_footprints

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


def _spot(world: OccupancyGrid) -> tuple[int, int]:
    """A free cell 0.15-0.25 m from a wall (so the wall is inside the footprint disc)."""
    from scipy.ndimage import distance_transform_edt

    occ = world.data >= 65
    dist = distance_transform_edt(~occ) * world.resolution
    rows, cols = np.nonzero((world.data == 0) & (dist >= 0.15) & (dist <= 0.25))
    return int(rows[len(rows) // 2]), int(cols[len(cols) // 2])


def test_node_clears_a_teammate_from_the_map_it_writes(tmp_path: Path) -> None:
    """r2 stood where r1's map holds a speck; r1's written map loses it, keeps the wall."""
    from mrgs.dam import DamPolicy
    from mrgs.io.mapfile import load_map
    from mrgs.node.robot import NodeConfig, RobotNode
    from mrgs.node.sources import SourceMap, SourcePose, load_source, parse_source
    from mrgs.transport import MemoryHub

    from .test_robot import KEY, bag, running, wait_for

    world = [i for i in load_source(parse_source(bag(1)), "w/map")
             if isinstance(i, SourceMap)][-1].grid
    r, c = _spot(world)
    p = Pose2(*(float(v) for v in world.cell_centers([r], [c])[0]), 0.0)
    seen = world.data.copy()
    seen[r:r + 2, c:c + 2] = 100                 # r2's body in r1's map
    speck = np.zeros(world.shape, np.bool_)
    speck[r:r + 2, c:c + 2] = True
    near = (np.hypot(*(world.cell_centers(*np.indices(world.shape).reshape(2, -1))
                       - [p.x, p.y]).T).reshape(world.shape) <= 0.3)
    wall = near & (world.data >= 65)
    assert wall.any() and not (speck & wall).any()
    sources = {"r1": [SourceMap(1.0, world.with_data(seen), Pose2(p.x + 3, p.y, 0))],
               "r2": [SourcePose(0.5, p), SourceMap(1.0, world, p)]}
    hub = MemoryHub()
    nodes = [RobotNode(NodeConfig(robot_id=rid, team="t", key=KEY, out=tmp_path / rid,
                                  speed=0, dam=DamPolicy.every_map(), status_interval=0.3),
                       hub.connect(rid), src) for rid, src in sources.items()]
    with running(nodes):
        assert wait_for(lambda: all(
            (st := n.status().complete) is not None and len(st.placed) == 2
            for n in nodes), 120)
    r1 = nodes[0]
    st = r1.status().complete
    assert st is not None and st.footprint_radius == 0.3
    assert st.footprint_cleared.get("r2", 0) >= 3
    body, walls = world.cell_centers(*np.nonzero(speck)), world.cell_centers(*np.nonzero(wall))
    out = load_map(tmp_path / "r1" / "complete.yaml")
    assert (_at(out, body) == 0).sum() >= 3                 # the body is gone
    assert (_at(out, walls) == 100).mean() >= 0.9           # the wall stays
    # what r1 holds and the maps it writes are the originals
    held = r1.team.get("r2")
    assert held is not None and held.map is not None
    assert (_at(held.map, body) == 0).all() and (_at(held.map, walls) == 100).all()
    assert r1.publisher is not None and r1.publisher.current is not None
    assert (_at(r1.publisher.current, body) == 100).all()
    assert (_at(load_map(tmp_path / "r1" / "maps" / "r1.yaml"), body) == 100).all()


def _at(grid: OccupancyGrid, xy: np.ndarray) -> np.ndarray:
    cells = grid.world_to_cell(xy)
    return grid.data[cells[:, 0], cells[:, 1]]
