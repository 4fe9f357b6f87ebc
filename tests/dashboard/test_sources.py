"""Sources: status folders polled, and a silent observer on the team's transport."""

from __future__ import annotations

import threading
from pathlib import Path
from typing import Any

import numpy as np

from mrgs.dashboard import DashboardState, StatusFolderSource, TransportSource
from mrgs.status import RobotStatus
from mrgs.transport import TeamKeys


class Clock:
    def __init__(self, t: float) -> None:
        self.t = t

    def __call__(self) -> float:
        return self.t


def test_folder_source_reads_statuses_maps_and_staleness(corridor: Any, tmp_path: Path) -> None:
    state = DashboardState()
    statuses = corridor.step(1000.0)
    corridor.write_folders(tmp_path, statuses)
    (tmp_path / "notes").mkdir()  # a folder without a status is not a robot
    clock = Clock(1000.5)
    src = StatusFolderSource([tmp_path], state, lost_after=5.0, clock=clock)
    assert src.poll() == 6  # three statuses, three local maps
    assert state.robots() == ["r1", "r2", "r3"]
    local = state.map_view(("local", "r2"))
    assert local is not None
    r2 = corridor.robots["r2"]
    assert np.array_equal(local.grid.data, r2.maps[r2.index].grid.data)
    rows = {r["id"]: r for r in state.snapshot()["robots"]}
    assert {r["liveness"] for r in rows.values()} == {"alive"}
    assert src.poll() == 0  # nothing changed
    # r1 and r2 go on, r3 stops writing: after lost_after it is shown lost
    statuses = corridor.step(1001.0)
    corridor.write_folders(tmp_path, {k: v for k, v in statuses.items() if k != "r3"})
    clock.t = 1009.0
    src.poll()
    assert state.status("r1").map_version == 2  # type: ignore[union-attr]
    rows = {r["id"]: r for r in state.snapshot()["robots"]}
    assert rows["r3"]["liveness"] == "lost"
    assert rows["r1"]["liveness"] == "alive"  # its file is fresh (mtime)


def test_folder_source_reports_bad_files_and_keeps_going(tmp_path: Path) -> None:
    state = DashboardState()
    (tmp_path / "a").mkdir()
    (tmp_path / "a" / "status.json").write_text("{not json")
    RobotStatus(robot="b", time=5.0).write(tmp_path / "b.json")
    src = StatusFolderSource([tmp_path, tmp_path / "b.json"], state, clock=Clock(5.0))
    assert src.poll() == 1
    assert state.robots() == ["b"]
    assert "not valid JSON" in src.errors[tmp_path / "a" / "status.json"]
    # the complete map a status names is loaded; a broken one is an error, not a crash
    st = RobotStatus(robot="c", time=5.0)
    from mrgs.status import CompleteStatus

    st.complete = CompleteStatus(reference="c", version=2, path="complete.yaml")
    (tmp_path / "c").mkdir()
    (tmp_path / "c" / "complete.yaml").write_text("image: missing.pgm\nresolution: 0.05\n"
                                                  "origin: [0, 0, 0]\n")
    st.write(tmp_path / "c" / "status.json")
    src.poll()
    assert "c" in state.robots()
    assert any(p.name == "complete.yaml" for p in src.errors)


def test_folder_source_thread_polls(corridor: Any, tmp_path: Path) -> None:
    state = DashboardState()
    corridor.write_folders(tmp_path, corridor.step(1000.0))
    rev = state.revision
    with StatusFolderSource([tmp_path], state, interval=0.05):
        state.wait_changed(rev, timeout=10.0)
        for _ in range(100):
            if len(state.robots()) == 3:
                break
            state.wait_changed(state.revision, timeout=0.2)
    assert state.robots() == ["r1", "r2", "r3"]


def wait_for(state: DashboardState, cond: Any, timeout: float = 10.0) -> bool:
    done = threading.Event()
    rev = state.revision
    for _ in range(int(timeout / 0.05)):
        if cond():
            done.set()
            break
        rev = state.wait_changed(rev, 0.05)
    return done.is_set()


def test_transport_source_is_a_silent_observer(corridor: Any) -> None:
    state = DashboardState("corridor")
    observer = corridor.observer()
    with TransportSource(observer, corridor.team, corridor.key, state) as src:
        # liveliness tokens are unsigned: no robot shows before a signed status or map
        assert not state.robots()
        corridor.step(1000.0)
        assert wait_for(state, lambda: len(state.robots()) == 3)
        corridor.forge()
        corridor.step(1001.0)
        statuses = corridor.step(1002.0)
        assert wait_for(state, lambda: all(
            (state.status(n) or RobotStatus()).time == 1002.0 for n in statuses))
        # every local map rebuilt bit for bit from the real wire stream
        for name in statuses:
            assert wait_for(state, lambda n=name: (v := state.map_view(("local", n)))
                            is not None and v.versions == ((n, 3),))
            view = state.map_view(("local", name))
            sent = corridor.robots[name].publisher.current
            assert view is not None and np.array_equal(view.grid.data, sent.data)
        rows = {r["id"]: r for r in state.snapshot()["robots"]}
        assert {r["liveness"] for r in rows.values()} == {"alive"}
        assert state.snapshot()["rejected"] == {"bad_signature": 3}
        assert src.team_maps is not None and src.team_maps.rejected["bad_signature"] == 1
        corridor.kill("r3")
        assert wait_for(state, lambda: state.snapshot()["robots"][2]["liveness"] == "lost")
        view = state.map_view(("complete", "r1"))
        assert view is not None and not view.missing and len(view.markers) == 3
    # silent: the observer published nothing, and no robot received a byte from it
    assert observer.stats.snapshot().bytes_sent == 0
    assert all(src_name != observer.session_id
               for (src_name, _dst) in corridor.hub.link_bytes())


def test_transport_source_counts_malformed_statuses(corridor: Any) -> None:
    state = DashboardState()
    src = TransportSource(corridor.observer(), corridor.team, None, state)
    from mrgs.transport import Sample

    src.handle(Sample("mrgs/corridor/r1/status", b"{oops"))
    src.handle(Sample("mrgs/corridor/r1/status", RobotStatus(robot="r2").to_json().encode()))
    src.handle(Sample("elsewhere/x", b""))
    src.handle(Sample("mrgs/corridor/r1/map", b"ignored without a key"))
    assert src.rejected == {"bad_status": 1, "status_robot_mismatch": 1, "bad_key": 1}
    assert state.robots() == []


def test_late_observer_waits_for_a_keyframe_or_catches_up(corridor: Any) -> None:
    corridor.stride = 1  # consecutive GMapping maps: small deltas, not keyframes
    corridor.step(1000.0)
    corridor.step(1001.0)  # keyframes went out before the observers joined
    silent_state, eager_state = DashboardState(), DashboardState()
    silent_t, eager_t = corridor.observer(), corridor.observer()
    with TransportSource(silent_t, corridor.team, corridor.key, silent_state), \
            TransportSource(eager_t, corridor.team, corridor.key, eager_state, catch_up=True):
        statuses = corridor.step(1002.0)  # deltas only
        assert wait_for(eager_state, lambda: all(
            eager_state.map_view(("local", n)) is not None for n in statuses))
        for name in statuses:
            view = eager_state.map_view(("local", name))
            assert view is not None
            assert np.array_equal(view.grid.data, corridor.robots[name].publisher.current.data)
        assert wait_for(silent_state, lambda: all(
            (silent_state.status(n) or RobotStatus()).time == 1002.0 for n in statuses))
        # the silent one holds exactly the maps that came as keyframes
        kinds = {n: corridor.robots[n].last_kind for n in statuses}
        assert "delta" in kinds.values()
        assert {n for n in statuses if silent_state.map_view(("local", n)) is not None} == \
            {n for n, k in kinds.items() if k == "keyframe"}
    assert silent_t.stats.snapshot().bytes_sent == 0
    assert eager_t.stats.snapshot().bytes_sent > 0  # three signed keyframe requests


def test_transport_source_never_shows_names_only_unsigned_tokens_used(corridor: Any) -> None:
    """Liveliness tokens are unsigned: an invented name stays out of the view; a teammate
    shows once its signed status or map arrives, with the liveliness it had meanwhile."""
    state = DashboardState("corridor")
    ghosts = corridor.hub.connect("ghost-host")
    keys = TeamKeys(corridor.team)
    tokens = [ghosts.declare_token(keys.alive(f"ghost{i}")) for i in range(300)]
    with TransportSource(corridor.observer(), corridor.team, corridor.key, state):
        statuses = corridor.step(1000.0)
        assert wait_for(state, lambda: all(state.status(n) is not None for n in statuses))
        assert wait_for(state, lambda: {r["id"] for r in state.snapshot()["robots"]}
                        == set(statuses))
        rows = {r["id"]: r for r in state.snapshot()["robots"]}
        assert {r["liveness"] for r in rows.values()} == {"alive"}
        assert not any(n.startswith("ghost") for n in state.robots())
    for t in tokens:
        t.close()
