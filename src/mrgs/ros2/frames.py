"""Which tf frame is the robot, when nobody said: REP 105 defaults and namespaced frames.

A ROS 2 robot names its body ``base_link`` (REP 105). Multi-robot setups prefix every
frame with the robot's namespace (``robot1/odom``, ``robot1/base_link``), and some
SLAM setups stop at ``base_footprint``. :func:`choose_base_frame` follows the tf tree
down from the map's frame and picks, in order:

1. ``base_link`` itself, if it is on /tf;
2. the one frame under the map whose last name segment is ``base_link``;
3. the one leaf frame under the map (a frame with no child);
4. among several of either, the one in the map topic's namespace (``/robot1/map`` →
   ``robot1/...``).

Anything else is ambiguous, and the caller is told which frames it saw.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import NamedTuple

__all__ = ["FrameChoice", "choose_base_frame", "topic_namespace"]

BASE_LINK = "base_link"


class FrameChoice(NamedTuple):
    """The robot frame chosen (``None`` if none or ambiguous) and why."""

    frame: str | None
    reason: str
    seen: list[str]


def topic_namespace(topic: str) -> str:
    """``robot1`` for ``/robot1/map``; ``""`` for ``/map``."""
    parts = [p for p in topic.split("/") if p]
    return "/".join(parts[:-1])


def _below(children: dict[str, set[str]], root: str) -> list[str]:
    """Every frame under ``root`` (parent → child edges), nearest first."""
    found: list[str] = []
    todo = [root]
    seen = {root}
    while todo:
        frame = todo.pop(0)
        for child in sorted(children.get(frame, ())):
            if child not in seen:
                seen.add(child)
                found.append(child)
                todo.append(child)
    return found


def _one(frames: list[str], namespace: str) -> str | None:
    if len(frames) == 1:
        return frames[0]
    mine = [f for f in frames if namespace and f.startswith(namespace + "/")]
    return mine[0] if len(mine) == 1 else None


def choose_base_frame(edges: Iterable[tuple[str, str]], map_frame: str,
                      namespace: str = "") -> FrameChoice:
    """The robot frame under ``map_frame`` in a tf tree of ``(parent, child)`` edges.

    Args:
        edges: Parent → child frame pairs (names without a leading ``/``).
        map_frame: The frame of the map (``map``, ``robot1/map``).
        namespace: The map topic's namespace, to break ties between robots.
    """
    children: dict[str, set[str]] = {}
    frames: set[str] = set()
    for parent, child in edges:
        children.setdefault(parent, set()).add(child)
        frames.update((parent, child))
    seen = sorted(frames)
    if BASE_LINK in frames:
        return FrameChoice(BASE_LINK, "REP 105 default", seen)
    below = _below(children, map_frame)
    if not below:
        why = "not on /tf" if map_frame not in frames else "has no frame under it"
        return FrameChoice(None, f"the map frame {map_frame!r} {why}", seen)
    named = [f for f in below if f.rsplit("/", 1)[-1] == BASE_LINK]
    if named:
        frame = _one(named, namespace)
        if frame is not None:
            return FrameChoice(frame, f"the {BASE_LINK} under {map_frame}", seen)
        return FrameChoice(None, f"several {BASE_LINK} frames under {map_frame}: {named}",
                           seen)
    leaves = [f for f in below if not children.get(f)]
    frame = _one(leaves, namespace)
    if frame is not None:
        return FrameChoice(frame, f"the one leaf frame under {map_frame}", seen)
    return FrameChoice(None, f"several leaf frames under {map_frame}: {leaves}", seen)
