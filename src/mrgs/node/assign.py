"""Who runs which global search: rendezvous hashing over the team's live fusing robots.

Every fusing robot of a team needs the same global alignments (the merge tree is a pure
function of the maps held), so each pair of grids is searched by one robot, its
*owner*, and shared (:mod:`mrgs.node.alignments`). The owner of a pair is the member
with the highest XXH3 hash of (pair, member) (rendezvous or highest-random-weight
hashing, Thaler & Ravishankar 1998): deterministic, balanced, and when a member leaves
only its own pairs move. The pair is the robot ids of both sides, not their map
versions, so one robot keeps searching the same pair as the maps grow and its
teammates can track from its earlier results.

Members are this robot and every teammate that proved it fuses by a signed shared
alignment, minus those whose liveliness token went away (until they send again).
"""

from __future__ import annotations

import threading
from collections.abc import Iterable, Sequence

import xxhash

__all__ = ["Membership", "owner", "pair_key"]


def pair_key(a: Sequence[str], b: Sequence[str]) -> bytes:
    """The assignment key of the pair of robot sets ``a`` and ``b`` (order matters)."""
    return (",".join(a) + "|" + ",".join(b)).encode("ascii")


def owner(key: bytes, members: Iterable[str]) -> str:
    """The member that runs the search of ``key`` (highest ``XXH3(key, member)``).

    Raises:
        ValueError: No members.
    """
    best: tuple[int, str] | None = None
    for m in members:
        score = (xxhash.xxh3_64_intdigest(key + b"\x00" + m.encode("ascii")), m)
        if best is None or score > best:
            best = score
    if best is None:
        raise ValueError("no members to assign a search to")
    return best[1]


class Membership:
    """The robots among which searches are divided (thread-safe, bounded).

    Args:
        me: This robot (always a member).
        max_members: Teammates remembered (a team's size, with room).
    """

    def __init__(self, me: str, max_members: int = 256) -> None:
        self.me = me
        self.max_members = max_members
        self._members: set[str] = set()
        self._lock = threading.Lock()

    def heard(self, robot: str) -> bool:
        """A signed shared alignment came from ``robot``; True if it is new."""
        with self._lock:
            if robot == self.me or robot in self._members:
                return False
            if len(self._members) >= self.max_members:
                return False
            self._members.add(robot)
            return True

    def left(self, robot: str) -> bool:
        """``robot``'s liveliness token went away; True if it was a member."""
        with self._lock:
            if robot not in self._members:
                return False
            self._members.discard(robot)
            return True

    def members(self) -> tuple[str, ...]:
        """Every member, this robot included, sorted."""
        with self._lock:
            return tuple(sorted({self.me, *self._members}))

    def owner(self, key: bytes) -> str:
        """The member that searches ``key``."""
        return owner(key, self.members())

    def __contains__(self, robot: object) -> bool:
        with self._lock:
            return robot == self.me or robot in self._members
