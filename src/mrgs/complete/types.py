"""The merge tree's value types: alignments as the tree sees them, components, decisions,
leaves and the accepted robot-to-robot transforms it remembers."""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import NamedTuple, Protocol

import numpy as np

from mrgs.geometry import Pose2
from mrgs.grid import OccupancyGrid

__all__ = ["Aligner", "AlignmentLike", "Component", "FusionDecision", "Good", "Join", "Leaf",
           "NodeKey", "Part", "Scorer", "Sig", "Stats", "Tracker", "known_cells"]


class AlignmentLike(Protocol):
    """What the tree needs of an alignment result (see :class:`mrgs.fusion.Alignment`)."""

    @property
    def transform(self) -> Pose2: ...
    @property
    def accepted(self) -> bool: ...
    @property
    def acceptance(self) -> float: ...
    @property
    def overlap(self) -> float: ...
    @property
    def reason(self) -> str: ...


Aligner = Callable[[OccupancyGrid, OccupancyGrid], AlignmentLike]
#: A component's grid signature: (robot, map version, member -> component transform).
Sig = tuple[tuple[str, int, Pose2], ...]
Scorer = Callable[[OccupancyGrid, OccupancyGrid, Pose2], tuple[float, float]]
Tracker = Callable[[OccupancyGrid, OccupancyGrid, Pose2], AlignmentLike]


@dataclass(frozen=True)
class Join:
    """How a component was made: its two parts (frame and members, as they were) and the
    runner-up margin of the alignment that joined them (1.0 when not known)."""

    margin: float
    parts: tuple[Part, Part]


@dataclass(frozen=True)
class Part:
    """A component without its grid (re-rendered when a weak join is split)."""

    frame: str
    members: Mapping[str, Pose2]
    join: Join | None = None


@dataclass(frozen=True)
class Component:
    """Robots placed together: member map frame -> component frame (the lowest id's).
    ``join``: the join that made it (``None`` for one robot)."""

    frame: str
    members: Mapping[str, Pose2]
    grid: OccupancyGrid
    join: Join | None = None

    @property
    def size(self) -> int:
        """Number of robots in the component."""
        return len(self.members)

    @property
    def part(self) -> Part:
        """This component without its grid."""
        return Part(self.frame, self.members, self.join)


@dataclass(frozen=True)
class FusionDecision:
    """One alignment the tree asked for, and what became of it."""

    left: tuple[str, ...]
    right: tuple[str, ...]
    accepted: bool
    acceptance: float
    overlap: float
    reason: str
    source: str  # "align", "align-members", "tracked", "tracked-members", "kept-last-good"


@dataclass
class Leaf:
    grid: OccupancyGrid
    version: int
    known: int = field(init=False)  # known cells, counted once per map version

    def __post_init__(self) -> None:
        self.known = known_cells(self.grid)


@dataclass
class Stats:
    fusions_last_update: int = 0
    fusions_total: int = 0
    decisions: deque[FusionDecision] = field(default_factory=lambda: deque(maxlen=1000))
    decision_count: int = 0
    verifications: int = 0
    trackings: int = 0   # tracker calls (ICP + verification of a known transform)
    track_reuses: int = 0   # trackings of the same grids reused instead (a rebuild)

    def record(self, decision: FusionDecision) -> None:
        self.decisions.append(decision)
        self.decision_count += 1


NodeKey = tuple[tuple[str, int], ...]


class Good(NamedTuple):
    """An accepted robot-to-robot transform and the maps it was computed from."""

    rel: Pose2
    va: int
    vb: int
    known_a: int
    known_b: int


def known_cells(grid: OccupancyGrid) -> int:
    return int(np.count_nonzero(grid.data != -1))
