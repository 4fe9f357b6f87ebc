"""Pose streams of the map sources (:mod:`mrgs.node.sources`) on real recordings."""

from __future__ import annotations

import itertools
import threading
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mrgs.datasets import bundled_dir
from mrgs.geometry import Pose2
from mrgs.io.bag import read_maps
from mrgs.node.sources import (
    POSE_RATE,
    SourceMap,
    SourcePose,
    load_source,
    merge_poses,
    parse_source,
    replay,
)


def _bag(i: int = 1) -> Path:
    return bundled_dir() / "bags" / f"isr_small__isr_small_gmapping__{i}.bag"


def test_bag_source_interleaves_tf_poses_with_maps() -> None:
    items = list(load_source(parse_source(str(_bag()))))
    maps = [i for i in items if isinstance(i, SourceMap)]
    poses = [i for i in items if isinstance(i, SourcePose)]
    assert len(maps) == len(read_maps(_bag()))
    stamps = [i.stamp for i in items]
    assert stamps == sorted(stamps)
    span = poses[-1].stamp - poses[0].stamp
    rate = len(poses) / span
    assert 5.0 < rate <= POSE_RATE  # the robot's own tf rate (~10 Hz in these bags)
    # the stream agrees with the pose each map carries (same tf chain, same stamp region)
    for m in maps[1:]:
        assert m.pose is not None
        near = min(poses, key=lambda p: abs(p.stamp - m.stamp))
        assert abs(near.stamp - m.stamp) < 0.2
        assert near.pose.distance(m.pose)[0] < 0.15


def test_carmen_source_yields_every_scan_pose() -> None:
    log = bundled_dir() / "intel.clf.bz2"
    if not log.exists():
        pytest.skip(f"bundled CARMEN log {log} is missing")
    items = []
    for item in load_source(parse_source(f"log:{log}", every=10)):
        items.append(item)
        if sum(isinstance(i, SourceMap) for i in items) == 3:
            break
    kinds = [type(i).__name__ for i in items]
    assert kinds.count("SourcePose") == 27  # 9 scans between maps of 10 scans each
    # in scan order: the log's own stamps (not always increasing in this log) are kept
    assert all(abs(b.stamp - a.stamp) < 5.0 for a, b in itertools.pairwise(items))


def test_merge_puts_poses_before_a_map_of_the_same_stamp() -> None:
    grid = read_maps(_bag())[0].grid
    maps = [SourceMap(1.0, grid, None), SourceMap(3.0, grid, None)]
    out = list(merge_poses(maps, [0.5, 1.0, 2.0, 4.0], np.zeros((4, 3))))
    assert [(type(i).__name__[6], i.stamp) for i in out] == [
        ("P", 0.5), ("P", 1.0), ("M", 1.0), ("P", 2.0), ("M", 3.0), ("P", 4.0)]


def test_replay_paces_poses_and_maps_alike() -> None:
    items = [SourcePose(float(t), Pose2()) for t in range(5)]
    now = [0.0]

    def clock() -> float:
        return now[0]

    class Stop(threading.Event):
        def wait(self, timeout: float | None = None) -> bool:
            now[0] += timeout or 0.0
            return False

    seen = []
    for item in replay(items, 2.0, Stop(), clock):
        seen.append((item.stamp, now[0]))
    assert seen == [(0.0, 0.0), (1.0, 0.5), (2.0, 1.0), (3.0, 1.5), (4.0, 2.0)]


class _FakeClock:
    """A clock that a replay's waits advance (no real sleeping)."""

    def __init__(self) -> None:
        self.now = 0.0
        clock = self

        class Stop(threading.Event):
            def wait(self, timeout: float | None = None) -> bool:
                clock.now += timeout or 0.0
                return False

        self.stop = Stop()

    def __call__(self) -> float:
        return self.now


def _schedule(stamps: list[float], speed: float, max_gap: float | None) -> list[float]:
    clock = _FakeClock()
    items = [SourcePose(t, Pose2()) for t in stamps]
    return [clock.now for _ in replay(items, speed, clock.stop, clock, max_gap=max_gap)]


def test_replay_cuts_an_empty_stretch_to_skip_empty(caplog: pytest.LogCaptureFixture) -> None:
    # CSAIL's corrected log: every stamp equal, then one jump of 10,000 s.
    stamps = [0.0, 0.0, 1.0, 10_001.0, 10_002.0, 4_294_970_000.0]
    with caplog.at_level("WARNING", logger="mrgs.node.sources"):
        got = _schedule(stamps, 2.0, 60.0)
    assert got == pytest.approx([0.0, 0.0, 0.5, 30.5, 31.0, 61.0])
    assert [r.getMessage() for r in caplog.records] == [
        "the source's time jumps 10000 s at stamp 10001.000: replayed as 60 s (--skip-empty)"]
    assert _schedule(stamps[:5], 2.0, None)[-1] == pytest.approx(5001.0)   # as recorded
    caplog.clear()
    with caplog.at_level("WARNING", logger="mrgs.node.sources"):
        assert _schedule(stamps, 0.0, 60.0) == [0.0] * len(stamps)   # no pacing, no cut
    assert not caplog.records


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(-1e3, 1e4, allow_nan=False), min_size=1, max_size=30),
       st.floats(0.1, 10.0), st.floats(0.5, 100.0))
def test_replay_schedule_is_monotone_and_each_step_bounded(stamps: list[float], speed: float,
                                                            gap: float) -> None:
    got = _schedule(stamps, speed, gap)
    assert len(got) == len(stamps) and got[0] == 0.0
    steps = [b - a for a, b in itertools.pairwise(got)]
    assert all(-1e-9 <= s <= gap / speed + 1e-6 for s in steps)
    # without a cut, the schedule is the recording's (its running maximum) time
    if all(b - a <= gap for a, b in itertools.pairwise(stamps)):
        peak = list(itertools.accumulate(stamps, max))
        assert got == pytest.approx([(p - stamps[0]) / speed for p in peak], abs=1e-6)
