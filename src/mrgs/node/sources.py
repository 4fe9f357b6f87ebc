"""Where a robot's local maps come from: a bag, a CARMEN log, or a live ROS 2 topic.

A source is an iterable of :class:`SourceMap` — a local map as a SLAM node would publish
it, with the robot's pose (map -> base_link) when known — interleaved in stamp order with
:class:`SourcePose` items, the robot's pose at the rate its source has it (tf in a bag,
every scan of a CARMEN log, ``/tf`` of a live ROS 2 robot). :func:`replay` paces any
source in (scaled) real time by the items' stamps.

Source specs (``mrgs robot --source SPEC``):

* ``PATH.bag`` / ``PATH.db3`` / ``PATH.mcap`` / a rosbag2 folder, or ``bag:PATH``:
  every ``/map`` (``--topic``) message of the bag, pose from ``/tf`` (with the map, and
  as a stream at the robot's tf rate, at most :data:`POSE_RATE` per second);
* ``log:PATH`` or a CARMEN file (``.log``, ``.clf``, ``.gz``, ``.bz2``): scans through
  the known-pose mapper, a map every ``every`` scans, and every scan's pose; with
  ``run=(i, n)`` only robot run ``i`` of ``n`` disjoint runs of the log, in that run's
  own frame;
* ``ros2:/topic``: a live ROS 2 topic over Zenoh (:mod:`mrgs.ros2`);
* ``loop:SPEC`` / ``loop<N>:SPEC``: a bag or log source replayed over and over
  (forever, or N passes), its stamps kept increasing (a soak test's source).
"""

from __future__ import annotations

import itertools
import logging
import threading
import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, NamedTuple

from mrgs.errors import BagError, ConfigError
from mrgs.geometry import Pose2
from mrgs.grid import OccupancyGrid

if TYPE_CHECKING:
    from mrgs.io.carmen import Scans

__all__ = ["POSE_RATE", "BagSource", "ScansSource", "SourceItem", "SourceMap", "SourcePose",
           "SourceSpec", "load_source", "looped", "merge_poses", "parse_source", "replay",
           "scan_maps"]

log = logging.getLogger(__name__)

_BAG_SUFFIXES = {".bag", ".db3", ".mcap"}
_LOG_SUFFIXES = {".log", ".clf", ".gz", ".bz2", ".carmen"}
#: Most poses per second a recorded source yields (the node sends far fewer).
POSE_RATE = 20.0


class SourceMap(NamedTuple):
    """One local map from a SLAM source."""

    stamp: float
    grid: OccupancyGrid
    pose: Pose2 | None


class SourcePose(NamedTuple):
    """The robot's pose (map -> base_link) at ``stamp``, between maps."""

    stamp: float
    pose: Pose2


SourceItem = SourceMap | SourcePose


@dataclass(frozen=True)
class SourceSpec:
    """A parsed ``--source``."""

    kind: str  # "bag", "log", "ros2"
    target: str
    topic: str = "/map"
    every: int = 25
    run: tuple[int, int] | None = None
    resolution: float = 0.05
    loop: int = 0  # passes of a looped source (-1: forever; 0: not looped)


def parse_source(spec: str, topic: str = "/map", every: int = 25,
                 run: tuple[int, int] | None = None, resolution: float = 0.05) -> SourceSpec:
    """Parse a source spec (see the module docstring).

    Raises:
        ConfigError: Unknown kind, missing file, or a bad run index.
    """
    kind, sep, rest = spec.partition(":")
    if sep and kind.startswith("loop") and (kind[4:] == "" or kind[4:].isdigit()):
        inner = parse_source(rest, topic, every, run, resolution)
        if inner.kind == "ros2":
            raise ConfigError(f"cannot loop a live source: {spec!r}")
        passes = int(kind[4:]) if kind[4:] else -1
        if passes == 0:
            raise ConfigError(f"a looped source needs at least one pass: {spec!r}")
        return replace(inner, loop=passes)
    if sep and kind in {"bag", "log", "ros2"}:
        target = rest
    else:
        target = spec
        path = Path(spec)
        if path.suffix in _BAG_SUFFIXES or (path.is_dir() and (path / "metadata.yaml").exists()):
            kind = "bag"
        elif path.suffix in _LOG_SUFFIXES:
            kind = "log"
        else:
            raise ConfigError(
                f"cannot tell what kind of source {spec!r} is: use bag:PATH, log:PATH or "
                "ros2:/topic (bags end in .bag/.db3/.mcap, CARMEN logs in .log/.clf/.gz/.bz2)"
            )
    if kind in {"bag", "log"} and not Path(target).exists():
        raise ConfigError(f"source file not found: {target}")
    if run is not None and not (0 <= run[0] < run[1]):
        raise ConfigError(f"run index must be 0 <= i < n, got {run[0]}/{run[1]}")
    if every < 1:
        raise ConfigError(f"--every must be >= 1, got {every}")
    return SourceSpec(kind, target, topic, every, run, resolution)


def load_source(spec: SourceSpec, frame_id: str = "map", robot_frame: str = "base_link"
                ) -> Iterable[SourceItem]:
    """The maps of a bag or log source, and the robot's poses between them, in order.

    Raises:
        ConfigError: A ``ros2`` spec (open it with :mod:`mrgs.ros2`).
    """
    if spec.loop:
        return _Looped(replace(spec, loop=0), frame_id, None if spec.loop < 0 else spec.loop)
    if spec.kind == "bag":
        return BagSource(spec.target, spec.topic, robot_frame)
    if spec.kind == "log":
        return _LogSource(spec, frame_id)
    raise ConfigError(f"{spec.kind} sources are live; open them with mrgs.ros2")


def merge_poses(maps: Iterable[SourceMap], stamps: Iterable[float],
                poses: Iterable[Iterable[float]]) -> Iterator[SourceItem]:
    """``maps`` with a :class:`SourcePose` per ``(stamp, (x, y, theta))``, by stamp.

    Both inputs are in stamp order; a pose at a map's stamp comes before the map.
    """
    pending = iter(zip(stamps, poses, strict=True))
    nxt = next(pending, None)
    for m in maps:
        while nxt is not None and nxt[0] <= m.stamp:
            yield SourcePose(float(nxt[0]), Pose2(*(float(v) for v in nxt[1])))
            nxt = next(pending, None)
        yield m
    while nxt is not None:
        yield SourcePose(float(nxt[0]), Pose2(*(float(v) for v in nxt[1])))
        nxt = next(pending, None)


class BagSource:
    """The maps of a bag, decoded one at a time as they are taken (memory stays flat
    however long the bag); every iteration reads the bag again, so it can be looped.

    Raises:
        BagError: The bag cannot be opened or lacks ``topic`` (checked here, from the bag's
            index, so a bad ``--source`` fails before the robot starts), or, when iterated,
            a message cannot be read.
    """

    def __init__(self, path: str | Path, topic: str = "/map",
                 robot_frame: str | None = "base_link") -> None:
        from mrgs.io.bag import bag_topics

        self.path = Path(path)
        self.topic = topic
        self.robot_frame = robot_frame
        topics = bag_topics(self.path)
        if topic not in topics:
            have = ", ".join(sorted(topics)) or "none"
            raise BagError(f"{self.path}: bag has no topic {topic!r}; its topics are: {have}")

    def __iter__(self) -> Iterator[SourceItem]:
        from mrgs.io.bag import iter_maps, read_tf

        maps = (SourceMap(m.stamp, m.grid, m.pose) for m in iter_maps(self.path, self.topic))
        first = next(maps, None)
        if first is None:
            return
        if self.robot_frame is None:
            yield first
            yield from maps
            return
        stamps, poses = read_tf(self.path).track(first.grid.frame_id or "map",
                                                 self.robot_frame, POSE_RATE)
        yield from merge_poses(itertools.chain([first], maps), stamps, poses)


def looped(source: Iterable[SourceItem], times: int | None = None) -> Iterator[SourceItem]:
    """``source`` over and over (``None``: forever), stamps made to keep increasing.

    Each pass is shifted to start one median map interval after the previous pass
    ended, so a paced replay (:func:`replay`) keeps its rhythm (a soak's source).
    """
    offset = 0.0
    n = 0
    while times is None or n < times:
        first = last = last_map = None
        gaps: list[float] = []
        for item in source:
            if first is None:
                first = item.stamp
            if isinstance(item, SourceMap):
                if last_map is not None:
                    gaps.append(item.stamp - last_map)
                last_map = item.stamp
            last = item.stamp
            yield item._replace(stamp=item.stamp + offset)
        if first is None or last is None:
            return
        gap = sorted(gaps)[len(gaps) // 2] if gaps else 1.0
        offset += last - first + max(gap, 1e-3)
        n += 1


class _LogSource:
    """A CARMEN log's maps, mapped again at every iteration."""

    def __init__(self, spec: SourceSpec, frame_id: str) -> None:
        self.spec, self.frame_id = spec, frame_id

    def __iter__(self) -> Iterator[SourceItem]:
        return _log_maps(self.spec, self.frame_id)


class _Looped:
    def __init__(self, spec: SourceSpec, frame_id: str, passes: int | None) -> None:
        self.inner = load_source(spec, frame_id)
        self.passes = passes

    def __iter__(self) -> Iterator[SourceItem]:
        return looped(self.inner, self.passes)


def _log_maps(spec: SourceSpec, frame_id: str) -> Iterator[SourceItem]:
    from mrgs.io.carmen import read_scans

    scans = read_scans(spec.target)
    if spec.run is not None:
        from mrgs.mapping.runs import split_runs

        scans = split_runs(scans, spec.run[1])[spec.run[0]].scans
    yield from scan_maps(scans, spec.every, spec.resolution, frame_id)


class ScansSource:
    """A source over scans already read (one robot's run of a log), mapped again at every
    iteration: many robots cut from one log read it once (``mrgs bench scale``)."""

    def __init__(self, scans: Scans, every: int = 25, resolution: float = 0.05,
                 frame_id: str = "map") -> None:
        if every < 1:
            raise ConfigError(f"--every must be >= 1, got {every}")
        self.scans, self.every, self.resolution, self.frame_id = (
            scans, every, resolution, frame_id)

    def __iter__(self) -> Iterator[SourceItem]:
        return scan_maps(self.scans, self.every, self.resolution, self.frame_id)


def scan_maps(scans: Scans, every: int, resolution: float, frame_id: str
              ) -> Iterator[SourceItem]:
    """Scans through the known-pose mapper: a map every ``every`` scans, every scan's pose."""
    from mrgs.mapping import map_stream

    done = 0
    for update in map_stream(scans, every, resolution=resolution, frame_id=frame_id):
        for i in range(done, update.n_scans - 1):  # the scans' poses before this map
            yield SourcePose(float(scans.stamps[i]), scans.pose(i))
        done = update.n_scans
        yield SourceMap(update.stamp, update.grid, update.pose)


def replay(items: Iterable[SourceItem], speed: float, stop: threading.Event,
           clock: Callable[[], float] = time.monotonic, max_gap: float | None = None
           ) -> Iterator[SourceItem]:
    """Yield items at the wall-clock times their stamps call for, ``speed`` times faster.

    ``speed <= 0`` yields as fast as the consumer takes them. Stops early when ``stop``
    is set. The schedule advances by each step between consecutive stamps: a step back
    in time counts as none, and a step longer than ``max_gap`` seconds (a recording
    paused, or a clock that jumps: CSAIL's corrected log by 10,000 s, Infinite
    Corridor's by a 32-bit wrap) counts as ``max_gap``, as ``rosbag play --skip-empty``
    does. The first such cut is logged (only when pacing: at ``speed <= 0`` the stamps
    do not matter, and ``mrgs bench scale`` restamps its steady state with wall time).
    """
    elapsed = 0.0
    last: float | None = None
    wall0 = clock()
    warned = False
    for item in items:
        if stop.is_set():
            return
        step = 0.0 if last is None else max(0.0, item.stamp - last)
        if max_gap is not None and step > max_gap and speed > 0:
            if not warned:
                log.warning("the source's time jumps %.0f s at stamp %.3f: replayed as "
                            "%.0f s (--skip-empty)", step, item.stamp, max_gap)
                warned = True
            step = max_gap
        elapsed += step
        last = item.stamp if last is None else max(last, item.stamp)
        if speed > 0:
            delay = wall0 + elapsed / speed - clock()
            if delay > 0 and stop.wait(delay):
                return
        yield item
