"""Complete-map generation: the incremental merge tree (seed §4.4, Figs. 4.5 and 4.6).

Design, and how it goes beyond the seed:

* **Structure.** Leaves are the robots' latest maps, sorted by stable robot id, and the
  tree is a balanced binary tree over that order (left subtree: the first
  ``ceil(n/2)`` leaves). Every robot that holds the same maps therefore builds the same
  tree and the same complete map, whatever order the maps arrived in.
* **Incremental.** A node's result is memoised under the ids and map versions of the
  leaves below it. A new map of one robot changes the key of the nodes on its path to
  the root only, so a steady-state update costs one fusion per level:
  ``ceil(log2 n)`` fusions. A joining robot re-pairs only the subtrees whose leaf sets
  changed ("the tree grows sideways").
* **Robot-to-robot transforms, maps rendered from originals.** A node does not keep a
  merged image to be merged again (which compounds resampling and alignment errors up
  the tree). It keeps *components*: sets of robots with the transform of each member's
  map frame into the component's frame (the frame of its lowest-id member). A
  component's grid is rendered straight from the members' original maps
  (:func:`mrgs.complete.mosaic.render_mosaic`), and the complete map is rendered the same way in
  the reference robot's frame. Transforms compose as
  ``T_node<-leaf = T_left<-right ∘ T_right<-leaf`` (the seed's code had this order wrong
  for three or more robots).
* **Verified fusions only.** An alignment enters the tree only if the aligner accepted
  it (:class:`mrgs.fusion.Alignment`). A rejected pair is not forced: both components
  travel up and are tried again against the other components at every higher level,
  so a robot that cannot be placed yet stays a separate, *unplaced* component.
* **Last good result kept.** Robot map frames are fixed, so a transform that was once
  accepted between two robots stays a valid estimate. When a new alignment of the same
  two robots is rejected, the last accepted transform is re-scored on the new maps and
  kept if it still verifies; later accepted evidence replaces it.
* **Tracking.** Optionally (``track_growth``, used by the robot node), a transform
  accepted for older versions of two robots' maps is re-verified on the new maps (a
  score, no search) and reused until either map has grown by that factor; only then, or
  when it no longer verifies, does a full alignment run again. A live team thus pays for
  a global search only when there is substantially new evidence.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from typing import NamedTuple, Protocol

import numpy as np

from mrgs.complete.mosaic import render_mosaic
from mrgs.errors import FusionError
from mrgs.geometry import Pose2
from mrgs.grid import OccupancyGrid

__all__ = [
    "AlignmentLike",
    "CompleteMap",
    "Component",
    "FusionDecision",
    "MergeTree",
    "fusion_bound",
]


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
_Sig = tuple[tuple[str, int, Pose2], ...]
Scorer = Callable[[OccupancyGrid, OccupancyGrid, Pose2], tuple[float, float]]
Tracker = Callable[[OccupancyGrid, OccupancyGrid, Pose2], AlignmentLike]


def fusion_bound(n: int) -> int:
    """The steady-state bound on fusions for one map update in a team of ``n``."""
    return math.ceil(math.log2(n)) + 1 if n > 1 else 0


@dataclass(frozen=True)
class Component:
    """Robots placed together: member map frame -> component frame (the lowest id's)."""

    frame: str
    members: Mapping[str, Pose2]
    grid: OccupancyGrid

    @property
    def size(self) -> int:
        """Number of robots in the component."""
        return len(self.members)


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


@dataclass(frozen=True)
class CompleteMap:
    """The complete map in the reference robot's frame, and where every robot is.

    Attributes:
        reference: Robot whose map frame is the complete map's frame.
        grid: The complete map (rendered from the placed robots' original maps).
        transforms: For each placed robot, its map frame -> the complete map's frame.
        unplaced: Robots that could not be placed relative to the reference.
        components: Every component, as sorted tuples of robot ids.
    """

    reference: str
    grid: OccupancyGrid
    transforms: Mapping[str, Pose2]
    unplaced: tuple[str, ...]
    components: tuple[tuple[str, ...], ...]

    def pose_in_complete(self, robot: str, pose_in_own_map: Pose2) -> Pose2 | None:
        """A robot's pose (its map -> base_link) in the complete map, or None if unplaced."""
        t = self.transforms.get(robot)
        return None if t is None else t @ pose_in_own_map


@dataclass
class _Leaf:
    grid: OccupancyGrid
    version: int
    known: int = field(init=False)  # known cells, counted once per map version

    def __post_init__(self) -> None:
        self.known = _known(self.grid)


@dataclass
class _Stats:
    fusions_last_update: int = 0
    fusions_total: int = 0
    decisions: deque[FusionDecision] = field(default_factory=lambda: deque(maxlen=1000))
    decision_count: int = 0
    verifications: int = 0

    def record(self, decision: FusionDecision) -> None:
        self.decisions.append(decision)
        self.decision_count += 1


NodeKey = tuple[tuple[str, int], ...]


class _Good(NamedTuple):
    """An accepted robot-to-robot transform and the maps it was computed from."""

    rel: Pose2
    va: int
    vb: int
    known_a: int
    known_b: int


def _known(grid: OccupancyGrid) -> int:
    return int(np.count_nonzero(grid.data != -1))


class MergeTree:
    """The incremental merge tree over the latest map of every robot.

    Args:
        aligner: ``aligner(a, b)`` returns an alignment of b into a's world frame;
            defaults to :func:`mrgs.fusion.align`.
        scorer: ``scorer(a, b, T)`` returns ``(acceptance, overlap)`` of b placed by T;
            defaults to :func:`mrgs.fusion.score`. Used to re-verify a last good transform.
        keep_acceptance: Minimum acceptance for a last good transform to be kept.
        keep_overlap: Minimum overlap for a last good transform to be kept.
        track_growth: If > 1, reuse a re-verified earlier transform instead of a new
            alignment until either map has grown by this factor (1: always align).
        tracker: ``tracker(a, b, prior)`` refines and verifies a known transform
            (:func:`mrgs.fusion.track.track`); without it a known transform is only
            re-scored against ``keep_acceptance`` / ``keep_overlap``.
        keeper: The same, used to keep a last good transform after a rejected global
            alignment; may be more lenient than ``tracker``, since that transform passed
            the full verification (margin included) before. Default: ``tracker``.
        member_pairs: When two components' mosaics do not align, how many pairs of
            their members' original maps to try aligning instead.
    """

    def __init__(self, aligner: Aligner | None = None, scorer: Scorer | None = None,
                 keep_acceptance: float = 0.9, keep_overlap: float = 0.2,
                 track_growth: float = 1.0, tracker: Tracker | None = None,
                 keeper: Tracker | None = None, member_pairs: int = 4) -> None:
        if aligner is None or scorer is None:
            from mrgs import fusion
            aligner = aligner or fusion.align
            scorer = scorer or fusion.score
        self._align = aligner
        self._score = scorer
        self._keep_acceptance = keep_acceptance
        self._keep_overlap = keep_overlap
        self._track_growth = track_growth
        self._tracker = tracker
        self._keeper = keeper if keeper is not None else tracker
        self._member_pairs = member_pairs
        self._leaves: dict[str, _Leaf] = {}
        self._cache: dict[NodeKey, tuple[Component, ...]] = {}
        self._good: dict[tuple[str, str], _Good] = {}
        self._memo: dict[tuple[_Sig, _Sig], AlignmentLike] = {}
        # (ids of a, ids of b) -> known cells of each side when their fusion first failed
        self._failed: dict[tuple[tuple[str, ...], tuple[str, ...]], tuple[int, int]] = {}
        self._stats = _Stats()
        self._root: tuple[Component, ...] = ()
        self._tracked = False

    @property
    def robots(self) -> tuple[str, ...]:
        """Robot ids with a map in the tree, sorted."""
        return tuple(sorted(self._leaves))

    @property
    def fusions_last_update(self) -> int:
        """Alignments computed by the last :meth:`update` / :meth:`remove`."""
        return self._stats.fusions_last_update

    @property
    def fusions_total(self) -> int:
        """Alignments computed since the tree was made."""
        return self._stats.fusions_total

    @property
    def decisions(self) -> list[FusionDecision]:
        """The last 1000 fusion decisions, oldest first."""
        return list(self._stats.decisions)

    @property
    def decision_count(self) -> int:
        """Number of decisions made since the tree was made."""
        return self._stats.decision_count

    def decisions_since(self, count: int) -> list[FusionDecision]:
        """Decisions made after the first ``count`` (as far as the last 1000 reach)."""
        n = self._stats.decision_count - count
        return list(self._stats.decisions)[-n:] if n > 0 else []

    def grid(self, robot: str) -> OccupancyGrid | None:
        """The map held for ``robot``."""
        leaf = self._leaves.get(robot)
        return None if leaf is None else leaf.grid

    def version(self, robot: str) -> int | None:
        """The map version held for ``robot``."""
        leaf = self._leaves.get(robot)
        return None if leaf is None else leaf.version

    def update(self, robot: str, grid: OccupancyGrid, version: int | None = None) -> int:
        """Insert or replace a robot's map and recompute what depends on it.

        Args:
            robot: Stable robot id.
            grid: The robot's latest map, in its own map frame.
            version: Map version; default: one more than the held version.

        Returns:
            The number of fusions (alignments) this update needed.
        """
        old = self._leaves.get(robot)
        if version is None:
            version = 0 if old is None else old.version + 1
        self._leaves[robot] = _Leaf(grid, int(version))
        return self._rebuild()

    def update_many(self, maps: Mapping[str, OccupancyGrid]) -> int:
        """Insert several maps, then recompute once."""
        for robot, grid in maps.items():
            old = self._leaves.get(robot)
            self._leaves[robot] = _Leaf(grid, 0 if old is None else old.version + 1)
        return self._rebuild()

    @property
    def tracked(self) -> bool:
        """Whether the result depends on history (tracked transforms, skipped retries)."""
        return self._tracked

    def refresh(self) -> int:
        """Recompute every node with full alignments, ignoring tracking once.

        A team that tracks transforms converges on results that depend on the order the
        maps arrived in; a refresh when the stream is quiet makes every robot that holds
        the same maps compute the same complete map again.
        """
        self._cache = {}
        growth, self._track_growth = self._track_growth, 1.0
        try:
            return self._rebuild()
        finally:
            self._track_growth = growth

    def remove(self, robot: str) -> int:
        """Forget a robot's map (its last good transforms are kept for when it returns)."""
        self._leaves.pop(robot, None)
        return self._rebuild()

    def complete(self, reference: str | None = None) -> CompleteMap:
        """The complete map in ``reference``'s frame (default: the lowest robot id).

        Raises:
            FusionError: The tree is empty or ``reference`` has no map.
        """
        if not self._leaves:
            raise FusionError("the merge tree holds no maps")
        ref = reference if reference is not None else min(self._leaves)
        if ref not in self._leaves:
            raise FusionError(f"reference robot {ref!r} has no map in the tree")
        comp = next(c for c in self._root if ref in c.members)
        to_ref = comp.members[ref].inverse()
        transforms = {r: to_ref @ t for r, t in sorted(comp.members.items())}
        ids = sorted(transforms)
        grid = render_mosaic(
            [self._leaves[r].grid for r in ids], [transforms[r] for r in ids],
            resolution=self._leaves[ref].grid.resolution, frame_id=f"{ref}/map",
        )
        unplaced = tuple(sorted(r for r in self._leaves if r not in transforms))
        comps = tuple(sorted(tuple(sorted(c.members)) for c in self._root))
        return CompleteMap(ref, grid, transforms, unplaced, comps)

    # -- internals -------------------------------------------------------------------

    def _rebuild(self) -> int:
        before = self._stats.fusions_total
        self._tracked = False
        ids = sorted(self._leaves)
        live: dict[NodeKey, tuple[Component, ...]] = {}
        self._root = self._node(ids, live) if ids else ()
        current = {(r, leaf.version) for r, leaf in self._leaves.items()}
        self._cache = {k: v for k, v in (self._cache | live).items() if current.issuperset(k)}
        self._memo = {k: v for k, v in self._memo.items()
                      if all((r, ver) in current for side in k for r, ver, _ in side)}
        n = self._stats.fusions_total - before
        self._stats.fusions_last_update = n
        return n

    def _node(self, ids: list[str], live: dict[NodeKey, tuple[Component, ...]]
              ) -> tuple[Component, ...]:
        key: NodeKey = tuple((r, self._leaves[r].version) for r in ids)
        cached = live.get(key) or self._cache.get(key)
        if cached is not None:
            live[key] = cached
            return cached
        if len(ids) == 1:
            r = ids[0]
            result: tuple[Component, ...] = (Component(r, {r: Pose2()}, self._leaves[r].grid),)
        else:
            mid = (len(ids) + 1) // 2
            result = self._join(self._node(ids[:mid], live), self._node(ids[mid:], live))
        live[key] = result
        return result

    def _join(self, left: tuple[Component, ...], right: tuple[Component, ...]
              ) -> tuple[Component, ...]:
        """Fuse the components of two subtrees; pairs on the same side were tried below."""
        lefts = sorted(left, key=_order)
        rights = sorted(right, key=_order)
        merged = True
        while merged and lefts and rights:
            merged = False
            for i, a in enumerate(lefts):
                for j, b in enumerate(rights):
                    t = self._fuse(a, b)
                    if t is not None:
                        lefts[i] = self._combine(a, b, t)
                        del rights[j]
                        merged = True
                        break
                if merged:
                    break
        return tuple(sorted(lefts + rights, key=_order))

    def _fuse(self, a: Component, b: Component) -> Pose2 | None:
        """Transform of b's frame into a's frame if verified, else None.

        With ``track_growth`` set, a transform accepted for older versions of the same
        robots' maps is re-verified first (by the tracker, or else a score); the global
        alignment runs only when that fails or when either map has grown by more than
        that factor since it was aligned, so that new evidence still gets a full search.
        Likewise a pair that failed is not tried again until either side has grown by
        that factor (:meth:`refresh` retries everything).
        """
        ids_a, ids_b = tuple(sorted(a.members)), tuple(sorted(b.members))
        sizes = (self._size(a), self._size(b))
        failed = self._failed.get((ids_a, ids_b))
        if failed is not None and self._track_growth > 1.0 and all(
                now <= self._track_growth * then
                for now, then in zip(sizes, failed, strict=True)):
            self._tracked = True  # the result depends on history: refresh() when quiet
            return None  # failed before, and neither side has grown enough to retry
        t = self._fuse_fresh(a, b, ids_a, ids_b)
        if t is None:
            self._failed[(ids_a, ids_b)] = sizes
        else:
            self._failed.pop((ids_a, ids_b), None)
        return t

    def _sig(self, c: Component) -> _Sig:
        """What a component's grid is a pure function of: members, versions, placements."""
        return tuple((r, self._leaves[r].version, c.members[r]) for r in sorted(c.members))

    def _aligned(self, sig_a: _Sig, sig_b: _Sig, a: OccupancyGrid, b: OccupancyGrid
                 ) -> AlignmentLike:
        """``align(a, b)``, computed once per pair of grids (a global search is
        deterministic, so reusing it keeps the result independent of arrival order)."""
        key = (sig_a, sig_b)
        res = self._memo.get(key)
        if res is None:
            self._stats.fusions_total += 1
            res = self._memo[key] = self._align(a, b)
        return res

    def _size(self, c: Component) -> int:
        return sum(self._leaves[r].known for r in c.members)

    def _fuse_fresh(self, a: Component, b: Component, ids_a: tuple[str, ...],
                    ids_b: tuple[str, ...]) -> Pose2 | None:
        found = self._prior_pair(a, b, fresh_only=True)
        if found is not None:
            ra, rb, rel = found
            t = self._reverify(a, b, a.members[ra] @ rel @ b.members[rb].inverse(),
                               ids_a, ids_b, "tracked")
            if t is None and (a.size > 1 or b.size > 1):
                # Mosaics score lower than their parts: track member pairs on their own maps.
                t = self._track_members(a, b)
            if t is not None:
                self._stats.verifications += 1
                self._tracked = True
                return t
        res = self._aligned(self._sig(a), self._sig(b), a.grid, b.grid)
        if res.accepted:
            t = res.transform
            self._remember(a, b, t)
            self._stats.record(FusionDecision(
                ids_a, ids_b, True, res.acceptance, res.overlap, "", "align"))
            return t
        self._stats.record(FusionDecision(
            ids_a, ids_b, False, res.acceptance, res.overlap, res.reason, "align"))
        if a.size > 1 or b.size > 1:
            t = self._fuse_members(a, b)
            if t is not None:
                return t
        kept = self._prior(a, b, fresh_only=False)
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
            return sorted(c.members, key=lambda r: (-self._leaves[r].known, r))

        pairs = [(ra, rb) for ra in order(a) for rb in order(b)][: self._member_pairs]
        for ra, rb in pairs:
            la, lb = self._leaves[ra], self._leaves[rb]
            res = self._aligned(((ra, la.version, Pose2()),), ((rb, lb.version, Pose2()),),
                                la.grid, lb.grid)
            self._stats.record(FusionDecision(
                (ra,), (rb,), res.accepted, res.acceptance, res.overlap,
                res.reason, "align-members"))
            if res.accepted:
                t = a.members[ra] @ res.transform @ b.members[rb].inverse()
                self._remember(a, b, t)
                return t
        return None

    def _reverify(self, a: Component, b: Component, prior: Pose2, ids_a: tuple[str, ...],
                  ids_b: tuple[str, ...], source: str, keep: bool = False
                  ) -> Pose2 | None:
        """Refine (tracker / keeper) or score a known transform on the current maps."""
        tracker = self._keeper if keep else self._tracker
        if tracker is not None:
            res = tracker(a.grid, b.grid, prior)
            ok, t, acc, ov, why = (res.accepted, res.transform, res.acceptance, res.overlap,
                                   res.reason)
        else:
            acc, ov = self._score(a.grid, b.grid, prior)
            ok = acc >= self._keep_acceptance and ov >= self._keep_overlap
            t, why = prior, "" if ok else f"score {acc:.3f} / overlap {ov:.3f} too low"
        if ok or keep:
            self._stats.record(FusionDecision(ids_a, ids_b, ok, acc, ov,
                                              "" if ok else why, source))
        if ok and tracker is not None:
            self._remember(a, b, t)
        return t if ok else None

    def _remember(self, a: Component, b: Component, t: Pose2) -> None:
        """Store robot-to-robot transforms implied by an accepted a<-b alignment."""
        for ra, ta in a.members.items():
            for rb, tb in b.members.items():
                rel = ta.inverse() @ t @ tb  # rb's map frame -> ra's map frame
                la, lb = self._leaves[ra], self._leaves[rb]
                ka, kb = la.known, lb.known
                self._good[(ra, rb)] = _Good(rel, la.version, lb.version, ka, kb)
                self._good[(rb, ra)] = _Good(rel.inverse(), lb.version, la.version, kb, ka)

    def _track_members(self, a: Component, b: Component) -> Pose2 | None:
        """Re-verify earlier member-pair transforms on the robots' own maps (b into a).

        Largest maps first, at most ``member_pairs`` tries, as :meth:`_fuse_members`.
        """
        if self._tracker is None:
            return None
        size = {r: self._leaves[r].known for r in (*a.members, *b.members)}
        pairs = sorted(self._prior_pairs(a, b, fresh_only=True),
                       key=lambda p: (-size[p[0]] - size[p[1]], p[0], p[1]))
        for ra, rb, rel in pairs[: self._member_pairs]:
            res = self._tracker(self._leaves[ra].grid, self._leaves[rb].grid, rel)
            self._stats.record(FusionDecision((ra,), (rb,), res.accepted, res.acceptance,
                                              res.overlap, res.reason, "tracked-members"))
            if res.accepted:
                t = a.members[ra] @ res.transform @ b.members[rb].inverse()
                self._remember(a, b, t)
                return t
        return None

    def _prior(self, a: Component, b: Component, fresh_only: bool) -> Pose2 | None:
        """A transform accepted earlier between a member of a and one of b (b into a)."""
        found = self._prior_pair(a, b, fresh_only)
        if found is None:
            return None
        ra, rb, rel = found
        return a.members[ra] @ rel @ b.members[rb].inverse()

    def _prior_pair(self, a: Component, b: Component, fresh_only: bool
                    ) -> tuple[str, str, Pose2] | None:
        """The first of :meth:`_prior_pairs` (sorted by robot ids), or None."""
        return next(iter(self._prior_pairs(a, b, fresh_only)), None)

    def _prior_pairs(self, a: Component, b: Component, fresh_only: bool
                     ) -> list[tuple[str, str, Pose2]]:
        """``(ra, rb, rb's frame into ra's)`` accepted earlier.

        For keeping a last good transform, only evidence from older map versions counts,
        so that the same set of maps gives the same result whatever order they arrived
        in. With ``fresh_only`` (tracking, history-dependent by nature and undone by
        :meth:`refresh`), any earlier evidence counts, if neither map has grown by more
        than ``track_growth`` since.
        """
        if fresh_only and self._track_growth <= 1.0:
            return []
        out = []
        for ra in sorted(a.members):
            for rb in sorted(b.members):
                good = self._good.get((ra, rb))
                if good is None:
                    continue
                la, lb = self._leaves[ra], self._leaves[rb]
                if not fresh_only and (good.va, good.vb) == (la.version, lb.version):
                    continue  # (tracking is history-dependent anyway; refresh undoes it)
                if fresh_only and (
                    la.known > self._track_growth * good.known_a
                    or lb.known > self._track_growth * good.known_b
                ):
                    continue
                out.append((ra, rb, good.rel))
        return out

    def _combine(self, a: Component, b: Component, t: Pose2) -> Component:
        members = dict(a.members)
        for r, tb in b.members.items():
            members[r] = t @ tb
        frame = min(members)
        to_frame = members[frame].inverse()
        members = {r: to_frame @ m for r, m in sorted(members.items())}
        ids = list(members)
        grid = render_mosaic(
            [self._leaves[r].grid for r in ids], [members[r] for r in ids],
            resolution=self._leaves[frame].grid.resolution, frame_id=f"{frame}/map",
        )
        return Component(frame, members, grid)


def _order(c: Component) -> tuple[int, str]:
    return (-c.size, c.frame)


def placed_sets(result: CompleteMap) -> Iterable[tuple[str, ...]]:
    """The components of a result, largest first."""
    return sorted(result.components, key=lambda c: (-len(c), c))
