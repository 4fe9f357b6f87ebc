"""DashboardState: statuses in, team table, links, fusion and complete maps out."""

from __future__ import annotations

import threading
from typing import Any

import numpy as np
import pytest

from mrgs.complete.mosaic import render_mosaic
from mrgs.dashboard import DashboardState
from mrgs.errors import ConfigError
from mrgs.geometry import Pose2
from mrgs.status import PeerStatus, RobotStatus


def pose_of(d: dict[str, float]) -> Pose2:
    return Pose2(d["x"], d["y"], d["theta"])


def feed(state: DashboardState, mission: Any, now: float) -> dict[str, RobotStatus]:
    statuses = mission.step(now)
    for name, st in statuses.items():
        state.update_status(st, received=now)
        r = mission.robots[name]
        state.update_local_map(name, r.maps[r.index].grid, st.map_version or 0)
    return statuses


def test_team_rows_counters_and_rates(corridor: Any) -> None:
    state = DashboardState("corridor", clock=lambda: 1003.0)
    for k in range(3):
        statuses = feed(state, corridor, 1000.0 + k)
    snap = state.snapshot()
    rows = {r["id"]: r for r in snap["robots"]}
    assert sorted(rows) == ["r1", "r2", "r3"]
    for name, st in statuses.items():
        row = rows[name]
        assert row["bytes_sent"] == st.bytes_sent > 0
        assert row["bytes_received"] == st.bytes_received > 0
        assert row["map_version"] == 3
        assert row["mode"] == "distributed"
        assert row["liveness"] == "unknown"  # nobody reported liveliness yet
        assert row["age"] == pytest.approx(1.0)
        assert row["placed"] == ["r1", "r2", "r3"]
        # the slope of the last samples within the 5 s window: all of them here
        hist = state._robots[name].sent.points()
        assert row["rate_sent"] == pytest.approx((hist[-1][1] - hist[0][1]) / 2.0)
    total = sum(st.compression.raw_bytes for st in statuses.values())
    assert snap["compression"]["raw"] == total
    assert snap["compression"]["seed"] < total / 20  # crop + LZ4 of these sparse maps
    assert snap["views"][:3] == [["complete", "r1"], ["complete", "r2"], ["complete", "r3"]]


def test_links_from_reports_and_observations() -> None:
    state = DashboardState(clock=lambda: 10.0)
    st = RobotStatus(robot="b", time=9.0, peers={"a": PeerStatus(alive=True, bytes_received=500)})
    state.update_status(st)
    state.record_link("a", "b", 200, t=9.5)  # an observer saw less than b reports
    state.record_link("b", "a", 300, t=9.5)
    links = {(k["src"], k["dst"]): k for k in state.snapshot()["links"]}
    assert links[("a", "b")]["bytes"] == 500  # the larger count, never the sum
    assert links[("a", "b")]["heard"] is True
    assert links[("b", "a")]["bytes"] == 300
    state.set_alive("a", False, 9.8)
    links = {(k["src"], k["dst"]): k for k in state.snapshot()["links"]}
    assert links[("a", "b")]["heard"] is False
    assert links[("a", "b")]["rate"] == 0.0 and links[("a", "b")]["bytes"] == 500
    with pytest.raises(ConfigError, match="negative"):
        state.record_link("a", "b", -1)


def test_liveliness_and_rejections() -> None:
    state = DashboardState()
    state.update_status(RobotStatus(robot="a", time=1.0, rejected={"bad_signature": 2}))
    state.update_status(RobotStatus(robot="b", time=1.0, rejected={"bad_signature": 1,
                                                                   "replay": 4}))
    state.set_alive("a", True, 1.0)
    state.set_alive("b", True, 1.0)
    state.set_alive("b", False, 2.0)
    snap = state.snapshot()
    assert {r["id"]: r["liveness"] for r in snap["robots"]} == {"a": "alive", "b": "lost"}
    assert snap["rejected"] == {"bad_signature": 3, "replay": 4}
    with pytest.raises(ConfigError, match="empty 'robot'"):
        state.update_status(RobotStatus())


def test_older_status_is_ignored_and_fusions_are_not_repeated(corridor: Any) -> None:
    state = DashboardState()
    first = feed(state, corridor, 1000.0)
    second = feed(state, corridor, 1001.0)
    state.update_status(first["r1"])  # late duplicate of an older report
    assert state.status("r1") is second["r1"]
    n = len(state.snapshot()["fusion"])
    state.update_status(second["r1"])
    assert len(state.snapshot()["fusion"]) == n
    decisions = state.snapshot()["fusion"]
    # newest first, one row per (robot, decision), with what the merge tree said
    want = {(n, tuple(f.left), tuple(f.right), f.time, f.acceptance, f.overlap, f.reason)
            for n, st in second.items() for f in st.fusion}
    got = [(f["robot"], tuple(f["left"]), tuple(f["right"]), f["time"], f["acceptance"],
            f["overlap"], f["reason"]) for f in decisions]
    assert set(got) == want and len(got) == len(want)
    assert [g[3] for g in got] == sorted((g[3] for g in got), reverse=True)


def test_rejected_fusions_keep_their_reason() -> None:
    from mrgs.status import FusionRecord

    state = DashboardState()
    bad = FusionRecord(["a"], ["b"], False, 0.41, 0.12, "acceptance 0.41 < 0.9", "align", 5.0)
    state.update_status(RobotStatus(robot="a", time=5.0, fusion=[bad]))
    (row,) = state.snapshot()["fusion"]
    assert row == {"robot": "a", "left": ["a"], "right": ["b"], "accepted": False,
                   "acceptance": 0.41, "overlap": 0.12, "reason": "acceptance 0.41 < 0.9",
                   "source": "align", "time": 5.0}


def test_complete_view_is_the_mosaic_of_held_maps(corridor: Any) -> None:
    state = DashboardState()
    for k in range(2):
        statuses = feed(state, corridor, 1000.0 + k)
    view = state.map_view(("complete", "r2"))
    assert view is not None and view.source == "mosaic" and not view.missing
    transforms = statuses["r2"].complete.transforms  # type: ignore[union-attr]
    names = sorted(transforms)
    expect = render_mosaic([corridor.robots[n].maps[corridor.robots[n].index].grid for n in names],
                           [pose_of(transforms[n]) for n in names])
    assert view.grid.shape == expect.shape and view.grid.origin == expect.origin
    assert np.count_nonzero(view.grid.data != expect.data) <= 1e-4 * expect.data.size
    assert transforms["r2"] == pytest.approx({"x": 0.0, "y": 0.0, "theta": 0.0}, abs=1e-9)
    # markers: each robot's own pose carried into r2's frame
    marks = {m.robot: m.pose for m in view.markers}
    assert sorted(marks) == ["r1", "r2", "r3"]
    r1 = corridor.robots["r1"]
    own = r1.maps[r1.index].pose
    assert own is not None
    want = pose_of(transforms["r1"]) @ own
    assert marks["r1"].x == pytest.approx(want.x) and marks["r1"].y == pytest.approx(want.y)
    # cached: same grid object until a version changes
    assert state.map_view(("complete", "r2")).grid is view.grid  # type: ignore[union-attr]
    feed(state, corridor, 1002.0)
    assert state.map_view(("complete", "r2")).grid is not view.grid  # type: ignore[union-attr]


def test_complete_view_falls_back_to_the_robots_own_file(corridor: Any) -> None:
    state = DashboardState()
    st = corridor.step(1000.0)["r1"]
    state.update_status(st)
    assert state.map_view(("complete", "r1")) is None  # no maps at all yet
    own = corridor.robots["r1"].maps[0].grid
    state.update_complete_map("r1", own, 1)
    view = state.map_view(("complete", "r1"))
    assert view is not None and view.source == "complete" and view.grid is own
    assert state.map_view(("local", "r2")) is None
    state.update_local_map("r2", own, 4)
    state.update_local_map("r2", corridor.robots["r2"].maps[0].grid, 3)  # older: ignored
    local = state.map_view(("local", "r2"))
    assert local is not None and local.grid is own and local.versions == (("r2", 4),)
    with pytest.raises(ConfigError, match="unknown map view"):
        state.map_view(("merged", "r1"))


def test_wait_changed_wakes_on_update() -> None:
    state = DashboardState()
    rev = state.revision
    woke = threading.Event()

    def waiter() -> None:
        if state.wait_changed(rev, timeout=10.0) != rev:
            woke.set()

    t = threading.Thread(target=waiter)
    t.start()
    state.set_alive("a", True)
    t.join(10.0)
    assert woke.is_set()
    assert state.wait_changed(state.revision, timeout=0.0) == state.revision


def test_bad_transforms_are_skipped() -> None:
    state = DashboardState()
    st = RobotStatus(robot="a", time=1.0)
    from mrgs.status import CompleteStatus

    st.complete = CompleteStatus(reference="a", transforms={"a": {"x": 0.0, "y": 0.0,
                                                                  "theta": 0.0},
                                                            "b": {"x": "nan"}})  # type: ignore[dict-item]
    state.update_status(st)
    from mrgs.grid import OccupancyGrid

    state.update_local_map("a", OccupancyGrid(np.zeros((4, 4), np.int8), 0.1), 1)
    view = state.map_view(("complete", "a"))
    assert view is not None and view.versions == (("a", 1),) and view.missing == ()
