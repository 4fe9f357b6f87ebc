"""The robot-to-robot transforms the merge tree has accepted, and which of them still
count as evidence for a pair of components (tracking, keeping the last good one)."""

from __future__ import annotations

from collections.abc import Mapping

from mrgs.complete.types import Component, Good, Leaf
from mrgs.geometry import Pose2

__all__ = ["HeldTransforms"]


class HeldTransforms:
    """Accepted robot-to-robot transforms over the tree's leaves (shared, not copied)."""

    def __init__(self, leaves: Mapping[str, Leaf]) -> None:
        self.leaves = leaves
        #: (robot a, robot b) -> the last accepted transform of b's frame into a's.
        self.good: dict[tuple[str, str], Good] = {}

    def remember(self, a: Component, b: Component, t: Pose2) -> None:
        """Store robot-to-robot transforms implied by an accepted a<-b alignment."""
        for ra, ta in a.members.items():
            for rb, tb in b.members.items():
                rel = ta.inverse() @ t @ tb  # rb's map frame -> ra's map frame
                la, lb = self.leaves[ra], self.leaves[rb]
                ka, kb = la.known, lb.known
                self.good[(ra, rb)] = Good(rel, la.version, lb.version, ka, kb)
                self.good[(rb, ra)] = Good(rel.inverse(), lb.version, la.version, kb, ka)

    def prior(self, a: Component, b: Component, growth: float, fresh_only: bool,
              any_version: bool = False) -> Pose2 | None:
        """A transform accepted earlier between a member of a and one of b (b into a);
        ``any_version``: of whichever map versions."""
        found = self.prior_pair(a, b, growth, fresh_only, any_version)
        if found is None:
            return None
        ra, rb, rel = found
        return a.members[ra] @ rel @ b.members[rb].inverse()

    def prior_pair(self, a: Component, b: Component, growth: float, fresh_only: bool,
                   any_version: bool = False) -> tuple[str, str, Pose2] | None:
        """The first of :meth:`prior_pairs` (sorted by robot ids), or None."""
        return next(iter(self.prior_pairs(a, b, growth, fresh_only, any_version)), None)

    def prior_pairs(self, a: Component, b: Component, growth: float, fresh_only: bool,
                    any_version: bool = False) -> list[tuple[str, str, Pose2]]:
        """``(ra, rb, rb's frame into ra's)`` accepted earlier.

        For keeping a last good transform, only evidence from older map versions counts,
        so that the same set of maps gives the same result whatever order they arrived
        in. With ``fresh_only`` (tracking, history-dependent by nature and undone by
        ``MergeTree.refresh``), any earlier evidence counts, if neither map has grown by more
        than ``growth`` (the tree's ``track_growth``) since. ``any_version``: every
        transform held (a refresh's starting point for tracking).
        """
        if fresh_only and growth <= 1.0 and not any_version:
            return []
        out = []
        for ra in sorted(a.members):
            for rb in sorted(b.members):
                good = self.good.get((ra, rb))
                if good is None:
                    continue
                la, lb = self.leaves[ra], self.leaves[rb]
                if not (fresh_only or any_version) and (good.va, good.vb) == (
                        la.version, lb.version):
                    continue  # (tracking is history-dependent anyway; refresh undoes it)
                if fresh_only and (la.known > growth * good.known_a
                                   or lb.known > growth * good.known_b):
                    continue
                out.append((ra, rb, good.rel))
        return out
