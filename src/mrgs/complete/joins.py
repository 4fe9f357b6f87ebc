"""How one node of the merge tree joins the components of its two subtrees."""

from __future__ import annotations

from collections.abc import Callable

from mrgs.complete.types import Component
from mrgs.geometry import Pose2

__all__ = ["join_sides"]

Fuse = Callable[[Component, Component], Pose2 | None]
Combine = Callable[[Component, Component, Pose2], Component]


def _order(c: Component) -> tuple[int, str]:
    return (-c.size, c.frame)


def join_sides(left: tuple[Component, ...], right: tuple[Component, ...], fuse: Fuse,
               combine: Combine) -> tuple[Component, ...]:
    """Fuse the components of two subtrees (largest first, by frame); pairs on the same
    side were tried below, except against what the other side brought in
    (:func:`_rejoin`)."""
    lefts = sorted(left, key=_order)
    rights = sorted(right, key=_order)
    grown: set[int] = set()   # lefts that took in a right component
    merged = True
    while merged and lefts and rights:
        merged = False
        for i, a in enumerate(lefts):
            for j, b in enumerate(rights):
                t = fuse(a, b)
                if t is not None:
                    lefts[i] = combine(a, b, t)
                    grown.add(i)
                    del rights[j]
                    merged = True
                    break
            if merged:
                break
    lefts = _rejoin(lefts, grown, fuse, combine)
    return tuple(sorted(lefts + rights, key=_order))


def _rejoin(lefts: list[Component], grown: set[int], fuse: Fuse, combine: Combine,
            ) -> list[Component]:
    """Left components apart, tried against the left ones that took in right
    components: they were never tried against those right members."""
    apart = [i for i in range(len(lefts)) if i not in grown]
    merged = True
    while merged and apart and grown:
        merged = False
        for i in sorted(grown):
            for j in apart:
                t = fuse(lefts[i], lefts[j])
                if t is not None:
                    lefts[i] = combine(lefts[i], lefts[j], t)
                    apart.remove(j)
                    merged = True
                    break
            if merged:
                break
    return [c for k, c in enumerate(lefts) if k in grown or k in apart]
