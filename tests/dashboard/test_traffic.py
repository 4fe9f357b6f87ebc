"""The dashboard's per-channel traffic view (:mod:`mrgs.dashboard.traffic`)."""

from __future__ import annotations

from mrgs.dashboard.state import DashboardState
from mrgs.dashboard.traffic import traffic_view
from mrgs.status import CompressionStatus, RobotStatus


def _status(robot: str, by: dict[str, int], seed: int = 0) -> RobotStatus:
    return RobotStatus(robot=robot, time=1.0, bytes_sent=sum(by.values()),
                       bytes_sent_by_channel=by, overhead_bytes=sum(by.values()) // 4,
                       compression=CompressionStatus(seed_bytes=seed))


def test_rows_per_robot_and_team_against_the_seed() -> None:
    view = traffic_view([_status("r1", {"map": 800, "pose": 200}, seed=4000),
                         _status("r2", {"map": 600, "digest": 100, "repair": 300}, seed=4000)])
    assert view["channels"] == ["map", "pose", "status", "digest", "repair", "align",
                                "other"]
    r1, r2 = view["robots"]
    assert r1["id"] == "r1" and r1["total"] == 1000 and r1["by_channel"]["status"] == 0
    assert r2["framing"] == 250
    team = view["team"]
    assert team["total"] == 2000 and team["by_channel"]["map"] == 1400
    assert team["seed_over_sent"] == 4.0


def test_an_unmetered_robot_counts_as_other_and_the_snapshot_has_the_view() -> None:
    old = RobotStatus(robot="r9", time=1.0, bytes_sent=1234)
    assert traffic_view([old])["robots"][0]["by_channel"]["other"] == 1234
    state = DashboardState("t")
    state.update_status(_status("r1", {"map": 10, "pose": 5}))
    snap = state.snapshot()
    assert snap["traffic"]["team"]["by_channel"]["pose"] == 5
