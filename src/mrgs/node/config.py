"""How one robot runs: :class:`NodeConfig` and the modes (seed §4.1.1, Fig. 4.3)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from mrgs.complete.footprint import DEFAULT_RADIUS
from mrgs.dam import DamPolicy
from mrgs.node.poses import PosePolicy
from mrgs.wire import StreamConfig

__all__ = ["MODES", "NodeConfig"]

MODES = ("distributed", "mapper", "central")


@dataclass
class NodeConfig:
    """How one robot runs.

    ``out`` is the robot's folder: complete map, ``maps/``, ``status.json`` and
    ``state/`` (the epoch counter and the last verified maps, read back by a restart).
    Queue bounds: ``per_sender`` messages per verified teammate, ``local_queue`` local
    maps (the source waits when it is full).
    """

    robot_id: str
    team: str
    key: bytes
    mode: str = "distributed"
    out: Path | None = None
    speed: float = 1.0
    reference: str | None = None       # None: self (distributed), lowest id (central)
    method: str = "auto"
    dam: DamPolicy = field(default_factory=DamPolicy)
    stream: StreamConfig = field(default_factory=StreamConfig)
    status_interval: float = 2.0
    #: Write ``status.json`` under ``out`` (a dashboard reads it; a bench that reads the
    #: statuses in process turns it off: 64 robots rewriting it at the pose rate cost
    #: a fifth of the machine).
    status_file: bool = True
    write_interval: float = 1.0
    poses: PosePolicy = field(default_factory=PosePolicy)
    digest_quiet: float = 2.0
    digest_rare: float = 60.0
    join_timeout: float = 3.0
    track_growth: float = 1.25
    #: ω floor when a last good transform is re-verified: 0.02 below the verifier's own
    #: floor (:class:`mrgs.fusion.FusionConfig`), so keeping is more lenient than accepting.
    keep_acceptance: float = 0.83
    per_sender: int = 256
    local_queue: int = 16
    resume: bool = True
    #: Teammates' bodies cleared from the complete map written and handed to listeners
    #: within this many metres of their trajectories (:mod:`mrgs.complete.footprint`; 0: off).
    footprint_radius: float = DEFAULT_RADIUS
    #: Global searches divided across the team and shared (:mod:`mrgs.node.alignments`): a
    #: teammate's pair is searched here after this many seconds without its result (0: off).
    share_deadline: float = 8.0
    #: Seconds of source time past which an empty stretch is replayed as this long
    #: (:func:`mrgs.node.sources.replay`; ``None``: replayed as recorded).
    skip_empty: float | None = 60.0

    @property
    def maps_own(self) -> bool:
        """Whether this robot produces and publishes a map."""
        return self.mode in {"distributed", "mapper"}

    @property
    def fuses(self) -> bool:
        """Whether this robot builds a complete map."""
        return self.mode in {"distributed", "central"}

    @property
    def state_dir(self) -> Path | None:
        """``<out>/state``, or ``None`` without an output folder."""
        return None if self.out is None else self.out / "state"
