"""Pose rate, deadband and heartbeat (:mod:`mrgs.node.poses`)."""

from __future__ import annotations

import itertools
import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from mrgs.errors import ConfigError
from mrgs.geometry import Pose2
from mrgs.node.poses import PosePolicy, PoseSender, StampedPose, TeamPoses, moved


def _run(sender: PoseSender, poses: list[tuple[float, Pose2]], until: float,
         step: float = 0.05) -> list[tuple[float, StampedPose]]:
    """Feed poses at their times and poll every ``step`` s; the (time, pose) sent."""
    out = []
    pending = sorted(poses, key=lambda p: p[0])
    t = 0.0
    while t <= until + 1e-9:
        while pending and pending[0][0] <= t:
            stamp, pose = pending.pop(0)
            sender.update(pose, stamp)
        sent = sender.due(t)
        if sent is not None:
            out.append((t, sent))
        t = round(t + step, 9)
    return out


def test_moving_robot_is_sent_at_the_rate() -> None:
    sender = PoseSender(PosePolicy(rate=2.0))
    track = [(i / 10, Pose2(0.03 * i, 0.0, 0.0)) for i in range(101)]  # 0.3 m/s, 10 Hz
    sent = _run(sender, track, 10.0)
    assert 19 <= len(sent) <= 21
    gaps = [b[0] - a[0] for a, b in itertools.pairwise(sent)]
    assert min(gaps) >= 0.5 - 1e-9
    # what is sent is the newest pose: at most one source period old
    assert all(t - p.stamp <= 0.1 + 1e-9 for t, p in sent)


def test_standing_robot_sends_only_heartbeats() -> None:
    sender = PoseSender(PosePolicy(rate=2.0, heartbeat=5.0))
    jitter = [(i / 10, Pose2(0.01 * (i % 2), 0.0, math.radians(0.5) * (i % 3)))
              for i in range(301)]  # 1 cm / 1 deg of noise: inside the deadband
    sent = _run(sender, jitter, 30.0)
    assert [round(t) for t, _ in sent] == [0, 5, 10, 15, 20, 25, 30]


def test_turning_on_the_spot_passes_the_angular_deadband() -> None:
    sender = PoseSender(PosePolicy(rate=2.0, heartbeat=100.0))
    spin = [(i / 10, Pose2(0.0, 0.0, math.radians(1.0) * i)) for i in range(51)]  # 10 deg/s
    sent = _run(sender, spin, 5.0)
    assert len(sent) >= 9


def test_no_pose_no_message_and_rate_zero_silences() -> None:
    assert PoseSender().due(10.0) is None
    quiet = PoseSender(PosePolicy(rate=0.0))
    quiet.update(Pose2(), 0.0)
    assert quiet.due(10.0) is None


def test_older_source_pose_is_ignored() -> None:
    sender = PoseSender()
    sender.update(Pose2(1.0, 0.0, 0.0), 5.0)
    sender.update(Pose2(9.0, 0.0, 0.0), 4.0)
    assert sender.latest == StampedPose(Pose2(1.0, 0.0, 0.0), 5.0)


@pytest.mark.parametrize("field", ["rate", "deadband_m", "deadband_rad", "heartbeat"])
def test_policy_is_validated(field: str) -> None:
    with pytest.raises(ConfigError):
        PosePolicy(**{field: -1.0})
    with pytest.raises(ConfigError):
        PosePolicy(**{field: math.nan})


@given(st.floats(-math.pi, math.pi), st.floats(-0.03, 0.03))
def test_deadband_is_symmetric_across_the_wrap(theta: float, d: float) -> None:
    a, b = Pose2(0.0, 0.0, theta), Pose2(0.0, 0.0, theta + d)
    assert moved(a, b, 0.05, 0.035) == moved(b, a, 0.05, 0.035) == (abs(d) > 0.035)


def test_team_poses_keep_the_newest_and_measure_latency() -> None:
    team = TeamPoses(keep=3)
    assert team.received("r2", Pose2(1.0, 0.0, 0.0), 10.0, 10.25)
    assert not team.received("r2", Pose2(5.0, 0.0, 0.0), 9.0, 10.3)  # older: ignored
    assert not team.received("r2", Pose2(1.0, 0.0, 0.0), 10.0, 15.0)  # heartbeat repeat
    assert team.received("r2", Pose2(2.0, 0.0, 0.0), 11.0, 11.5)
    assert team.latencies() == [0.25, 0.5]
    assert team.get("r2") == StampedPose(Pose2(2.0, 0.0, 0.0), 11.0)
    placed = TeamPoses.in_complete({"r2": Pose2(10.0, 0.0, math.pi / 2), "r3": Pose2()},
                                   team.all())
    assert list(placed) == ["r2"]  # r3 has no pose yet
    p = placed["r2"].pose
    assert (p.x, p.y) == pytest.approx((10.0, 2.0)) and placed["r2"].stamp == 11.0
