"""Tests for :mod:`mrgs.io.bag` on written ROS 2 bags and on the real ROS 1 bags."""

from __future__ import annotations

import inspect
import itertools
import math
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from mrgs.errors import BagError, ConfigError
from mrgs.geometry import Pose2
from mrgs.grid import OccupancyGrid
from mrgs.io.bag import (
    StampedMap,
    bag_topics,
    count_messages,
    iter_maps,
    last_map,
    read_maps,
    read_tf,
    write_rosbag2,
)
from mrgs.io.mapfile import load_map
from mrgs.io.rosmsg import StampedTransform

BAGS = "mrgs_multirobot/mapped_bags"


def free_at_pose(maps: list[StampedMap], radius: int = 0) -> list[bool]:
    """Whether a free cell lies within ``radius`` cells of each known robot pose."""
    out = []
    for m in maps:
        if m.pose is None:
            continue
        r, c = m.grid.world_to_cell([[m.pose.x, m.pose.y]])[0]
        window = m.grid.data[max(0, r - radius):max(0, r + radius + 1),
                             max(0, c - radius):max(0, c + radius + 1)]
        out.append(bool((window == 0).any()))
    return out


def make_maps(n: int = 3) -> list[StampedMap]:
    rng = np.random.default_rng(7)
    out = []
    for i in range(n):
        data = rng.choice(np.array([-1, 0, 100], np.int8), size=(5 + i, 7))
        grid = OccupancyGrid(data, 0.05, Pose2(-1.0 - i, 2.0, 0.1 * i), "map", 100.0 + i)
        out.append(StampedMap(100.0 + i, grid, Pose2(0.5 * i, -0.25, 3.0 - i), i))
    return out


def assert_same(got: list[StampedMap], want: list[StampedMap]) -> None:
    assert len(got) == len(want)
    for a, b in zip(got, want, strict=True):
        assert a.grid.equals(b.grid)
        assert a.grid.frame_id == b.grid.frame_id
        assert abs(a.stamp - b.stamp) < 1e-6
        assert (a.pose is None) == (b.pose is None)
        if a.pose is not None and b.pose is not None:
            assert a.pose.distance(b.pose) < (1e-12, 1e-12)
        assert a.seq == b.seq


@pytest.mark.parametrize("storage", ["sqlite3", "mcap"])
def test_write_then_read_identical(tmp_path: Path, storage: str) -> None:
    maps = make_maps()
    bag = write_rosbag2(tmp_path / "bag", maps, storage=storage)
    assert_same(read_maps(bag), maps)
    suffix = ".db3" if storage == "sqlite3" else ".mcap"
    files = list(bag.glob(f"*{suffix}"))
    assert len(files) == 1
    assert_same(read_maps(files[0]), maps)
    assert bag_topics(bag)["/map"].messages == 3
    assert count_messages(bag, "/map") == 3
    assert count_messages(bag, "/nothing") == 0
    last = last_map(bag)
    assert last.grid.equals(maps[-1].grid) and last.seq == 2
    assert_same([last], maps[-1:])


cells = hnp.arrays(np.int8, hnp.array_shapes(min_dims=2, max_dims=2, max_side=6),
                   elements=st.integers(-1, 100))


@settings(max_examples=10)
@given(st.lists(st.tuples(cells, st.floats(0, 2e9, allow_nan=False),
                          st.none() | st.builds(Pose2, st.floats(-50, 50), st.floats(-50, 50),
                                                st.floats(-3.14, 3.14))),
                min_size=1, max_size=3))
def test_round_trip_property(tmp_path_factory: pytest.TempPathFactory,
                             items: list[tuple[np.ndarray, float, Pose2 | None]]) -> None:
    items = sorted(items, key=lambda t: t[1])
    maps = [StampedMap(s, OccupancyGrid(d, 0.1, Pose2(1.0, 2.0, 0.5), "map", s), p, i)
            for i, (d, s, p) in enumerate(items)]
    stamps = [m.stamp for m in maps]
    if len(set(stamps)) != len(stamps) or 0.0 in stamps:
        return
    bag = write_rosbag2(tmp_path_factory.mktemp("b") / "bag", maps, storage="mcap")
    got = read_maps(bag)
    for a, b in zip(got, maps, strict=True):
        assert a.grid.equals(b.grid)
        if b.pose is not None:
            assert a.pose is not None and a.pose.distance(b.pose) < (1e-9, 1e-12)
    assert len(got) == len(maps)


def test_tf_chain_from_written_bag(tmp_path: Path) -> None:
    map_odom = Pose2(1.0, 2.0, math.pi / 2)
    odom_base = [Pose2(t, 0.0, 0.0) for t in range(5)]
    tf = [StampedTransform("map", "odom", 99.0, map_odom),
          StampedTransform("map", "odom", 106.0, map_odom)]
    tf += [StampedTransform("odom", "base_link", 99.0 + 2 * t, p) for t, p in enumerate(odom_base)]
    grid = OccupancyGrid(np.zeros((2, 2), np.int8), 0.1, stamp=102.0)
    bag = write_rosbag2(tmp_path / "bag", [grid], tf=tf)
    (sm,) = read_maps(bag)
    # odom->base_link at 102.0 is halfway between samples 1 and 2 -> x = 1.5
    expected = map_odom @ Pose2(1.5, 0.0, 0.0)
    assert sm.pose is not None
    assert sm.pose.distance(expected) < (1e-9, 1e-9)
    buffer = read_tf(bag)
    assert buffer.frames == {"map", "odom", "base_link"}
    assert read_maps(bag, with_pose=False)[0].pose is None


def test_iter_maps_is_lazy(tmp_path: Path) -> None:
    bag = write_rosbag2(tmp_path / "bag", make_maps(), storage="mcap")
    gen = iter_maps(bag)
    assert inspect.isgenerator(gen)
    first = next(gen)
    assert first.seq == 0
    gen.close()


def test_errors(tmp_path: Path) -> None:
    bag = write_rosbag2(tmp_path / "bag", make_maps(1))
    with pytest.raises(BagError, match=r"no topic '/grid'; its topics are: /map \(nav_msgs"
                       ) as info:
        read_maps(bag, topic="/grid")
    assert str(bag) in str(info.value) and "/tf (tf2_msgs/msg/TFMessage)" in str(info.value)
    with pytest.raises(BagError, match="carries tf2_msgs/msg/TFMessage"):
        read_maps(bag, topic="/tf")
    with pytest.raises(BagError, match="already exists"):
        write_rosbag2(bag, make_maps(1))
    with pytest.raises(ConfigError, match="storage"):
        write_rosbag2(tmp_path / "other", make_maps(1), storage="zip")
    with pytest.raises(BagError, match="does not exist"):
        read_maps(tmp_path / "missing.bag")
    junk = tmp_path / "junk.bag"
    junk.write_bytes(b"#ROSBAG V2.0\n" + bytes(20))
    with pytest.raises(BagError, match="cannot open"):
        read_maps(junk)
    (tmp_path / "notes.txt").write_text("hello")
    with pytest.raises(BagError, match="cannot open"):
        bag_topics(tmp_path / "notes.txt")


def test_real_karto_bag_matches_final_map(data_file: Callable[[str], Path]) -> None:
    bag = data_file(f"{BAGS}/arena__arena_karto__1.bag")
    final = load_map(data_file("mrgs_multirobot/final_maps_pgm/arena__arena_karto__1.yaml"))
    maps = read_maps(bag)
    assert len(maps) == 6
    assert [m.seq for m in maps] == list(range(6))
    assert all(m.pose is not None for m in maps)
    # the YAML holds the origin to 6 decimals
    assert maps[-1].grid.equals(final, tol=1e-6)
    assert maps[-1].grid.resolution == 0.05
    assert maps[-1].grid.frame_id == "map"
    tf = read_tf(bag)
    assert tf.frames == {"map", "odom", "base_link", "laser"}
    # the pose is the composition map->odom->base_link at the map's stamp
    s = maps[-1].stamp
    chained = tf.lookup("map", "odom", s) @ tf.lookup("odom", "base_link", s)  # type: ignore[operator]
    assert maps[-1].pose is not None and maps[-1].pose.distance(chained) < (1e-9, 1e-9)
    # a correctly composed pose puts the robot on free cells of its map (the first map
    # is published before the robot's cell has been seen)
    assert free_at_pose(maps)[1:] == [True] * 5


def test_real_last_map(data_file: Callable[[str], Path]) -> None:
    bag = data_file(f"{BAGS}/arena__arena_karto__2.bag")
    last = last_map(bag)
    assert last.grid.shape == (90, 99)
    assert last.seq == 5
    assert last.pose is not None
    assert last.grid.equals(read_maps(bag)[-1].grid)


def test_real_zero_header_stamp_falls_back_to_receive_time(
        data_file: Callable[[str], Path]) -> None:
    # hector_mapping publishes its first map with a zero header stamp
    bag = data_file(f"{BAGS}/arena__arena_hector__1.bag")
    first = next(iter_maps(bag, with_pose=False))
    assert first.seq == 0
    assert first.stamp == pytest.approx(1403706650.877861121, abs=1e-6)
    assert first.grid.stamp == first.stamp
    assert first.grid.shape == (2048, 2048)


@pytest.mark.slow
def test_every_real_bag(data_file: Callable[[str], Path]) -> None:
    bags = sorted(data_file(BAGS).glob("*.bag")) + sorted(
        data_file("seed_grids/mrgs_bags_intel").glob("*.bag"))
    assert len(bags) == 24
    for bag in bags:
        n = count_messages(bag, "/map")
        maps = list(iter_maps(bag))
        assert len(maps) == n > 0, bag.name
        assert all(m.stamp > 1e8 for m in maps), bag.name
        assert {m.grid.resolution for m in maps} <= {0.05, 0.01}, bag.name
        known = sum(m.pose is not None for m in maps)
        assert known >= n - 3, bag.name
        # robots stand on (or within 3 cells of, at the edge of the blind spot around
        # the laser) free space, except in the first maps of a run
        free = free_at_pose(maps, radius=3)[1:]
        assert all(free[len(free) // 2:]) and sum(free) >= 0.8 * len(free), (bag.name, free)


def _count_reads(monkeypatch: pytest.MonkeyPatch) -> list[int]:
    """Count map messages read from a bag (raw bytes taken off the reader)."""
    import rosbags.highlevel

    calls = [0]
    real = rosbags.highlevel.AnyReader.messages

    def counted(self: object, *args: object, **kw: object):  # type: ignore[no-untyped-def]
        for conn, t, raw in real(self, *args, **kw):  # type: ignore[arg-type]
            if conn.topic == "/map":
                calls[0] += 1
            yield conn, t, raw

    monkeypatch.setattr(rosbags.highlevel.AnyReader, "messages", counted)
    return calls


def test_a_bag_source_reads_one_map_at_a_time_and_loops(monkeypatch: pytest.MonkeyPatch
                                                         ) -> None:
    """A robot's bag source holds no more than the map it hands out (memory flat on a
    long bag), and can be iterated again (a looped soak source)."""
    from mrgs.datasets import bundled_dir
    from mrgs.node.sources import SourceMap, load_source, looped, parse_source

    path = bundled_dir() / "bags" / "isr_small__isr_small_gmapping__1.bag"
    reads = _count_reads(monkeypatch)
    source = load_source(parse_source(str(path)))
    it = (m for m in source if isinstance(m, SourceMap))  # the tf poses come in between
    first = next(it)
    assert reads[0] == 1 and first.pose is not None
    next(it)
    assert reads[0] == 2
    n = 2 + sum(1 for _ in it)
    again = [m for m in looped(source, times=2) if isinstance(m, SourceMap)]
    assert len(again) == 2 * n
    stamps = [m.stamp for m in again]
    assert all(b > a for a, b in itertools.pairwise(stamps))
    assert np.array_equal(again[n].grid.data, again[0].grid.data)
