"""`mrgs mission` end to end: robot processes, real Zenoh sessions on loopback, real bags."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from mrgs.cli.main import main
from mrgs.errors import ConfigError
from mrgs.node.mission import (
    MissionConfig,
    RobotPlan,
    clear_previous,
    percentile,
    plan_mission,
    update_latencies,
)
from mrgs.status import RobotStatus

from ..waiting import wait_until as _poll


@pytest.mark.slow
def test_three_robot_mission_converges(tmp_path: Path) -> None:
    report = tmp_path / "report.json"
    code = main(["mission", "--out", str(tmp_path / "m"), "--json", str(report),
                 "--speed", "8", "--timeout", "90", "--idle", "15"])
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
        assert set(by) == {"map", "pose", "status", "digest", "repair", "align", "other"}
        assert sum(by.values()) == robot["bytes_sent"] and by["status"] == 0
        assert by["map"] == robot["map_bytes_sent"] and by["pose"] > 0
        # idle, from convergence on: pose heartbeats, the digest summaries' repeats and
        # the quiet-time refresh's shared alignments (an 8 s window measured 22-52 B/s)
        assert robot["idle_bytes_per_s"] is not None and robot["idle_bytes_per_s"] <= 50
    # global searches divided across the team and shared: fewer than one per pair per robot
    counts = [r["alignments"] for r in doc["robots"].values()]
    # every search run here is published, and so is a refresh's tracking of a held one
    assert all(c.get("published", 0) == c.get("global", 0) + c.get("refresh_tracked", 0)
               for c in counts)
    assert sum(c.get("shared_accepted", 0) + c.get("shared_tracked", 0)
               + c.get("shared_rejection", 0) for c in counts) > 0
    assert sum(r["bytes_sent_by_channel"]["align"] for r in doc["robots"].values()) > 0
    assert all(not r["rejected_messages"].get("alignment_unverified") for r in
               doc["robots"].values())
    assert doc["latency_s"]["p95"] is not None
    assert doc["pose_latency_s"]["n"] > 0 and doc["pose_latency_s"]["p95"] is not None
    assert doc["traffic"]["bytes_sent"] == sum(r["bytes_sent"] for r in doc["robots"].values())
    st = RobotStatus.read(tmp_path / "m" / "isr_small1" / "status.json")
    assert st.complete is not None
    assert set(st.complete.poses) == set(st.complete.pose_stamps) == set(doc["robots"])


def test_a_new_mission_clears_what_an_earlier_one_left_for_its_robots(tmp_path: Path) -> None:
    """Stored maps would be resumed by the new robots and an old status.json read as
    their progress (a mission run where another had run reported "converged" at once)."""
    for robot in ("r1", "r2", "other"):
        maps = tmp_path / robot / "state" / "maps"
        maps.mkdir(parents=True)
        (maps / "r1.npz").write_bytes(b"old map")
        (tmp_path / robot / "state" / "epoch").write_text("7")
        (tmp_path / robot / "status.json").write_text("{}")
        (tmp_path / robot / "complete.png").write_bytes(b"png")
    assert clear_previous(tmp_path, ["r1", "r2", "r3"]) == ["r1", "r2"]
    for robot in ("r1", "r2"):
        assert not (tmp_path / robot / "status.json").exists()
        assert not (tmp_path / robot / "state" / "maps").exists()
        assert (tmp_path / robot / "state" / "epoch").read_text() == "7"   # epochs go on
        assert (tmp_path / robot / "complete.png").exists()
    assert (tmp_path / "other" / "status.json").exists()   # not a robot of this mission
    assert clear_previous(tmp_path, ["r1"]) == []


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


def _robots_of(out: Path) -> list[int]:
    """Pids of the live ``mrgs robot`` processes writing under ``out`` (zombies excluded)."""
    pids = []
    for proc in Path("/proc").iterdir():
        if not proc.name.isdigit():
            continue
        try:
            argv = (proc / "cmdline").read_bytes().split(b"\0")
            state = (proc / "stat").read_text().rsplit(")", 1)[1].split()[0]
        except OSError:
            continue
        if state != "Z" and b"robot" in argv and any(a.startswith(str(out).encode())
                                                     for a in argv):
            pids.append(int(proc.name))
    return pids


def _logs(out: Path) -> str:
    """The end of each robot's log (what a failed stop says about where it waited)."""
    return "".join(f"\n--- {p.parent.name}:\n" + "".join(p.read_text().splitlines(True)[-8:])
                   for p in sorted(out.glob("*/robot.log")))


@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc/self/cmdline").exists(), reason="needs /proc")
@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT, signal.SIGHUP, signal.SIGKILL],
                         ids=lambda s: signal.Signals(s).name)
def test_stopped_mission_leaves_no_robot_running(tmp_path: Path, signum: int) -> None:
    out = tmp_path / "m"
    mission = subprocess.Popen(
        [sys.executable, "-m", "mrgs", "mission", "--out", str(out), "--speed", "1"],
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        assert _poll(lambda: all((out / f"isr_small{i}" / "status.json").exists()
                                 for i in (1, 2, 3)) or mission.poll() is not None, 120)
        assert mission.poll() is None, mission.communicate()[1].decode(errors="replace")
        assert len(_robots_of(out)) == 3
        mission.send_signal(signum)
        t0 = time.monotonic()
        # The spec: no robot of the mission is alive 5 s after the signal.
        gone = _poll(lambda: not _robots_of(out), 5.0)
        assert gone, (f"robots still running 5 s after {signal.Signals(signum).name}: "
                      + _logs(out))
        print(f"{signal.Signals(signum).name}: no robot left after "
              f"{time.monotonic() - t0:.2f} s (machine under load)")
        mission.wait(60)
    finally:
        for pid in _robots_of(out):
            os.kill(pid, signal.SIGKILL)
        if mission.poll() is None:
            mission.kill()
            mission.wait(10)
    if signum == signal.SIGKILL:
        # No report from a killed mission: each robot's log says why it stopped.
        for i in (1, 2, 3):
            log = (out / f"isr_small{i}" / "robot.log").read_text()
            assert "is gone: stopping" in log, log
    else:
        doc = json.loads((out / "report.json").read_text())
        assert doc["reason"] == "interrupted" and doc["converged"] is False
        assert doc["signal"] == signal.Signals(signum).name
        assert mission.returncode == 128 + signum
    for i in (1, 2, 3):   # every robot wrote its final status on the way out
        assert RobotStatus.read(out / f"isr_small{i}" / "status.json").robot == f"isr_small{i}"
