"""Where each fusion result goes: the status book, the map writer and the listeners.

Runs on the fusion thread. The map written and handed to listeners has the robots'
footprints cleared (:func:`~mrgs.node.trails.render_footprints`); the merge tree's maps
stay as they are.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Iterable

from mrgs.complete.footprint import FootprintResult
from mrgs.errors import MrgsError
from mrgs.geometry import Pose2
from mrgs.node.book import StatusBook, untree_version
from mrgs.node.fusion_worker import FusionResult
from mrgs.node.outputs import MapWriter
from mrgs.node.stream import MapStream
from mrgs.node.trails import render_footprints
from mrgs.status import CompleteStatus, pose_dict

__all__ = ["FusionListener", "FusionOutlet", "complete_status"]

log = logging.getLogger(__name__)

#: Called with each new result and every placed robot's pose in its own map.
FusionListener = Callable[[FusionResult, dict[str, Pose2]], None]


class FusionOutlet:
    """Records each new complete map and passes it on (see the module docstring).

    Args:
        robot_id: This robot.
        stream: The data interface (the robots' latest poses, their trails).
        book: Where the complete map's status is recorded.
        writer: Writes the maps to files (``None``: no ``--out``).
    """

    def __init__(self, robot_id: str, stream: MapStream, book: StatusBook,
                 writer: MapWriter | None) -> None:
        self.robot_id = robot_id
        self.stream = stream
        self.book = book
        self.writer = writer
        #: Called on the fusion thread with each new result and every placed robot's
        #: pose in the complete map (for example to publish them to ROS 2).
        self.listeners: list[FusionListener] = []

    def __call__(self, res: FusionResult) -> None:
        """Fusion thread: record the new complete map and queue it for writing."""
        try:
            res, fp = render_footprints(res, self.stream.trails)
        except MrgsError as exc:   # never lose the map: write it unfiltered
            log.warning("footprint filter skipped: %s", exc)
            fp = None
        own_poses = self.latest_poses(res.complete.transforms)
        status = complete_status(res, own_poses, self.book.complete, fp,
                                 self.stream.trails.radius)
        self.book.fused(res, status)
        if self.writer is not None:
            self.writer.offer(res)
        for listener in self.listeners:
            try:
                listener(res, own_poses)
            except Exception:
                log.exception("a fusion listener failed")

    def latest_poses(self, robots: Iterable[str]) -> dict[str, Pose2]:
        """Each robot's latest known pose in its own map (a pose message over a map's)."""
        stream = self.stream
        out: dict[str, Pose2] = {}
        for r in robots:
            with stream.lock:
                other = stream.team.get(r)
            pose = stream.pose if r == self.robot_id else (
                None if other is None else other.pose)
            heard = stream.team_poses.get(r)
            if r != self.robot_id and heard is not None:
                pose = heard.pose
            if pose is not None:
                out[r] = pose
        return out


def complete_status(res: FusionResult, own_poses: dict[str, Pose2],
                    prev: CompleteStatus | None, fp: FootprintResult | None,
                    radius: float) -> CompleteStatus:
    """The status of a new complete map (``prev``: the one it replaces)."""
    c = res.complete
    tags = {r: untree_version(v) for r, v in res.included.items()}
    return CompleteStatus(
        reference=c.reference, placed=sorted(c.transforms), unplaced=list(c.unplaced),
        transforms={r: pose_dict(t) for r, t in c.transforms.items()},
        poses={r: pose_dict(c.transforms[r] @ p) for r, p in own_poses.items()},
        width=c.grid.width, height=c.grid.height, resolution=c.grid.resolution,
        origin=list(c.grid.origin), included={r: v for r, (_, v) in tags.items()},
        included_epochs={r: e for r, (e, _) in tags.items()},
        version=(prev.version + 1) if prev else 1, path=prev.path if prev else "",
        footprint_radius=radius,
        footprint_cleared={} if fp is None else fp.cleared,
    )
