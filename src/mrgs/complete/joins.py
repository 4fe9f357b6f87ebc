"""How one node of the merge tree joins the components of its two subtrees."""

from __future__ import annotations

from collections.abc import Callable

from mrgs.complete.types import Component
from mrgs.geometry import Pose2

__all__ = ["join_sides", "order_key"]

Fuse = Callable[[Component, Component], Pose2 | None]
Combine = Callable[[Component, Component, Pose2], Component]
#: After ``fuse(a, b)`` failed: which of a (0) or b (1) to split into which pieces, if
#: the evidence that failed it outweighs a join inside one of them.
Split = Callable[[Component, Component], tuple[int, list[Component]] | None]


def order_key(c: Component) -> tuple[int, str]:
    """Components largest first, then by frame."""
    return (-c.size, c.frame)


def join_sides(left: tuple[Component, ...], right: tuple[Component, ...], fuse: Fuse,
               combine: Combine, split: Split | None = None) -> tuple[Component, ...]:
    """Fuse the components of two subtrees (largest first, by frame); pairs on the same
    side were tried below, except against what the other side brought in (the left
    components apart are tried against those that took in right ones).

    ``split``: when two components do not fuse, one of them may be split into pieces
    at a weak join that stronger evidence contradicts (see
    :meth:`mrgs.complete.tree.MergeTree`); the pieces are tried again on their own, on
    the side the component was on (the pieces of a left one count as having taken in
    right ones: any of them may hold right members). ``split`` must not offer the same
    join twice, so that this ends."""
    lefts = sorted(left, key=order_key)
    rights = sorted(right, key=order_key)
    grown = [False] * len(lefts)   # lefts that took in a right component (or pieces)
    again = True
    while again:   # once, unless a split left pieces to try across again
        again = _across(lefts, rights, grown, fuse, combine, split)
        again = _rejoin(lefts, grown, fuse, combine, split) or again
    return tuple(sorted(lefts + rights, key=order_key))


def _across(lefts: list[Component], rights: list[Component], grown: list[bool], fuse: Fuse,
            combine: Combine, split: Split | None) -> bool:
    """Left against right components until nothing fuses (lists updated in place);
    whether a component was split."""
    cuts = False
    while lefts and rights:
        merged = False
        for i, a in enumerate(lefts):
            for j, b in enumerate(rights):
                t = fuse(a, b)
                if t is not None:
                    lefts[i] = combine(a, b, t)
                    grown[i] = True
                    del rights[j]
                    merged = True
                    break
                cut = None if split is None else split(a, b)
                if cut is not None:
                    if cut[0] == 0:
                        lefts[i:i + 1] = cut[1]
                        grown[i:i + 1] = [True] * len(cut[1])
                    else:
                        rights[j:j + 1] = cut[1]
                    merged = cuts = True
                    break
            if merged:
                break
        if not merged:
            break
    return cuts


def _rejoin(lefts: list[Component], grown: list[bool], fuse: Fuse, combine: Combine,
            split: Split | None) -> bool:
    """Left components apart, tried against the left ones that took in right
    components: they were never tried against those right members (in place); whether
    a component was split."""
    cuts = False
    merged = True
    while merged:
        merged = False
        for i in [k for k, g in enumerate(grown) if g]:
            for j in [k for k, g in enumerate(grown) if not g]:
                t = fuse(lefts[i], lefts[j])
                if t is not None:
                    lefts[i] = combine(lefts[i], lefts[j], t)
                    del lefts[j]
                    del grown[j]
                    merged = True
                    break
                cut = None if split is None else split(lefts[i], lefts[j])
                if cut is not None:
                    k = i if cut[0] == 0 else j
                    lefts[k:k + 1] = cut[1]
                    grown[k:k + 1] = [cut[0] == 0] * len(cut[1])
                    merged = cuts = True
                    break
            if merged:
                break
    return cuts
