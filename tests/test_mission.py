"""`mrgs mission` end to end: robot processes, real Zenoh sessions on loopback, real bags."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from mrgs.cli.main import main
from mrgs.errors import ConfigError
from mrgs.mission import MissionConfig, RobotPlan, percentile, plan_mission, update_latencies
from mrgs.status import RobotStatus


@pytest.mark.slow
def test_three_robot_mission_converges(tmp_path: Path) -> None:
    report = tmp_path / "report.json"
    code = main(["mission", "--out", str(tmp_path / "m"), "--json", str(report),
                 "--speed", "8", "--timeout", "90", "--idle", "8"])
    doc = json.loads(report.read_text())
    assert code == 0, doc
    assert doc["converged"] is True
    assert set(doc["robots"]) == {"isr_small1", "isr_small2", "isr_small3"}
    for robot in doc["robots"].values():
        assert sorted(robot["placed"]) == ["isr_small1", "isr_small2", "isr_small3"]
        assert robot["bytes_sent"] > 0 and robot["bytes_received"] > 0
        assert Path(robot["complete_map"]).exists()
        assert robot["map_bytes_sent"] < robot["map_bytes_seed_lz4"]
        by = robot["bytes_sent_by_channel"]
        assert set(by) == {"map", "pose", "status", "digest", "repair", "other"}
        assert sum(by.values()) == robot["bytes_sent"] and by["status"] == 0
        assert by["map"] == robot["map_bytes_sent"] and by["pose"] > 0
        # idle: pose heartbeats and a rare digest only
        assert robot["idle_bytes_per_s"] is not None and robot["idle_bytes_per_s"] <= 50
    assert doc["latency_s"]["p95"] is not None
    assert doc["pose_latency_s"]["n"] > 0 and doc["pose_latency_s"]["p95"] is not None
    assert doc["traffic"]["bytes_sent"] == sum(r["bytes_sent"] for r in doc["robots"].values())
    st = RobotStatus.read(tmp_path / "m" / "isr_small1" / "status.json")
    assert st.complete is not None
    assert set(st.complete.poses) == set(st.complete.pose_stamps) == set(doc["robots"])


def test_plans_per_mode() -> None:
    d = plan_mission(MissionConfig(mode="distributed"))
    assert [p.mode for p in d] == ["distributed"] * 3
    c = plan_mission(MissionConfig(mode="central"))
    assert [p.mode for p in c] == ["mapper", "mapper", "mapper", "central"]
    m = plan_mission(MissionConfig(mode="mixed", dataset="arena"))
    assert [p.mode for p in m] == ["distributed", "mapper", "central"]
    with pytest.raises(ConfigError, match="unknown dataset"):
        plan_mission(MissionConfig(dataset="nowhere"))
    with pytest.raises(ConfigError, match="has 2 robots"):
        plan_mission(MissionConfig(dataset="arena", robots=3))


def test_latency_counts_first_inclusion_of_that_version_or_newer() -> None:
    plans = [RobotPlan("a", "distributed", "x"), RobotPlan("b", "distributed", "y")]
    a = RobotStatus(robot="a", published={"1": 10.0, "2": 20.0, "3": 30.0})
    b = RobotStatus(robot="b", included_at={"a": {"1": 11.0, "3": 30.5}})
    lat = sorted(update_latencies({"a": a, "b": b}, plans))
    assert lat == pytest.approx([0.5, 1.0, 10.5])
    assert percentile(lat, 50) == pytest.approx(1.0)
    assert percentile([], 95) is None
