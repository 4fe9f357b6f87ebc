from __future__ import annotations

import json
import threading
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from mrgs.bench.scale import GatedRun, _sizes, agreed_components, tally, work
from mrgs.bench.scale_report import growth
from mrgs.cli.main import main
from mrgs.errors import ConfigError
from mrgs.geometry import Pose2
from mrgs.grid import OccupancyGrid
from mrgs.node.sources import SourceMap, SourcePose
from mrgs.status import CompleteStatus, RobotStatus


def _grid() -> OccupancyGrid:
    return OccupancyGrid(np.zeros((4, 4), dtype=np.int8), 0.1)


def test_gated_run_holds_everything_after_the_first_map_until_the_gate_opens() -> None:
    items = [SourcePose(0.0, Pose2()), SourceMap(1.0, _grid(), Pose2()),
             SourcePose(1.5, Pose2(1, 0, 0)), SourceMap(2.0, _grid(), None)]
    gate, abort = threading.Event(), threading.Event()
    got: list[object] = []
    src = GatedRun(items, gate, abort, span=1.0, replay_s=0.0)
    t = threading.Thread(target=lambda: got.extend(src))
    t.start()
    t.join(0.5)
    assert t.is_alive() and got == items[:2]
    gate.set()
    t.join(5)
    assert not t.is_alive() and len(got) == 4
    assert got[3] is items[3]
    assert isinstance(got[2], SourcePose) and got[2].pose == Pose2(1, 0, 0)


def test_gated_run_stops_on_abort() -> None:
    items = [SourceMap(1.0, _grid(), None), SourceMap(2.0, _grid(), None)]
    gate, abort = threading.Event(), threading.Event()
    abort.set()
    assert list(GatedRun(items, gate, abort, 1.0, 1.0)) == items[:1]


def _placing(placed: dict[str, list[str]], robots: set[str]) -> dict[str, RobotStatus]:
    return {r: RobotStatus(robot=r, complete=CompleteStatus(
        reference=r, placed=sorted(p), unplaced=sorted(robots - set(p))))
        for r, p in placed.items()}


def test_start_up_is_over_when_the_team_agrees_on_its_components() -> None:
    robots = {"a", "b", "c", "d"}
    apart = {"a": ["a", "b", "c"], "b": ["a", "b", "c"], "c": ["a", "b", "c"], "d": ["d"]}
    assert agreed_components(_placing(apart, robots), robots), "d aligns with nobody"
    lagging = {**apart, "c": ["c"]}   # a and b place c, c has not caught up
    assert not agreed_components(_placing(lagging, robots), robots)
    alone = {r: [r] for r in robots}
    assert agreed_components(_placing(alone, robots), robots)
    missing = _placing(apart, robots)
    missing["a"].complete.unplaced = []   # a's map was built before d's map came
    assert not agreed_components(missing, robots)
    missing["a"].complete = None
    assert not agreed_components(missing, robots)


def test_tally_sums_robot_counters() -> None:
    sts = {"a": RobotStatus(robot="a", map_version=3, bytes_sent=10, bytes_received=5,
                            fusions_total=2, trackings_total=7),
           "b": RobotStatus(robot="b", map_version=None, bytes_sent=1, fusions_total=1)}
    t = tally(sts)
    assert (t.updates, t.bytes_sent, t.bytes_received, t.alignments, t.trackings) == (
        3, 11, 5, 3, 7)


def test_work_prefers_the_shared_alignment_counters() -> None:
    st = RobotStatus(fusions_total=5, trackings_total=2)
    assert work(st) == (5, 2)
    st.alignments = {"global": 1, "tracked": 9, "received": 4}   # type: ignore[attr-defined]
    assert work(st) == (1, 9)


def test_fusers_need_every_robot_to_search_itself(tmp_path: Path) -> None:
    from mrgs.bench.scale import ScaleConfig, _nodes
    from mrgs.io.carmen import Scans

    scans = Scans(np.arange(4.0), np.zeros((4, 3)), np.zeros((4, 3)), np.ones((4, 2)),
                  np.zeros((4, 2)), np.full(4, 80.0))
    cfg = ScaleConfig(tmp_path / "log", fusers=1, share_deadline=8.0)
    with pytest.raises(ConfigError, match="--share-deadline 0"):
        _nodes(scans, 2, cfg, tmp_path, threading.Event(), threading.Event())


def test_sizes_and_growth() -> None:
    assert _sizes("8,16") == [8, 16]
    for bad in ("", "1", "8,x"):
        with pytest.raises(ConfigError):
            _sizes(bad)
    rows = {8: {"k": 2.0}, 16: {"k": 5.0}, 32: {"k": None}}
    assert growth(rows, "k") == {"16": 2.5, "32": None}


@pytest.mark.slow
def test_three_robots_converge_and_counters_agree(
        data_file: Callable[[str], Path], tmp_path: Path) -> None:
    log = data_file("intel/intel-corrected.log")
    out = tmp_path / "scale.json"
    rc = main(["bench", "scale", "--robots", "3", "--log", str(log), "--replay-s", "3",
               "--timeout", "240", "--out", str(tmp_path / "robots"), "--json", str(out),
               "--plot", str(tmp_path / "scale.png")])
    assert rc == 0
    doc = json.loads(out.read_text())
    r = doc["robots"]["3"]
    assert r["converged"] is True
    for key in ("wall_s", "bytes_per_update", "global_alignments_per_update",
                "trackings_per_update"):
        assert isinstance(r[key], float) and r[key] >= 0.0
    assert r["updates"] >= 3 * r["maps"]   # every robot published every map
    assert r["global_alignments_per_update"] * 3 * r["updates"] == pytest.approx(
        r["global_alignments"])
    assert r["trackings_per_update"] * 3 * r["updates"] == pytest.approx(r["trackings"])
    assert r["team_global_alignments_per_update"] == pytest.approx(
        3 * r["global_alignments_per_update"])
    assert r["global_alignments"] >= 1   # someone searched; a robot placed two others
    steady = r["steady"]
    assert 0 < steady["updates"] < r["updates"]
    assert steady["team_global_alignments_per_update"] * steady["updates"] <= (
        r["global_alignments"] + 1e-9)
    assert r["bytes_per_update"] > 0 and r["bytes_received_per_update"] > 0
    assert r["startup_s"] <= r["replay_end_s"] <= r["wall_s"]
    assert (tmp_path / "scale.png").stat().st_size > 0


@pytest.mark.slow
def test_a_team_cut_off_by_its_timeout_leaves_no_fusion_running(
        data_file: Callable[[str], Path], tmp_path: Path,
        monkeypatch: pytest.MonkeyPatch) -> None:
    """A robot leaves a fusion in progress to finish on its own (a daemon thread); the
    bench must wait for it, or the interpreter exits under native code and aborts
    (seen: rc 134 after a 64-robot run timed out). Every search here outlasts the run."""
    import time

    import mrgs.fusion

    real = mrgs.fusion.align

    def slow(*args: object, **kwargs: object) -> object:
        time.sleep(3.0)
        return real(*args, **kwargs)

    monkeypatch.setattr(mrgs.fusion, "align", slow)
    log = data_file("intel/intel-corrected.log")
    rc = main(["bench", "scale", "--robots", "3", "--log", str(log), "--timeout", "4",
               "--out", str(tmp_path / "robots"), "--json", str(tmp_path / "s.json")])
    assert rc in (0, 1)
    alive = [t.name for t in threading.enumerate() if t.name == "mrgs-fusion" and t.is_alive()]
    assert alive == []
