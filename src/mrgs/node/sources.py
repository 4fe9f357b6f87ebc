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
* ``ros2:/topic``: a live ROS 2 topic over Zenoh (:mod:`mrgs.ros2`).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

from mrgs.errors import ConfigError
from mrgs.geometry import Pose2
from mrgs.grid import OccupancyGrid

__all__ = ["POSE_RATE", "SourceItem", "SourceMap", "SourcePose", "SourceSpec", "load_source",
           "merge_poses", "parse_source", "replay"]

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


def parse_source(spec: str, topic: str = "/map", every: int = 25,
                 run: tuple[int, int] | None = None, resolution: float = 0.05) -> SourceSpec:
    """Parse a source spec (see the module docstring).

    Raises:
        ConfigError: Unknown kind, missing file, or a bad run index.
    """
    kind, sep, rest = spec.partition(":")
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
    if spec.kind == "bag":
        from mrgs.io.bag import read_maps, read_tf

        maps = [SourceMap(m.stamp, m.grid, m.pose) for m in read_maps(spec.target, spec.topic)]
        if not maps:
            return maps
        stamps, poses = read_tf(spec.target).track(maps[0].grid.frame_id or "map",
                                                   robot_frame, POSE_RATE)
        return list(merge_poses(maps, stamps, poses))
    if spec.kind == "log":
        return _log_maps(spec, frame_id)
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


def _log_maps(spec: SourceSpec, frame_id: str) -> Iterator[SourceItem]:
    from mrgs.io.carmen import read_scans
    from mrgs.mapping import map_stream

    scans = read_scans(spec.target)
    if spec.run is not None:
        from mrgs.mapping.runs import split_runs

        scans = split_runs(scans, spec.run[1])[spec.run[0]].scans
    done = 0
    for update in map_stream(scans, spec.every, resolution=spec.resolution, frame_id=frame_id):
        for i in range(done, update.n_scans - 1):  # the scans' poses before this map
            yield SourcePose(float(scans.stamps[i]), scans.pose(i))
        done = update.n_scans
        yield SourceMap(update.stamp, update.grid, update.pose)


def replay(items: Iterable[SourceItem], speed: float, stop: threading.Event,
           clock: Callable[[], float] = time.monotonic) -> Iterator[SourceItem]:
    """Yield items at the wall-clock times their stamps call for, ``speed`` times faster.

    ``speed <= 0`` yields as fast as the consumer takes them. Stops early when ``stop``
    is set.
    """
    t0: float | None = None
    wall0 = clock()
    for item in items:
        if stop.is_set():
            return
        if t0 is None:
            t0 = item.stamp
        if speed > 0:
            delay = wall0 + (item.stamp - t0) / speed - clock()
            if delay > 0 and stop.wait(delay):
                return
        yield item
