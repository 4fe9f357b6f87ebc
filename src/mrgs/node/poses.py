"""Poses on the wire: when this robot sends its own, and what it knows of its teammates'.

:class:`PoseSender` decides when the robot's pose is worth a message: at most ``rate``
per second, only when it moved more than a deadband since the last one sent, and at
least every ``heartbeat`` seconds (so a teammate that missed an unreliable pose message,
or just joined, learns where a robot that stands still is).

:class:`TeamPoses` keeps every teammate's latest pose as its own pose messages brought it
(stamped on the sender's clock: the source's stamp, or the replay clock for a replayed
source), the delivery latency of each (arrival here minus that stamp) and, given the
complete map's transforms, every robot's pose in the complete map.
"""

from __future__ import annotations

import math
import threading
from collections import deque
from dataclasses import dataclass
from typing import NamedTuple

from mrgs.errors import ConfigError
from mrgs.geometry import Pose2

__all__ = ["PosePolicy", "PoseSender", "StampedPose", "TeamPoses"]


@dataclass(frozen=True)
class PosePolicy:
    """When a robot sends its pose.

    Attributes:
        rate: Most pose messages per second (0: none at all).
        deadband_m: Send only after moving more than this far (metres) ...
        deadband_rad: ... or turning more than this (radians) since the last one sent.
        heartbeat: Send the pose anyway after this many seconds without one.
    """

    rate: float = 2.0
    deadband_m: float = 0.05
    deadband_rad: float = math.radians(2.0)
    heartbeat: float = 5.0

    def __post_init__(self) -> None:
        for name in ("rate", "deadband_m", "deadband_rad", "heartbeat"):
            v = getattr(self, name)
            if not math.isfinite(v) or v < 0:
                raise ConfigError(f"pose {name} must be finite and >= 0, got {v!r}")


class StampedPose(NamedTuple):
    """A pose and the time it was true (seconds on the sender's clock)."""

    pose: Pose2
    stamp: float


def moved(a: Pose2, b: Pose2, metres: float, radians: float) -> bool:
    """Whether ``b`` is more than ``metres`` or ``radians`` away from ``a``."""
    dtheta = abs((b.theta - a.theta + math.pi) % (2.0 * math.pi) - math.pi)
    return math.hypot(b.x - a.x, b.y - a.y) > metres or dtheta > radians


class PoseSender:
    """Rate limit, deadband and heartbeat of one robot's pose messages (no I/O).

    Feed every pose from the source to :meth:`update`; call :meth:`due` from the node's
    loop: it returns the pose to send now, or ``None``.
    """

    def __init__(self, policy: PosePolicy | None = None) -> None:
        self.policy = policy or PosePolicy()
        self._latest: StampedPose | None = None
        self._sent: StampedPose | None = None
        self._sent_at = -math.inf
        self._lock = threading.Lock()

    def update(self, pose: Pose2, stamp: float) -> None:
        """The robot's pose at ``stamp`` (source order; an older stamp is ignored)."""
        with self._lock:
            if self._latest is None or stamp >= self._latest.stamp:
                self._latest = StampedPose(pose, stamp)

    @property
    def latest(self) -> StampedPose | None:
        """The newest pose given to :meth:`update`."""
        return self._latest

    def due(self, now: float) -> StampedPose | None:
        """The pose to send at ``now`` (monotonic seconds), or ``None``; marks it sent."""
        p = self.policy
        with self._lock:
            cur = self._latest
            if cur is None or p.rate <= 0 or now - self._sent_at < 1.0 / p.rate:
                return None
            last = self._sent
            fresh = last is None or (cur.stamp > last.stamp and moved(
                last.pose, cur.pose, p.deadband_m, p.deadband_rad))
            if not fresh and now - self._sent_at < p.heartbeat:
                return None
            self._sent, self._sent_at = cur, now
            return cur


class TeamPoses:
    """Teammates' latest poses (from their pose messages) and their delivery latency.

    Args:
        keep: Latency samples kept (the newest).
    """

    def __init__(self, keep: int = 500) -> None:
        self._poses: dict[str, StampedPose] = {}
        self._latency: deque[float] = deque(maxlen=keep)
        self._lock = threading.Lock()
        self.version = 0  # grows with every accepted pose

    def received(self, robot: str, pose: Pose2, stamp: float, arrival: float) -> bool:
        """Record a pose message that arrived at ``arrival`` (same clock as ``stamp``).

        Returns:
            Whether it was newer than the pose held (an older one is ignored).
        """
        with self._lock:
            held = self._poses.get(robot)
            if held is not None and stamp <= held.stamp:
                return False
            self._poses[robot] = StampedPose(pose, stamp)
            self._latency.append(max(0.0, arrival - stamp))
            self.version += 1
            return True

    def get(self, robot: str) -> StampedPose | None:
        """The latest pose of ``robot`` from its pose messages, or ``None``."""
        with self._lock:
            return self._poses.get(robot)

    def all(self) -> dict[str, StampedPose]:
        """Every teammate's latest pose."""
        with self._lock:
            return dict(self._poses)

    def latencies(self) -> list[float]:
        """The newest delivery latencies (seconds), oldest first."""
        with self._lock:
            return list(self._latency)

    @staticmethod
    def in_complete(transforms: dict[str, Pose2], poses: dict[str, StampedPose]
                    ) -> dict[str, StampedPose]:
        """Each placed robot's pose in the complete map: ``T_robot ∘ pose``."""
        return {r: StampedPose(t @ poses[r].pose, poses[r].stamp)
                for r, t in transforms.items() if r in poses}
