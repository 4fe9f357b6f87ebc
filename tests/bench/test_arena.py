"""``mrgs bench arena`` on the real arena bags and layout."""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from pathlib import Path

import pytest

from mrgs.bench.arena import BAGS, LAYOUT, load_robot
from mrgs.cli.main import main


def test_a_bag_gives_dam_maps_and_a_trajectory(data_file: Callable[[str], Path]) -> None:
    log = load_robot(data_file(BAGS.format(slam="karto", robot=1)))
    assert log.received == 6 and 1 <= len(log.maps) <= 6
    assert all(g.data.size and (g.data != -1).any() for _, g in log.maps)
    times = [t for t, _ in log.maps]
    assert times == sorted(times) and times[0] == 0.0
    # ~137 s of /tf at 10 Hz, map -> odom -> base_link resolved
    assert 1000 < len(log.trajectory) < 1500
    assert log.span is not None and log.span[1] - log.span[0] > 100


@pytest.mark.slow
def test_bench_arena_json_figures_and_layout(data_file: Callable[[str], Path],
                                             tmp_path: Path) -> None:
    root = data_file(".")
    data_file(LAYOUT)
    out = tmp_path / "arena.json"
    assert main(["bench", "arena", "--data", str(root), "--slams", "karto",
                 "--out", str(tmp_path), "--json", str(out)]) == 0
    doc = json.loads(out.read_text())
    rec = doc["slams"]["karto"]
    assert set(rec) >= {"placed", "x", "y", "theta", "layout_agreement"}
    assert isinstance(rec["placed"], bool) and 0.0 <= rec["layout_agreement"] <= 1.0
    # the registration finds the arena whatever the fusion did: its outer wall is drawn
    assert rec["outline_recall"] > 0.8
    # each robot's own map on the layout implies robot 2's place in robot 1's frame
    if rec["placed"]:
        err = rec["layout_transform_error"]
        assert err["m"] < 0.2 and err["deg"] < 3.0
    else:
        assert rec["x"] is None and rec["layout_transform_error"] is None
    # the arena runs were recorded one after the other: no teammate to clear
    assert rec["runs_overlap_s"] == 0.0
    for name in ("arena_karto.png", "arena_karto_complete.yaml", "arena_karto_complete.png"):
        assert (tmp_path / name).stat().st_size > 100
    for pair in doc["simultaneous"].values():
        assert pair["runs_overlap_s"] > 60
        assert pair["footprint_cleared_total"] >= 0


def test_unknown_slam_is_a_clear_error(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["bench", "arena", "--slams", "cartographer"]) == 1
    assert "unknown SLAM(s) cartographer" in capsys.readouterr().err


def test_layout_transform_error_is_zero_for_equal_poses() -> None:
    from mrgs.bench.arena import _error
    from mrgs.geometry import Pose2

    t = Pose2(1.0, 2.0, 0.5)
    assert _error(t, t) == {"m": 0.0, "deg": 0.0}
    e = _error(Pose2(), Pose2(0.3, 0.4, math.radians(2.0)))
    assert e["m"] == pytest.approx(0.5) and e["deg"] == pytest.approx(2.0)
