from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path

import numpy as np

from mrgs.bench.tree import run_team, wrong_in_components
from mrgs.complete.types import Component
from mrgs.geometry import Pose2
from mrgs.grid import CellBounds, OccupancyGrid


def test_team_of_three_from_intel_is_placed_within_tolerance(
        data_file: Callable[[str], Path]) -> None:
    r = run_team(data_file("intel/intel-corrected.log"), 3, seed=0, resolution=0.1)
    assert r["placed"] == 3
    assert r["max_trans_err_m"] < 0.15 and r["max_rot_err_deg"] < 1.0
    assert r["fusions_first_build"] == 2
    assert r["fusions_per_update_max"] <= r["fusion_bound"]
    assert r["fusions_per_update_tracking_max"] == 0
    assert r["wrong"] == 0
    assert r["reachable"] == 3 and r["reachable_robots"] == ["r0", "r1", "r2"]


def test_wrong_joins_are_counted_in_every_component_not_only_the_reference() -> None:
    world = {f"r{i}": Pose2(3.0 * i, -1.0 * i, 0.4 * i) for i in range(5)}

    def truth(ra: str, rb: str) -> Pose2:   # rb's map frame into ra's
        return world[ra].inverse() @ world[rb]

    grid = OccupancyGrid(np.zeros((2, 2), np.int8), 0.1)
    twin = Pose2(0.0, 0.0, math.pi) @ truth("r2", "r4")   # r4 flipped inside r2's part
    parts = [Component("r0", {"r0": Pose2(), "r1": truth("r0", "r1")}, grid),
             Component("r2", {"r2": Pose2(), "r3": truth("r2", "r3"), "r4": twin}, grid)]
    assert wrong_in_components(parts, truth) == {"r2": 1}
    # The wrong one may be the component's frame: the most members that agree are right.
    off = Pose2(0.0, 0.0, math.pi)
    frame_wrong = Component("r2", {"r2": Pose2(), "r3": off @ truth("r2", "r3"),
                                   "r4": off @ truth("r2", "r4")}, grid)
    assert wrong_in_components([frame_wrong], truth) == {"r2": 1}
    assert wrong_in_components(parts[:1], truth) == {}


def test_robots_whose_maps_do_not_meet_at_the_truth_are_not_reachable(
        data_file: Callable[[str], Path]) -> None:
    """A map far from the others overlaps none of them at the truth: not reachable."""
    from mrgs.bench.tree import reachable_at_truth
    from mrgs.io.mapfile import load_image_map

    world = load_image_map(data_file("mrgs_multirobot/final_maps_pgm/intel_outer.pgm"),
                           0.05, Pose2())
    h, w = world.shape
    left = world.window(CellBounds(0, h, 0, w // 2 + 40))
    right = world.window(CellBounds(0, h, w // 2 - 40, w))
    far = OccupancyGrid(left.data, left.resolution, left.origin @ Pose2(500.0, 0.0, 0.0))
    maps = {"r0": left, "r1": right, "r2": far}
    assert reachable_at_truth(maps, lambda a, b: Pose2(), "r0") == ["r0", "r1"]
