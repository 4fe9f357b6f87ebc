"""How the merge tree fuses two components: tracking known transforms, global alignment
(once per pair of grids), members' own maps when mosaics disagree, and the last good
transform kept after a rejection (see :mod:`mrgs.complete.tree` for the design)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import cast

from mrgs.complete.join_check import backing, contradiction, joined, repeated
from mrgs.complete.priors import HeldTransforms
from mrgs.complete.types import (
    Aligner,
    AlignmentLike,
    Component,
    FusionDecision,
    Leaf,
    Scorer,
    Sig,
    Stats,
    Tracker,
)
from mrgs.fusion.types import FusionConfig
from mrgs.geometry import Pose2
from mrgs.grid import OccupancyGrid

__all__ = ["PairFuser"]

_MIN_MARGIN = FusionConfig().min_margin

#: An ambiguous alignment: (member pair, or None for the components' mosaics; the join
#: it would make, b into a; its runner-up margin).
_Candidate = tuple[tuple[str, str] | None, Pose2, float]


class PairFuser:
    """Fuses pairs of components over the tree's leaves, remembering accepted transforms.

    Args: as :class:`mrgs.complete.tree.MergeTree`; ``leaves`` and ``stats`` are the tree's
    own (shared, not copied).
    """

    def __init__(self, leaves: Mapping[str, Leaf], stats: Stats, aligner: Aligner,
                 scorer: Scorer, keep_acceptance: float, keep_overlap: float,
                 track_growth: float, tracker: Tracker | None, keeper: Tracker | None,
                 member_pairs: int) -> None:
        self.leaves = leaves
        self.stats = stats
        self._align = aligner
        self._score = scorer
        self._keep_acceptance = keep_acceptance
        self._keep_overlap = keep_overlap
        self.track_growth = track_growth
        self._tracker = tracker
        self._keeper = keeper if keeper is not None else tracker
        self._member_pairs = member_pairs
        self._held = HeldTransforms(leaves)  # the transforms accepted so far
        self._memo: dict[tuple[Sig, Sig], AlignmentLike] = {}
        #: (grids of a, grids of b, keep) -> (prior, result) of the last tracking of them.
        self._tracks: dict[tuple[Sig, Sig, bool], tuple[Pose2, AlignmentLike]] = {}
        # (ids of a, ids of b) -> known cells of each side when their fusion first failed
        self._failed: dict[tuple[tuple[str, ...], tuple[str, ...]], tuple[int, int]] = {}
        #: (grids of a, grids of b, member pair, transform) -> the join check's verdict.
        self._checks: dict[tuple[Sig, Sig, tuple[str, str], Pose2], str] = {}
        #: Whether a result since the last :meth:`reset` depends on history.
        self.tracked = False
        #: A refresh (set by the tree): global alignments may be tracked from held ones.
        self.refreshing = False
        self._waited = False  # an alignment of this fuse() waits for a teammate's
        #: The runner-up margin of the alignment the last :meth:`fuse` accepted (1.0:
        #: tracked or kept, not known).
        self.last_margin = 1.0
        #: The highest margin of a member pair the last :meth:`fuse` accepted but the join
        #: check refused (0.0: none): evidence against a weaker join inside a or b.
        self.refused = 0.0
        #: Ambiguous alignments of the current :meth:`fuse`: (member pair or None for the
        #: components' mosaics, the join it would make, its margin).
        self._ambiguous: list[_Candidate] = []
        #: (grids of a, grids of b) -> the ambiguous alignments of their failed fusion.
        self._candidates: dict[tuple[Sig, Sig], list[_Candidate]] = {}
        #: Every placement of robots (in one frame) that the join check refused in this
        #: build: a later join that places them so again is refused too.
        self._refusals: list[dict[str, Pose2]] = []
        #: (grids of a, grids of b) -> what :meth:`confirm` found: (join, margin) or None.
        self._confirmed: dict[tuple[Sig, Sig], tuple[Pose2, float] | None] = {}

    def reset(self, current: set[tuple[str, int]]) -> None:
        """A new build: forget global alignments of map versions no longer held."""
        self.tracked = False
        self._memo = {k: v for k, v in self._memo.items()
                      if all((r, ver) in current for side in k for r, ver, _ in side)}
        self._tracks = {k: v for k, v in self._tracks.items()
                        if all((r, ver) in current for side in k[:2] for r, ver, _ in side)}
        self._checks = {k: v for k, v in self._checks.items()
                        if all((r, ver) in current for side in k[:2] for r, ver, _ in side)}
        self._candidates = {k: v for k, v in self._candidates.items()
                            if all((r, ver) in current for side in k for r, ver, _ in side)}
        self._confirmed = {k: v for k, v in self._confirmed.items()
                           if all((r, ver) in current for side in k for r, ver, _ in side)}
        self._refusals = []

    def forget(self) -> None:
        """Forget every global alignment memoised (the aligner is asked again)."""
        self._memo.clear()

    def fuse(self, a: Component, b: Component) -> Pose2 | None:
        """Transform of b's frame into a's frame if verified, else None.

        With ``track_growth`` set, a transform accepted for older versions of the same
        robots' maps is re-verified first (by the tracker, or else a score); the global
        alignment runs only when that fails or when either map has grown by more than
        that factor since it was aligned, so that new evidence still gets a full search.
        Likewise a pair that failed is not tried again until either side has grown by
        that factor (``MergeTree.refresh`` retries everything).
        """
        ids_a, ids_b = tuple(sorted(a.members)), tuple(sorted(b.members))
        sizes = (self._size(a), self._size(b))
        self._waited = False
        self.last_margin, self.refused = 1.0, 0.0
        self._ambiguous = []
        failed = self._failed.get((ids_a, ids_b))
        if failed is not None and self.track_growth > 1.0 and all(
                now <= self.track_growth * then
                for now, then in zip(sizes, failed, strict=True)):
            self.tracked = True  # the result depends on history: refresh() when quiet
            return None  # failed before, and neither side has grown enough to retry
        t = self._fuse_fresh(a, b, ids_a, ids_b)
        if t is None and not self._waited:  # a pair that waits for a teammate has not failed
            self._failed[(ids_a, ids_b)] = sizes
            self._candidates[(self._sig(a), self._sig(b))] = list(self._ambiguous)
        else:
            self._failed.pop((ids_a, ids_b), None)
        return t

    def _sig(self, c: Component) -> Sig:
        """What a component's grid is a pure function of: members, versions, placements."""
        return tuple((r, self.leaves[r].version, c.members[r]) for r in sorted(c.members))

    def _aligned(self, sig_a: Sig, sig_b: Sig, a: OccupancyGrid, b: OccupancyGrid,
                 held: Pose2 | None = None) -> AlignmentLike:
        """``align(a, b)``, computed once per pair of grids (a global search is
        deterministic, so reusing it keeps the result independent of arrival order).
        ``held``: the transform this tree holds for the pair (b into a), which shared
        alignments may track (in a refresh before a search, live rather than wait)."""
        key = (sig_a, sig_b)
        res = self._memo.get(key)
        if res is not None:
            return res
        keyed = getattr(self._align, "keyed", None)  # shared alignments (mrgs.node.alignments)
        if keyed is None:
            self.stats.fusions_total += 1
            res = self._memo[key] = self._align(a, b)
            return res
        pure = self.track_growth <= 1.0
        res = cast(AlignmentLike, keyed(sig_a, sig_b, a, b, pure,
                                        held if self.refreshing or not pure else None))
        self._waited = self._waited or bool(getattr(res, "pending", False))
        if getattr(res, "volatile", False):
            self.tracked = True  # a teammate's result at other versions: refresh() when quiet
            if res.accepted:  # tracked on these grids: a rebuild reuses it (:meth:`_track`)
                self._tracks[(sig_a, sig_b, False)] = (res.transform, res)
        else:
            self.stats.fusions_total += 1
            self._memo[key] = res
        return res

    def _size(self, c: Component) -> int:
        return sum(self.leaves[r].known for r in c.members)

    def _fuse_fresh(self, a: Component, b: Component, ids_a: tuple[str, ...],
                    ids_b: tuple[str, ...]) -> Pose2 | None:
        sig_a, sig_b = self._sig(a), self._sig(b)
        memo = self._memo.get((sig_a, sig_b))
        # A global alignment of these very grids (a rebuild) is used as is, not tracked.
        found = (None if memo is not None and memo.accepted
                 else self._held.prior_pair(a, b, self.track_growth, True))
        if found is not None:
            ra, rb, rel = found
            t = self._reverify(a, b, a.members[ra] @ rel @ b.members[rb].inverse(),
                               ids_a, ids_b, "tracked")
            if t is None and (a.size > 1 or b.size > 1):
                # Mosaics score lower than their parts: track member pairs on their own maps.
                t = self._track_members(a, b)
            if t is not None:
                self.stats.verifications += 1
                self.tracked = True
                return t
        res = self._aligned(sig_a, sig_b, a.grid, b.grid,
                            self._held.prior(a, b, self.track_growth, False, any_version=True))
        why = self._repeats(a, b, res.transform) if res.accepted else ""
        if res.accepted and not why:
            t = res.transform
            self.last_margin = float(getattr(res, "margin", 1.0))
            self._held.remember(a, b, t)
            self.stats.record(FusionDecision(
                ids_a, ids_b, True, res.acceptance, res.overlap, "", "align"))
            return t
        if self._waited:
            return None
        self.stats.record(FusionDecision(ids_a, ids_b, False, res.acceptance, res.overlap,
                                         why or res.reason, "join-check" if why else "align"))
        if a.size > 1 or b.size > 1:
            self._note_ambiguous(res, None, res.transform)
            t = self._fuse_members(a, b)
            if t is not None or self._waited:
                return t
        kept = self._held.prior(a, b, self.track_growth, fresh_only=False)
        if kept is None:
            return None
        return self._reverify(a, b, kept, ids_a, ids_b, "kept-last-good", keep=True)

    def _fuse_members(self, a: Component, b: Component) -> Pose2 | None:
        """Align members' original maps pairwise when the components' mosaics disagree.

        Two SLAM maps of one place are never perfectly consistent, so a mosaic scores
        lower than its parts; aligning b's robots against a's robots one by one (largest
        maps first, at most ``member_pairs`` tries) uses the original evidence.
        """
        def order(c: Component) -> list[str]:
            return sorted(c.members, key=lambda r: (-self.leaves[r].known, r))

        pairs = [(ra, rb) for ra in order(a) for rb in order(b)][: self._member_pairs]
        for ra, rb in pairs:
            la, lb = self.leaves[ra], self.leaves[rb]
            good = self._held.good.get((ra, rb))
            res = self._aligned(((ra, la.version, Pose2()),), ((rb, lb.version, Pose2()),),
                                la.grid, lb.grid, None if good is None else good.rel)
            if getattr(res, "pending", False):
                continue
            self.stats.record(FusionDecision(
                (ra,), (rb,), res.accepted, res.acceptance, res.overlap,
                res.reason, "align-members"))
            if not res.accepted:
                self._note_ambiguous(res, (ra, rb),
                                     a.members[ra] @ res.transform @ b.members[rb].inverse())
            else:
                t = a.members[ra] @ res.transform @ b.members[rb].inverse()
                why = self._contradiction(a, b, t, (ra, rb)) or self._repeats(a, b, t)
                margin = float(getattr(res, "margin", 1.0))
                if why:
                    self._refusals.append(joined(a, b, t))
                    if not getattr(res, "volatile", False):  # a search's margin, not a track's
                        self.refused = max(self.refused, margin)
                    self.stats.record(FusionDecision(
                        (ra,), (rb,), False, res.acceptance, res.overlap, why, "join-check"))
                    continue
                self.last_margin = margin
                self._held.remember(a, b, t)
                return t
        return None

    def _note_ambiguous(self, res: AlignmentLike, used: tuple[str, str] | None, t: Pose2
                        ) -> None:
        """Keep a rejected alignment whose margin alone may have failed it."""
        margin = float(getattr(res, "margin", 1.0))
        if not res.accepted and margin < _MIN_MARGIN and t.is_finite():
            self._ambiguous.append((used, t, margin))

    def tried(self, a: Component, b: Component) -> bool:
        """Whether a fusion of these very grids failed since they were last held."""
        return (self._sig(a), self._sig(b)) in self._candidates

    def ever_failed(self, a: Component, b: Component) -> bool:
        """Whether a fusion of these two sets of robots (any map versions) failed."""
        return (tuple(sorted(a.members)), tuple(sorted(b.members))) in self._failed

    def confirm(self, a: Component, b: Component) -> Pose2 | None:
        """An ambiguous alignment of the failed fusion of a and b that a closed cycle
        confirms (b into a), if any.

        The runner-up margin is how a lone pair tells its placement from the building's
        other candidates; when the sides hold several robots, the other members are
        independent evidence instead. An ambiguous placement is taken when two or more
        member pairs across it (the pair itself and at least one other) pass the
        aligner's net-evidence and consistency floors on their own maps, and the other
        members do not contradict it (:func:`mrgs.complete.join_check.backing`,
        :func:`~mrgs.complete.join_check.contradiction`). The mosaics' own alignment
        is tried first, then member pairs, largest maps first.
        """
        key = (self._sig(a), self._sig(b))
        if key in self._confirmed:
            got = self._confirmed[key]
            if got is not None:
                self.last_margin = got[1]
            return None if got is None else got[0]
        self._confirmed[key] = None
        ids_a, ids_b = tuple(sorted(a.members)), tuple(sorted(b.members))
        for used, t, margin in self._candidates.get(key, []):
            placed_b = {r: t @ p for r, p in b.members.items()}
            if backing(self.leaves, a.members, placed_b) < 2:
                continue
            if used is not None and backing(self.leaves, {used[0]: a.members[used[0]]},
                                            {used[1]: placed_b[used[1]]}, enough=1) < 1:
                continue  # the pair's own maps must back it
            if self._contradiction(a, b, t, used if used is not None else ("", "")
                                   ) or self._repeats(a, b, t):
                continue
            self.last_margin = margin
            self._confirmed[key] = (t, margin)
            self._held.remember(a, b, t)
            self.stats.record(FusionDecision(ids_a, ids_b, True, 0.0, 0.0, "",
                                              "cycle-confirmed"))
            return t
        return None

    def _repeats(self, a: Component, b: Component, t: Pose2) -> str:
        """:func:`mrgs.complete.join_check.repeated` over this build's refusals."""
        return repeated(self.leaves, self._refusals, a, b, t) if self._refusals else ""

    def _contradiction(self, a: Component, b: Component, t: Pose2, used: tuple[str, str]
                       ) -> str:
        """:func:`contradiction`, once per pair of grids, member pair and transform (a
        round built again asks the same)."""
        key = (self._sig(a), self._sig(b), used, t)
        why = self._checks.get(key)
        if why is None:
            why = self._checks[key] = contradiction(self.leaves, a, b, t, used)
        return why

    def _reverify(self, a: Component, b: Component, prior: Pose2, ids_a: tuple[str, ...],
                  ids_b: tuple[str, ...], source: str, keep: bool = False
                  ) -> Pose2 | None:
        """Refine (tracker / keeper) or score a known transform on the current maps."""
        tracker = self._keeper if keep else self._tracker
        if tracker is not None:
            res = self._track(tracker, (self._sig(a), self._sig(b), keep), a.grid, b.grid,
                              prior)
            ok, t, acc, ov, why = (res.accepted, res.transform, res.acceptance, res.overlap,
                                   res.reason)
        else:
            acc, ov = self._score(a.grid, b.grid, prior)
            ok = acc >= self._keep_acceptance and ov >= self._keep_overlap
            t, why = prior, "" if ok else f"score {acc:.3f} / overlap {ov:.3f} too low"
        if ok or keep:
            self.stats.record(FusionDecision(ids_a, ids_b, ok, acc, ov,
                                              "" if ok else why, source))
        if ok and tracker is not None:
            self._held.remember(a, b, t)
        return t if ok else None

    def _track(self, tracker: Tracker, key: tuple[Sig, Sig, bool], a: OccupancyGrid,
               b: OccupancyGrid, prior: Pose2) -> AlignmentLike:
        """``tracker`` on grids ``a``, ``b`` (``key``: their signatures, and whether it is
        the keeper) from ``prior``, once.

        A rebuild of the same grids (a round built again when a teammate's alignment
        arrives) reuses the last tracking of them: the same result if it was accepted
        (it verified on exactly these grids; its prior was the previous round's), else
        only for the same prior. A pure round (a refresh) reuses results of the same
        prior only, so that it depends on the grids and the prior alone.
        """
        hit = self._tracks.get(key)
        if hit is not None and (hit[0] == prior or (
                hit[1].accepted and self.track_growth > 1.0)):
            self.stats.track_reuses += 1
            return hit[1]
        self.stats.trackings += 1
        res = tracker(a, b, prior)
        self._tracks[key] = (prior, res)
        return res

    def _track_members(self, a: Component, b: Component) -> Pose2 | None:
        """Re-verify earlier member-pair transforms on the robots' own maps (b into a).

        Largest maps first, at most ``member_pairs`` tries, as :meth:`_fuse_members`.
        """
        if self._tracker is None:
            return None
        size = {r: self.leaves[r].known for r in (*a.members, *b.members)}
        pairs = sorted(self._held.prior_pairs(a, b, self.track_growth, fresh_only=True),
                       key=lambda p: (-size[p[0]] - size[p[1]], p[0], p[1]))
        for ra, rb, rel in pairs[: self._member_pairs]:
            la, lb = self.leaves[ra], self.leaves[rb]
            key = (((ra, la.version, Pose2()),), ((rb, lb.version, Pose2()),), False)
            res = self._track(self._tracker, key, la.grid, lb.grid, rel)
            self.stats.record(FusionDecision((ra,), (rb,), res.accepted, res.acceptance,
                                              res.overlap, res.reason, "tracked-members"))
            if res.accepted:
                t = a.members[ra] @ res.transform @ b.members[rb].inverse()
                self._held.remember(a, b, t)
                return t
        return None

