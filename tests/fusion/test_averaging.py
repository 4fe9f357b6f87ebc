"""Robust motion averaging: exact recovery, and a wrong edge shows in its residual."""

from __future__ import annotations

import itertools
import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from mrgs.errors import FusionError
from mrgs.fusion.averaging import Edge, average_poses
from mrgs.geometry import Pose2

poses = st.builds(Pose2, st.floats(-20, 20), st.floats(-20, 20), st.floats(-math.pi, math.pi))


@given(st.lists(poses, min_size=3, max_size=6))
def test_exact_edges_give_back_the_poses(truth: list[Pose2]) -> None:
    names = [f"r{i}" for i in range(len(truth))]
    frame = truth[0].inverse()
    edges = [Edge(names[i], names[j], truth[i].inverse() @ truth[j])
             for i, j in itertools.combinations(range(len(truth)), 2)]
    out = average_poses(edges, names[0])
    for name, pose in zip(names, truth, strict=True):
        dt, dr = out.poses[name].distance(frame @ pose)
        assert dt < 1e-6 and dr < 1e-6
    assert max(r[0] for r in out.residuals) < 1e-6


def test_one_wrong_edge_is_outvoted_and_flagged() -> None:
    truth = [Pose2(0, 0, 0), Pose2(3, 1, 0.5), Pose2(-2, 4, -1.0), Pose2(5, -3, 2.0)]
    names = ["a", "b", "c", "d"]
    edges = []
    for i, j in itertools.combinations(range(4), 2):
        t = truth[i].inverse() @ truth[j]
        if (i, j) == (1, 2):
            t = t @ Pose2(1.5, -1.0, 0.3)  # a wrong alignment
        edges.append(Edge(names[i], names[j], t))
    out = average_poses(edges, "a")
    assert out.poses["d"].distance(truth[3])[0] < 0.2
    worst = max(range(len(edges)), key=lambda k: out.residuals[k][0])
    assert (edges[worst].i, edges[worst].j) == ("b", "c")


def test_disconnected_graph_is_an_error() -> None:
    with pytest.raises(FusionError, match="connected"):
        average_poses([Edge("a", "b", Pose2()), Edge("c", "d", Pose2())], "a")
