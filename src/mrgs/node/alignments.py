"""Shared alignments: global searches divided across the team, checked by tracking.

The merge tree asks :meth:`AlignmentExchange.keyed` for every global alignment it needs
(the pair's grid signatures and grids, and whether the round must be *pure*: the quiet
refresh, whose result may depend on the grids only). For a pair of grids:

1. A teammate's shared alignment of exactly these grids (same XXH3 of both grids) is
   checked by tracking (ICP from its transform, then verification) on the grids held
   here; it is used only if that verifies and ICP stays near it, and then with its exact
   transform, so every robot holding the same maps renders the same complete map. A
   shared rejection of exactly these grids is adopted as such: it can only leave two
   maps apart, never put one in a wrong place. A shared alignment that does not verify
   is a counted rejection (``alignment_unverified``) and this robot searches itself.
2. Otherwise, if this robot owns the pair (:mod:`mrgs.node.assign`), it runs the global
   search, rounds the transform to the wire's compact pose (what teammates will read)
   and publishes it, accepted or not. In a refresh it first tracks the transform its
   tree holds for the pair (earlier versions) and publishes that instead if it verifies
   and tracking again from its rounded form verifies and stays near it (exactly the
   check every teammate will run on the same grids); a refresh thus costs trackings,
   and a global search only where tracking fails.
3. Otherwise, outside a pure round, a teammate's alignment of the same robots at other
   map versions is tracked from (robot map frames are fixed), and a teammate's rejection
   at versions no older than those held is adopted; failing both, the transform this
   tree holds is tracked; none of these is memoised as a search (the refresh replaces
   them). Every tracking runs once per pair of grids and start (a rebuild reuses it).
4. Otherwise the pair *waits*: the tree leaves it apart this round and the fusion worker
   builds again when a shared alignment arrives. Pairs involving a robot that waits are
   not searched in the same round (their result might be discarded), but the pairs of
   them that this robot owns are searched *after* the round (:meth:`speculate`), before
   it sleeps until a result comes: teammates' builds are blocked at the same places, so
   otherwise each pair would be asked only once every pair before it in the build had
   been answered, one round trip at a time (at 64 robots, the start-up's 2,000 pairs
   took hours in lock-step). A speculative result is published and kept here as any
   other search; when a lower pair is accepted after all, it is simply not needed.
   When the owner has sent nothing for a pair within the *patience*, or leaves, this
   robot searches.

The patience is ``deadline`` seconds, or :data:`ROUNDS_PATIENCE` times the longest of this
robot's last builds that ended within :data:`ROUNDS_RECENT` seconds of its latest one if
that is longer (builds of a load that has passed no longer count once faster builds
follow; time alone does not shorten it, since a robot whose builds take minutes would
then search every pair its busy owners have not answered within ``deadline``, as a
64-robot run did): an owner's result comes within a build or two of
its own, and builds take as long there as here (the same maps, the same kind of
machine). On a loaded machine a fixed deadline would make every robot search pairs
whose owners are still busy, and the duplicated work would load it further. But an owner
that has sent no result for ``deadline`` seconds (or one build here, if longer) while a
pair waits for it is not busy with searches, and the pair is searched here then: the
issue's rule that a silent owner's search is done by the robot that needs it.
"""

from __future__ import annotations

import struct
import threading
import time
import weakref
from collections import Counter, OrderedDict, deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import TypeVar

import numpy as np
import xxhash

from mrgs.complete.types import Aligner, AlignmentLike, Sig, Tracker
from mrgs.geometry import Pose2
from mrgs.grid import OccupancyGrid
from mrgs.node.assign import Membership, pair_key
from mrgs.node.book import untree_version
from mrgs.wire.alignment import Member, SharedAlignment
from mrgs.wire.compact import quantize

__all__ = ["ROUNDS_PATIENCE", "AlignmentExchange", "Outcome", "grids_hash"]

_GEOMETRY = struct.Struct("<IIdddd")
K = TypeVar("K")
V = TypeVar("V")
Pair = tuple[tuple[str, ...], tuple[str, ...]]
#: A shared transform is used only if ICP from it moves it less than this (cells, rad).
_NEAR_CELLS = 2.0
_NEAR_RAD = 0.0175
#: The patience is at least this many times the longest of the last builds here.
ROUNDS_PATIENCE = 3.0
#: Seconds a build's duration counts for the patience.
ROUNDS_RECENT = 60.0
_ROUNDS_KEPT = 8


@dataclass(frozen=True)
class Outcome:
    """An alignment as the merge tree sees it, with how it may be reused.

    ``volatile``: depends on history (not memoised). ``pending``: not known yet; the
    tree leaves the pair apart and does not count it as failed.
    """

    transform: Pose2
    accepted: bool
    acceptance: float
    overlap: float
    reason: str
    margin: float = 1.0
    volatile: bool = False
    pending: bool = False


def grids_hash(a: OccupancyGrid, b: OccupancyGrid) -> bytes:
    """XXH3-64 of both grids' XXH3-128 digests of geometry and cells: what a global
    alignment is a function of."""
    return xxhash.xxh3_64_digest(grid_digest(a) + grid_digest(b))


def grid_digest(g: OccupancyGrid) -> bytes:
    """XXH3-128 of one grid's geometry and cells."""
    o = g.origin
    h = xxhash.xxh3_128(_GEOMETRY.pack(g.width, g.height, g.resolution, o.x, o.y, o.theta))
    h.update(np.ascontiguousarray(g.data, dtype=np.int8).data)
    return h.digest()


class _PairHashes:
    """:func:`grids_hash` remembered while both read-only grids live (maps held and
    rendered mosaics are read-only, and a build asks for the same pairs again and again:
    at 64 robots, a thousand pairs a build). One robot's fusion thread only."""

    def __init__(self) -> None:
        self._digests: weakref.WeakKeyDictionary[OccupancyGrid, bytes] = \
            weakref.WeakKeyDictionary()
        self._pairs: weakref.WeakKeyDictionary[
            OccupancyGrid, weakref.WeakKeyDictionary[OccupancyGrid, bytes]] = \
            weakref.WeakKeyDictionary()

    def __call__(self, a: OccupancyGrid, b: OccupancyGrid) -> bytes:
        if a.data.flags.writeable or b.data.flags.writeable:
            return grids_hash(a, b)
        row = self._pairs.get(a)
        if row is None:
            row = self._pairs[a] = weakref.WeakKeyDictionary()
        h = row.get(b)
        if h is None:
            h = row[b] = xxhash.xxh3_64_digest(self._digest(a) + self._digest(b))
        return h

    def _digest(self, g: OccupancyGrid) -> bytes:
        d = self._digests.get(g)
        if d is None:
            d = self._digests[g] = grid_digest(g)
        return d


def _members(sig: Sig) -> tuple[Member, ...]:
    return tuple(Member(r, *untree_version(v)) for r, v, _ in sig)


def _lru_put(d: OrderedDict[K, V], key: K, value: V, limit: int) -> None:
    d[key] = value
    d.move_to_end(key)
    while len(d) > limit:
        d.popitem(last=False)


class AlignmentExchange:
    """This robot's side of the shared alignments (see the module docstring).

    Args:
        me: This robot's id.
        align: The global search.
        tracker: ICP plus verification from a known transform (the tree's tracker).
        publish: Sends a shared alignment to the team (``None``: nothing is sent).
        reject: Counts a rejected message by reason (the team's rejection table).
        deadline: Seconds to wait for a pair's owner before searching here, at least
            (see the patience in the module docstring).
        clock: Monotonic clock.
        max_hints: Shared alignments remembered (oldest forgotten first).
    """

    def __init__(self, me: str, align: Aligner, tracker: Tracker,
                 publish: Callable[[SharedAlignment], None] | None = None,
                 reject: Callable[[str], None] | None = None, deadline: float = 8.0,
                 clock: Callable[[], float] = time.monotonic, max_hints: int = 4096) -> None:
        self.me = me
        self.membership = Membership(me)
        self.deadline = deadline
        self.counts: Counter[str] = Counter()
        #: Called (from the node loop) when a shared alignment arrives while pairs wait.
        self.on_change: Callable[[], None] | None = None
        self._align, self._tracker = align, tracker
        self._publish, self._reject = publish, reject
        self._clock, self._max = clock, max_hints
        self._lock = threading.Lock()
        self._exact: OrderedDict[bytes, tuple[str, SharedAlignment]] = OrderedDict()
        self._priors: OrderedDict[tuple[str, str], Pose2] = OrderedDict()  # rb's frame -> ra's
        self._negative: OrderedDict[Pair, SharedAlignment] = OrderedDict()
        self._waiting: dict[bytes, tuple[float, str]] = {}   # pair key -> since, owner
        self._heard: dict[str, float] = {}   # robot -> its last shared alignment here
        self._seen: set[bytes] = set()            # pair keys waiting this round
        self._blocked: set[str] = set()           # robots of pairs waiting this round
        self._last_blocked: frozenset[str] = frozenset()
        self._round_start: float | None = None
        self._hash = _PairHashes()
        self._fell_back: OrderedDict[bytes, None] = OrderedDict()  # pair keys searched late
        #: Searches run here (grids hash -> members of both sides, outcome).
        self._own: OrderedDict[bytes, tuple[tuple[tuple[Member, ...], ...], Outcome]] = \
            OrderedDict()
        #: Pairs this robot owns that were blocked this round (searched by speculate()).
        self._later: OrderedDict[bytes, tuple[Sig, Sig, OccupancyGrid, OccupancyGrid,
                                              Pose2 | None]] = OrderedDict()
        self._round_walls: deque[tuple[float, float]] = deque(maxlen=_ROUNDS_KEPT)  # end, s
        #: (grids hash, prior) -> tracking of a teammate's transform on those grids.
        self._tracks: OrderedDict[tuple[bytes, Pose2], AlignmentLike] = OrderedDict()
        #: grids hash -> (accepted, transform) the tree was last given for them.
        self._used: OrderedDict[bytes, tuple[bool, Pose2]] = OrderedDict()
        self._resync = False

    # ------------------------------------------------------------ the tree's side

    def connect(self, publish: Callable[[SharedAlignment], None],
                reject: Callable[[str], None]) -> None:
        """Where shared alignments go (only when sharing: ``deadline`` > 0) and where
        rejected ones are counted."""
        self._publish = publish if self.deadline > 0 else None
        self._reject = reject

    def tracker(self, inner: Tracker | None = None) -> Tracker:
        """``inner`` (default: the exchange's tracker), counting each tracking."""
        track = self._tracker if inner is None else inner

        def counted(a: OccupancyGrid, b: OccupancyGrid, prior: Pose2) -> AlignmentLike:
            self.counts["tracked"] += 1
            return track(a, b, prior)
        return counted

    def __call__(self, a: OccupancyGrid, b: OccupancyGrid) -> AlignmentLike:
        """A plain global search (the tree's aligner interface), counted."""
        self.counts["global"] += 1
        return self._align(a, b)

    def searcher(self) -> Aligner:
        """The counted global search alone, without sharing (a bound method has no
        :meth:`keyed`)."""
        return self.__call__

    def keyed(self, sig_a: Sig, sig_b: Sig, a: OccupancyGrid, b: OccupancyGrid,
              pure: bool, held: Pose2 | None = None) -> Outcome:
        """The alignment of grid ``b`` into grid ``a`` (signatures ``sig_a``, ``sig_b``);
        ``held``: the transform the tree holds for them (of earlier map versions): in a
        pure round (a refresh) tracked before a search is run here, in a live round
        tracked instead of waiting for the owner's search."""
        ids_a, ids_b = tuple(r for r, _, _ in sig_a), tuple(r for r, _, _ in sig_b)
        h = self._hash(a, b)
        sides = (_members(sig_a), _members(sig_b))
        key = pair_key(ids_a, ids_b)
        with self._lock:
            hint = self._exact.get(h)
            mine = self._own.get(h)
        if hint is not None and (hint[1].a, hint[1].b) != sides:
            hint = None
        if mine is not None and mine[0] == sides and (
                hint is None or hint[0] != self.membership.owner(key)):
            self.counts["own_reused"] += 1
            return self._used_now(h, mine[1])
        if hint is not None:   # the owner's result first: every robot uses the same one
            out = self._use_exact(hint[0], hint[1], a, b)
            if out is not None:
                return self._used_now(h, out)
            if mine is not None and mine[0] == sides:
                self.counts["own_reused"] += 1
                return self._used_now(h, mine[1])
            return self._search(sig_a, sig_b, a, b, h, "fallback", held if pure else None)
        who = self.membership.owner(key)
        if self._blocked & {*ids_a, *ids_b}:
            if who == self.me:
                self._later[h] = (sig_a, sig_b, a, b, held if pure else None)
            return self._wait(None, ids_a, ids_b, "waits for a lower pair")
        if who == self.me:
            return self._search(sig_a, sig_b, a, b, h, "", held if pure else None)
        if not pure:
            out = self._from_teammates(sig_a, sig_b, a, b, h, held)
            if out is not None:
                return out
        now = self._clock()
        with self._lock:
            since, _ = self._waiting.setdefault(key, (now, who))
            late = now >= self._due(since, who, self._longest_build())
            if late:
                del self._waiting[key]
        if late:
            return self._search(sig_a, sig_b, a, b, h, "fallback", held if pure else None)
        return self._wait(key, ids_a, ids_b, f"waits for {who}'s search")

    def begin_round(self) -> None:
        """The tree starts a build: nothing waits yet in it."""
        with self._lock:
            self._seen.clear()
        self._blocked = set()
        self._later.clear()
        self._round_start = self._clock()

    def waiting_robots(self) -> frozenset[str]:
        """The robots of the pairs that waited in the last build that ended."""
        return self._last_blocked

    def end_round(self) -> bool:
        """The build ended; True if a pair waits (forgets pairs the build did not need)."""
        self._last_blocked = frozenset(self._blocked)
        with self._lock:
            if self._round_start is not None:
                end = self._clock()
                self._round_walls.append((end, end - self._round_start))
                self._round_start = None
            for key in [k for k in self._waiting if k not in self._seen]:
                del self._waiting[key]
            return bool(self._seen)

    def next_deadline(self) -> float | None:
        """When the earliest waiting pair is searched here (monotonic), if any waits."""
        with self._lock:
            longest = self._longest_build()
            return min((self._due(since, who, longest)
                        for since, who in self._waiting.values()), default=None)

    def speculate(self, interrupted: Callable[[], bool]) -> int:
        """Search the pairs this robot owns that the last build left blocked (see the
        module docstring), one at a time until ``interrupted()``; how many were run."""
        done = 0
        while self._later and not interrupted():
            h, (sig_a, sig_b, a, b, held) = self._later.popitem(last=False)
            with self._lock:
                if h in self._own or h in self._exact:
                    continue
            self._search(sig_a, sig_b, a, b, h, "speculative", held)
            done += 1
        self._later.clear()
        return done

    def patience(self) -> float:
        """Seconds a pair waits for its owner: ``deadline``, or longer when this robot's
        builds are slow (see the module docstring)."""
        return max(self.deadline, ROUNDS_PATIENCE * self._longest_build())

    def _longest_build(self) -> float:
        last = max((end for end, _ in self._round_walls), default=0.0)
        return max((wall for end, wall in self._round_walls if last - end <= ROUNDS_RECENT),
                   default=0.0)

    def _due(self, since: float, who: str, longest: float) -> float:
        """When a pair waiting since ``since`` for ``who`` is searched here (lock held;
        ``longest``: :meth:`_longest_build`): after the patience, or once ``who`` has sent
        no result for ``deadline`` (or one build here, if longer) while it waits: an owner
        with nothing to search is idle, not busy, and a patience of minutes would wait
        for nothing."""
        silent_from = max(since, self._heard.get(who, since))
        return min(since + max(self.deadline, ROUNDS_PATIENCE * longest),
                   silent_from + max(self.deadline, longest))

    # ------------------------------------------------------------ the team's side

    def received(self, sender: str, body: SharedAlignment) -> None:
        """A teammate's signed shared alignment (node loop)."""
        self.membership.heard(sender)
        self.counts["received"] += 1
        ids_a, ids_b = body.pair
        key = pair_key(ids_a, ids_b)
        who = self.membership.owner(key)
        owner = sender == who
        resync = False
        with self._lock:
            if sender in self._heard or len(self._heard) < self.membership.max_members:
                self._heard[sender] = self._clock()
            prev = self._exact.get(body.grids)
            if owner or prev is None or prev[0] != who:
                _lru_put(self._exact, body.grids, (sender, body), self._max)
            used = self._used.get(body.grids)
            if owner and used is not None and used != (body.accepted, body.transform) and (
                    body.accepted or used[0]):
                resync = self._resync = True   # a duplicated search gave another result
                self.counts["resync"] += 1
            if body.accepted:
                t = body.transform
                _lru_put(self._priors, (ids_a[0], ids_b[0]), t, self._max)
                _lru_put(self._priors, (ids_b[0], ids_a[0]), t.inverse(), self._max)
            else:
                _lru_put(self._negative, (ids_a, ids_b), body, self._max)
            self._waiting.pop(key, None)
            waits = key in self._seen
            if self._fell_back.pop(key, 0) is None:   # the owner came after all
                self.counts["fallback_duplicated"] += 1
        if (waits or resync) and self.on_change is not None:
            self.on_change()

    def left(self, robot: str) -> None:
        """A teammate's liveliness token went away: its pairs are reassigned."""
        if self.membership.left(robot) and self._seen and self.on_change is not None:
            self.on_change()

    # ------------------------------------------------------------ internals

    def _wait(self, key: bytes | None, ids_a: tuple[str, ...], ids_b: tuple[str, ...],
              why: str) -> Outcome:
        if key is not None:
            with self._lock:
                self._seen.add(key)
            self.counts["waited"] += 1
        self._blocked.update(ids_a, ids_b)
        return Outcome(Pose2(), False, 0.0, 0.0, why, volatile=True, pending=True)

    def _search(self, sig_a: Sig, sig_b: Sig, a: OccupancyGrid, b: OccupancyGrid, h: bytes,
                why: str, held: Pose2 | None = None) -> Outcome:
        """The pair's result, computed here and published: the tracking of ``held`` if
        given and it verifies (a refresh), else a global search."""
        res = None if held is None else self._stable_track(h, a, b, held)
        if res is not None:
            self.counts["refresh_tracked"] += 1
        else:
            res = self._align(a, b)
            self.counts["global"] += 1
        if why:
            self.counts[why] += 1
        if why == "fallback":
            ids = (tuple(r for r, _, _ in sig_a), tuple(r for r, _, _ in sig_b))
            with self._lock:
                _lru_put(self._fell_back, pair_key(*ids), None, self._max)
        t = quantize(res.transform)
        margin = float(getattr(res, "margin", 1.0))
        sides = (_members(sig_a), _members(sig_b))
        if self._publish is not None:
            self._publish(SharedAlignment(h, *sides, t, res.accepted, res.acceptance,
                                          res.overlap, margin))
            self.counts["published"] += 1
        out = Outcome(t, res.accepted, res.acceptance, res.overlap, res.reason, margin)
        with self._lock:
            _lru_put(self._own, h, (sides, out), self._max)
        return self._used_now(h, out)

    def _used_now(self, h: bytes, out: Outcome) -> Outcome:
        """``out`` is what the tree gets for grids ``h`` (remembered: an owner's result
        that differs from it later asks for a resync)."""
        with self._lock:
            _lru_put(self._used, h, (out.accepted, out.transform), self._max)
        return out

    @property
    def resync(self) -> bool:
        """An owner's result came that differs from one the tree used (see
        :meth:`received`): the tree should build again with every alignment asked anew."""
        return self._resync

    def take_resync(self) -> bool:
        """:attr:`resync`, cleared."""
        with self._lock:
            was, self._resync = self._resync, False
        return was

    def _use_exact(self, sender: str, body: SharedAlignment, a: OccupancyGrid,
                   b: OccupancyGrid) -> Outcome | None:
        """A teammate's result for these very grids, checked here; None if it fails."""
        if not body.accepted:
            self.counts["shared_rejection"] += 1
            return Outcome(body.transform, False, body.acceptance, body.overlap,
                           f"{sender}'s search rejected it", body.margin)
        res = self._track_once(body.grids, a, b, body.transform)
        if res.accepted and _near(res.transform, body.transform, a, b):
            self.counts["shared_accepted"] += 1
            return Outcome(body.transform, True, res.acceptance, res.overlap, "", body.margin)
        with self._lock:
            self._exact.pop(body.grids, None)
        if self._reject is not None:
            self._reject("alignment_unverified")
        self.counts["shared_unverified"] += 1
        return None

    def _from_teammates(self, sig_a: Sig, sig_b: Sig, a: OccupancyGrid, b: OccupancyGrid,
                        h: bytes, held: Pose2 | None = None) -> Outcome | None:
        """Outside a pure round: a teammate's result at other versions of the same robots
        tracked, else the transform held here (``held``) tracked, rather than waiting."""
        ids_a, ids_b = tuple(r for r, _, _ in sig_a), tuple(r for r, _, _ in sig_b)
        with self._lock:
            neg = self._negative.get((ids_a, ids_b))
            priors = [(pa, pb, t) for (ra, pa) in ((r, p) for r, _, p in sig_a)
                      for (rb, pb) in ((r, p) for r, _, p in sig_b)
                      if (t := self._priors.get((ra, rb))) is not None]
        if neg is not None and _no_older(neg, sig_a, sig_b):
            self.counts["shared_rejection"] += 1
            return Outcome(Pose2(), False, neg.acceptance, neg.overlap,
                           "a teammate's search of these maps rejected it", volatile=True)
        starts = [(pa @ rel @ pb.inverse(), "shared_tracked") for pa, pb, rel in priors[:2]]
        for prior, what in starts + ([] if held is None else [(held, "held_tracked")]):
            res = self._track_once(h, a, b, prior)
            if res.accepted:
                self.counts[what] += 1
                return Outcome(res.transform, True, res.acceptance, res.overlap, "",
                               volatile=True)
        return None

    def _stable_track(self, h: bytes, a: OccupancyGrid, b: OccupancyGrid, held: Pose2
                      ) -> AlignmentLike | None:
        """``held`` tracked on the grids, if that verifies and its rounded transform is
        one teammates will verify: tracking again from it verifies and stays near (the
        check of :meth:`_use_exact`, the same computation on the same grids)."""
        res = self._track_once(h, a, b, held)
        if not res.accepted:
            return None
        t = quantize(res.transform)
        again = self._track_once(h, a, b, t)
        return res if again.accepted and _near(again.transform, t, a, b) else None

    def _track_once(self, h: bytes, a: OccupancyGrid, b: OccupancyGrid, prior: Pose2
                    ) -> AlignmentLike:
        """The tracking of grids ``a``, ``b`` (hash ``h``) from ``prior``, run once: a
        round built again (a teammate's result came) reuses it (the tracker is a
        deterministic function of the grids and the prior)."""
        key = (h, prior)
        with self._lock:
            res = self._tracks.get(key)
        if res is not None:
            self.counts["track_reused"] += 1
            return res
        res = self._tracker(a, b, prior)
        self.counts["tracked"] += 1
        with self._lock:
            _lru_put(self._tracks, key, res, self._max)
        return res


def _near(moved: Pose2, start: Pose2, a: OccupancyGrid, b: OccupancyGrid) -> bool:
    """Whether ICP from ``start`` stayed near it (a shared transform is used only so)."""
    shift, turn = moved.distance(start)
    return shift <= _NEAR_CELLS * max(a.resolution, b.resolution) and turn <= _NEAR_RAD


def _no_older(body: SharedAlignment, sig_a: Sig, sig_b: Sig) -> bool:
    """Whether ``body`` saw every map of the signatures at this version or a newer one."""
    held = {m.robot: (m.epoch, m.version) for m in (*_members(sig_a), *_members(sig_b))}
    theirs = {m.robot: (m.epoch, m.version) for m in (*body.a, *body.b)}
    return held.keys() == theirs.keys() and all(
        theirs[r][0] == e and theirs[r][1] >= v for r, (e, v) in held.items())
