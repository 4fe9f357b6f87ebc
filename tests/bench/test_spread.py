"""Placement spread between robots' complete maps (:mod:`mrgs.bench.spread`)."""

from __future__ import annotations

import math
from types import SimpleNamespace
from typing import Any

from hypothesis import given
from hypothesis import strategies as st

from mrgs.bench.spread import placement_spread
from mrgs.geometry import Pose2
from mrgs.status import pose_dict


def status(transforms: dict[str, Pose2]) -> Any:
    return SimpleNamespace(complete=SimpleNamespace(
        transforms={q: pose_dict(t) for q, t in transforms.items()}))


poses = st.builds(Pose2, st.floats(-50, 50), st.floats(-50, 50), st.floats(-3.1, 3.1))


@given(poses, poses, poses, poses)
def test_the_same_placements_in_other_frames_do_not_differ(
        a: Pose2, b: Pose2, c: Pose2, frame: Pose2) -> None:
    """r1's complete frame is r0's moved by ``frame``: the same map, no spread."""
    mine = {"r0": a, "r1": b, "r2": c}
    other = {q: frame @ t for q, t in mine.items()}
    out = placement_spread({"r0": status(mine), "r1": status(other)})
    assert out["compared"] == 1 and out["differing"] == 0


def test_a_placement_that_differs_is_named_with_its_size() -> None:
    mine = {"r0": Pose2(), "r1": Pose2(5.0, 0.0, 0.0), "r2": Pose2(0.0, 3.0, 1.0)}
    other = dict(mine, r2=Pose2(0.02, 3.0, 1.0 + math.radians(0.5)))
    out = placement_spread({"r0": status(mine), "r1": status(other),
                            "r2": SimpleNamespace(complete=None)})
    assert out["compared"] == 1 and out["differing"] == 1
    assert out["worst"][0][:2] == ["r1", "r2"]
    assert abs(out["max_shift_m"] - 0.02) < 1e-3 and abs(out["max_turn_deg"] - 0.5) < 1e-2
