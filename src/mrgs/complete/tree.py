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
  travel up and are tried again against the other components at every higher level
  (and against a component of their own side once it took in components of the other
  side, which they were never tried against), so a robot that cannot be placed yet
  stays a separate, *unplaced* component.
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
from collections import OrderedDict
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

from mrgs.complete.join_check import corroborated
from mrgs.complete.joins import join_sides, order_key
from mrgs.complete.mosaic import render_mosaic
from mrgs.complete.pairs import PairFuser
from mrgs.complete.types import (
    Aligner,
    AlignmentLike,
    Component,
    FusionDecision,
    Join,
    Leaf,
    NodeKey,
    Part,
    Scorer,
    Stats,
    Tracker,
)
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


#: Cells of rendered mosaics kept for reuse (int8: bytes), at most.
_RENDER_CELLS = 64_000_000


def fusion_bound(n: int) -> int:
    """The steady-state bound on fusions for one map update in a team of ``n``."""
    return math.ceil(math.log2(n)) + 1 if n > 1 else 0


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
        self._leaves: dict[str, Leaf] = {}
        self._cache: dict[NodeKey, tuple[Component, ...]] = {}
        self._stats = Stats()
        self._pairs = PairFuser(self._leaves, self._stats, aligner, scorer, keep_acceptance,
                                keep_overlap, track_growth, tracker, keeper, member_pairs)
        self._root: tuple[Component, ...] = ()
        self._renders: OrderedDict[tuple[str, tuple[tuple[str, int, Pose2], ...]],
                                   OccupancyGrid] = OrderedDict()
        self._render_cells = 0
        #: Parts of joins split in the node being joined (not fused again there).
        self._banned: set[tuple[frozenset[str], frozenset[str]]] = set()
        #: (join, members of its component) -> corroborated, for the node being built.
        self._corroborated: dict[tuple[int, tuple[tuple[str, Pose2], ...]],
                                 tuple[Join, bool]] = {}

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
    def trackings_total(self) -> int:
        """Known transforms refined and verified by the tracker since the tree was made."""
        return self._stats.trackings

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
        self._leaves[robot] = Leaf(grid, int(version))
        return self._rebuild()

    def update_many(self, maps: Mapping[str, OccupancyGrid],
                    versions: Mapping[str, int] | None = None) -> int:
        """Insert several maps (``versions``: as :meth:`update`'s), then recompute once:
        the nodes above several of them are fused once, not once per map."""
        for robot, grid in maps.items():
            old = self._leaves.get(robot)
            version = (versions or {}).get(robot, 0 if old is None else old.version + 1)
            self._leaves[robot] = Leaf(grid, int(version))
        return self._rebuild()

    @property
    def components(self) -> tuple[Component, ...]:
        """The root's components: every set of robots placed together."""
        return self._root

    @property
    def tracked(self) -> bool:
        """Whether the result depends on history (tracked transforms, skipped retries)."""
        return self._pairs.tracked

    def refresh(self, forget: bool = False) -> int:
        """Recompute every node with full alignments, ignoring tracking once.

        A team that tracks transforms converges on results that depend on the order the
        maps arrived in; a refresh when the stream is quiet makes every robot that holds
        the same maps compute the same complete map again. ``forget``: ask the aligner
        for every pair again, even of grids aligned before (shared alignments: the
        pair's owner sent a result that differs from the one used here).
        """
        self._cache = {}
        if forget:
            self._pairs.forget()
        growth, self._pairs.track_growth = self._pairs.track_growth, 1.0
        self._pairs.refreshing = True
        try:
            return self._rebuild()
        finally:
            self._pairs.track_growth = growth
            self._pairs.refreshing = False

    def retry(self, robots: Iterable[str], pure: bool = False) -> int:
        """Recompute the nodes above ``robots`` (pairs of theirs waited for a teammate's
        shared alignment); memoised alignments are reused. ``pure``: with full alignments
        only, as :meth:`refresh` (whose other nodes are kept)."""
        again = set(robots)
        self._cache = {k: v for k, v in self._cache.items()
                       if not again.intersection(r for r, _ in k)}
        growth = self._pairs.track_growth
        if pure:
            self._pairs.track_growth = 1.0
            self._pairs.refreshing = True
        try:
            return self._rebuild()
        finally:
            self._pairs.track_growth = growth
            self._pairs.refreshing = False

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
        grid = self._render(transforms, ref)
        unplaced = tuple(sorted(r for r in self._leaves if r not in transforms))
        comps = tuple(sorted(tuple(sorted(c.members)) for c in self._root))
        return CompleteMap(ref, grid, transforms, unplaced, comps)

    # -- internals -------------------------------------------------------------------

    def _rebuild(self) -> int:
        before = self._stats.fusions_total
        current = {(r, leaf.version) for r, leaf in self._leaves.items()}
        self._pairs.reset(current)
        ids = sorted(self._leaves)
        live: dict[NodeKey, tuple[Component, ...]] = {}
        self._root = self._settle(self._node(ids, live)) if ids else ()
        self._cache = {k: v for k, v in (self._cache | live).items() if current.issuperset(k)}
        for k in [k for k in self._renders if not current.issuperset(m[:2] for m in k[1])]:
            self._render_cells -= self._renders.pop(k).data.size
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

    def _settle(self, root: tuple[Component, ...]) -> tuple[Component, ...]:
        """The root's components, joined further where :meth:`_confirmed` finds a join.

        Two gaps of the node joins are closed here. Two left components that each took
        in a right one were never fused with each other (:func:`join_sides` tries the
        left ones apart against those that grew), although together they hold more
        evidence than any pair tried. And an alignment rejected only as ambiguous (its
        runner-up margin) may be confirmed by a closed cycle through the other members.

        This runs on the finished root only: its components have come through every
        join check and split, so a cycle that confirms an ambiguous pair is made of
        joins that held. Inside the tree, a component may still hold a wrong twin join
        (the ACES loop) that a later refusal splits; there, a third map symmetric over
        the part it sees confirmed the twin of an ambiguous pair and locked the wrong
        join in (ACES n = 8: r5 against the twin {r6, r7}).
        """
        comps = sorted(root, key=order_key)
        made: set[int] = set()  # components joined here: never fused against the rest
        while len(comps) > 1:
            got = next(((i, j, c) for i in range(len(comps)) for j in range(i + 1, len(comps))
                        if (c := self._confirmed(comps[i], comps[j], made)) is not None),
                       None)
            if got is None:
                break
            i, j, c = got
            comps[i] = c
            del comps[j]
            made.add(id(c))
        return tuple(sorted(comps, key=order_key))

    def _confirmed(self, a: Component, b: Component, made: set[int]) -> Component | None:
        """a and b joined at the root, else None.

        A pair never fused (two components that each took in the other side's, or one
        joined here) is fused first; when tracking, a pair of the same robots that failed
        before is not (the tree's own retries decide that), so a steady update costs no
        more fusions than without this pass. Then an ambiguous alignment of their failed
        fusion that a closed cycle confirms (:meth:`PairFuser.confirm`).
        """
        pairs = ((a, b), (b, a))
        checks = [self._pairs.tried]
        if self._pairs.track_growth > 1.0:
            checks.append(self._pairs.ever_failed)
        if id(a) in made or id(b) in made or not any(f(x, y) for f in checks
                                                      for x, y in pairs):
            t = self._fuse(a, b)
            if t is not None:
                return self._combine(a, b, t)
        for x, y in pairs:
            if self._pairs.tried(x, y):
                t = self._pairs.confirm(x, y)
                if t is not None:
                    return self._combine(x, y, t)
        return None

    def _join(self, left: tuple[Component, ...], right: tuple[Component, ...]
              ) -> tuple[Component, ...]:
        self._banned = set()
        self._corroborated = {}
        return join_sides(left, right, self._fuse, self._combine, self._split)

    def _fuse(self, a: Component, b: Component) -> Pose2 | None:
        """:meth:`PairFuser.fuse`, except for the parts of a join split in this node."""
        if self._banned and (frozenset(a.members), frozenset(b.members)) in self._banned:
            self._pairs.refused = 0.0
            return None
        return self._pairs.fuse(a, b)

    def _combine(self, a: Component, b: Component, t: Pose2) -> Component:
        members = dict(a.members)
        for r, tb in b.members.items():
            members[r] = t @ tb
        frame = min(members)
        to_frame = members[frame].inverse()
        members = {r: to_frame @ m for r, m in sorted(members.items())}
        join = Join(self._pairs.last_margin, (a.part, b.part))
        return Component(frame, members, self._render(members, frame), join)

    def _split(self, a: Component, b: Component) -> tuple[int, list[Component]] | None:
        """After ``fuse(a, b)`` failed: split a or b at its weakest join, if a member
        pair's alignment that the join check refused had a higher runner-up margin than
        that join; the pieces are the join's two parts and every part that was joined
        on top of it (each placed as it was within itself).

        The join check can only refuse the newcomer: a pair of single robots joined by
        a symmetric building's twin placement (the ACES loop, margin 0.56) has no third
        map to contradict it, and every right pair that comes later (margin 1.0) is then
        refused because it contradicts the wrong member. Of two verified alignments that
        contradict each other, this keeps the one that stands further above its own
        runner-up (the seed's tree, §4.4, has no way back from a wrong join).

        A join that two or more member pairs across it confirm on their own maps
        (:func:`corroborated`: it closes a cycle) is not split, nor is any join below it,
        whose split would undo it: one refused pair of high margin is weaker evidence
        than a cycle of verified pairs (Seattle split 8 ways: a wrong pair of margin 0.91
        against joins each confirmed by two right pairs)."""
        refused = self._pairs.refused
        if refused <= 0.0:
            return None
        weak = sorted(((j.margin, side, k, j, path) for side, c in enumerate((a, b))
                       for k, (j, path) in enumerate(_joins(c.part)) if j.margin < refused),
                      key=lambda w: w[:3])
        found = next(((m, side, j) for m, side, _, j, path in weak
                      if not any(self._backed((a, b)[side], x) for x in path)), None)
        if found is None:
            return None
        margin, side, join = found
        pieces = _pieces((a, b)[side].part, join)
        assert pieces is not None
        p, q = join.parts
        self._banned.add((frozenset(p.members), frozenset(q.members)))
        self._banned.add((frozenset(q.members), frozenset(p.members)))
        self._stats.record(FusionDecision(
            tuple(sorted(p.members)), tuple(sorted(q.members)), False, 0.0, 0.0,
            f"split: a refused member pair had margin {refused:.2f} > this join's "
            f"{margin:.2f}", "split"))
        return side, [self._component(x) for x in pieces]

    def _backed(self, c: Component, join: Join) -> bool:
        """:func:`corroborated` for a join inside ``c``, once per build of a node."""
        key = (id(join), tuple(sorted(c.members.items())))
        got = self._corroborated.get(key)
        if got is None or got[0] is not join:   # an id is unique only while its join lives
            got = self._corroborated[key] = (join, corroborated(self._leaves, c.members,
                                                                join))
        return got[1]

    def _component(self, part: Part) -> Component:
        """A part of a split component, with its grid (rendered as any component's)."""
        if len(part.members) == 1:
            r = part.frame
            return Component(r, {r: Pose2()}, self._leaves[r].grid)
        return Component(part.frame, part.members, self._render(part.members, part.frame),
                         part.join)

    def _render(self, members: Mapping[str, Pose2], frame: str) -> OccupancyGrid:
        """The members' original maps rendered in ``frame``'s map frame, once per set of
        map versions and placements: a build again (a teammate's result came, a robot
        waits) combines the same components and must not render them again."""
        key = (frame, tuple((r, self._leaves[r].version, members[r]) for r in sorted(members)))
        grid = self._renders.get(key)
        if grid is not None:
            self._renders.move_to_end(key)
            return grid
        ids = sorted(members)
        grid = render_mosaic(
            [self._leaves[r].grid for r in ids], [members[r] for r in ids],
            resolution=self._leaves[frame].grid.resolution, frame_id=f"{frame}/map",
        )
        grid.data.setflags(write=False)   # shared by every component and result using it
        self._renders[key] = grid
        self._render_cells += grid.data.size
        while self._render_cells > _RENDER_CELLS and len(self._renders) > 1:
            _, old = self._renders.popitem(last=False)
            self._render_cells -= old.data.size
        return grid


def placed_sets(result: CompleteMap) -> Iterable[tuple[str, ...]]:
    """The components of a result, largest first."""
    return sorted(result.components, key=lambda c: (-len(c), c))


def _joins(part: Part, above: tuple[Join, ...] = ()) -> list[tuple[Join, tuple[Join, ...]]]:
    """Every join in the making of ``part``, each with the joins from it up to the top
    (itself included: what splitting it undoes)."""
    if part.join is None:
        return []
    path = (part.join, *above)
    return [(part.join, path)] + [x for sub in part.join.parts for x in _joins(sub, path)]


def _pieces(part: Part, join: Join) -> list[Part] | None:
    """``part`` without ``join`` and every join made on top of it; None if ``join`` is
    not in its making."""
    if part.join is None:
        return None
    if part.join is join:
        return list(join.parts)
    for k, sub in enumerate(part.join.parts):
        got = _pieces(sub, join)
        if got is not None:
            return [*got, part.join.parts[1 - k]]
    return None
