"""Tests for :mod:`mrgs.io.tf`."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from mrgs.errors import GeometryError
from mrgs.geometry import Pose2, wrap_angle
from mrgs.io.rosmsg import StampedTransform as T
from mrgs.io.tf import TfBuffer

finite = st.floats(-100, 100, allow_nan=False)
poses = st.builds(Pose2, finite, finite, st.floats(-math.pi, math.pi, allow_nan=False))


def close(a: Pose2 | None, b: Pose2, tol: float = 1e-9) -> bool:
    assert a is not None
    return (abs(a.x - b.x) <= tol and abs(a.y - b.y) <= tol
            and abs(wrap_angle(a.theta - b.theta)) <= tol)


@given(poses, poses, poses)
def test_chain_composes_in_order(map_odom: Pose2, odom_base: Pose2, base_laser: Pose2) -> None:
    tf = TfBuffer()
    tf.add([T("/map", "/odom", 1.0, map_odom), T("odom", "base_link", 1.0, odom_base),
            T("base_link", "laser", 1.0, base_laser)])
    assert close(tf.lookup("map", "base_link", 1.0), map_odom @ odom_base)
    assert close(tf.lookup("/map", "/laser", 1.0), map_odom @ odom_base @ base_laser, 1e-8)
    assert close(tf.lookup("base_link", "map", 1.0), (map_odom @ odom_base).inverse())
    assert close(tf.lookup("laser", "odom", 1.0), (odom_base @ base_laser).inverse(), 1e-8)
    assert close(tf.lookup("odom", "odom", 1.0), Pose2())


def test_interpolation_and_wrap() -> None:
    tf = TfBuffer(max_extrapolation=0.5)
    tf.add([T("map", "odom", 0.0, Pose2(0.0, 0.0, 3.0)),
            T("map", "odom", 2.0, Pose2(2.0, -4.0, -3.0))])
    mid = tf.lookup("map", "odom", 1.0)
    assert close(mid, Pose2(1.0, -2.0, math.pi))
    quarter = tf.lookup("map", "odom", 0.5)
    assert close(quarter, Pose2(0.5, -1.0, 3.0 + 0.25 * (2 * math.pi - 6.0)))
    assert close(tf.lookup("map", "odom", 2.0), Pose2(2.0, -4.0, -3.0))
    assert close(tf.lookup("map", "odom", 2.4), Pose2(2.0, -4.0, -3.0))
    assert close(tf.lookup("map", "odom", -0.4), Pose2(0.0, 0.0, 3.0))
    assert tf.lookup("map", "odom", 2.6) is None
    assert tf.lookup("map", "odom", -0.6) is None


def test_lookup_many_matches_lookup() -> None:
    tf = TfBuffer()
    for k in range(5):
        tf.add([T("map", "odom", float(k), Pose2(k, 0.0, 0.1 * k)),
                T("odom", "base_link", k + 0.5, Pose2(0.0, k, -0.2 * k))])
    stamps = np.linspace(-1.0, 5.5, 40)
    rows = tf.lookup_many("map", "base_link", stamps)
    for s, row in zip(stamps, rows, strict=True):
        one = tf.lookup("map", "base_link", float(s))
        if one is None:
            assert np.isnan(row).all()
        else:
            assert close(one, Pose2(*row))
    assert np.isnan(rows[0]).all() and np.isfinite(rows[20]).all()


def test_static_duplicates_and_missing_frames() -> None:
    tf = TfBuffer()
    tf.add([T("base_link", "laser", 0.0, Pose2(0.2, 0.0, 0.0))], static=True)
    tf.add([T("map", "odom", 5.0, Pose2(1.0, 0.0, 0.0)),
            T("map", "odom", 5.0, Pose2(2.0, 0.0, 0.0))])
    assert close(tf.lookup("base_link", "laser", 1e6), Pose2(0.2, 0.0, 0.0))
    assert close(tf.lookup("map", "odom", 5.0), Pose2(2.0, 0.0, 0.0))
    assert tf.lookup("map", "laser", 5.0) is None
    assert tf.lookup("map", "nowhere", 5.0) is None
    assert tf.frames == {"base_link", "laser", "map", "odom"}
    assert tf.edges() == [("base_link", "laser", 1), ("map", "odom", 1)]
    assert tf.time_range("/map", "/odom") == (5.0, 5.0)
    assert tf.time_range("odom", "map") is None
    assert len(tf.transforms()) == 2


def test_non_finite_transform() -> None:
    with pytest.raises(GeometryError, match="map -> odom"):
        TfBuffer().add([T("/map", "odom", 0.0, Pose2(math.nan, 0.0, 0.0))])
    with pytest.raises(GeometryError):
        TfBuffer().add([T("map", "odom", math.inf, Pose2())])


def test_track_follows_the_robot_edge_thinned_to_the_rate() -> None:
    from mrgs.io.tf import thin_stamps

    buf = TfBuffer()
    buf.add([T("map", "odom", 0.0, Pose2(1.0, 0.0, 0.0))], static=True)
    buf.add([T("odom", "base_link", k / 50, Pose2(0.1 * k / 50, 0.0, 0.0))
             for k in range(501)])  # 10 s at 50 Hz
    stamps, poses = buf.track("map", "base_link", max_rate=20.0)
    assert 195 <= stamps.size <= 201
    assert np.all(np.diff(stamps) > 0) and np.diff(stamps).max() < 2 / 20 + 1e-9
    assert np.allclose(poses[:, 0], 1.0 + 0.1 * stamps)
    assert buf.track("map", "nowhere")[0].size == 0
    assert thin_stamps(np.array([0.0, 0.01, 0.2, 0.21, 0.5]), 5.0).tolist() == [0.0, 0.2, 0.5]
