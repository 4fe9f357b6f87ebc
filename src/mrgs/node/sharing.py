"""The robot node's merge tree, with its global searches shared across the team or not."""

from __future__ import annotations

from collections.abc import Callable

from mrgs.complete.tree import MergeTree
from mrgs.node.alignments import AlignmentExchange
from mrgs.node.config import NodeConfig
from mrgs.wire.alignment import SharedAlignment

__all__ = ["merge_tree"]


def merge_tree(cfg: NodeConfig, publish: Callable[[SharedAlignment], None],
               reject: Callable[[str], None]) -> tuple[MergeTree, AlignmentExchange]:
    """The node's merge tree and the exchange that counts (and, with
    ``cfg.share_deadline`` > 0, shares) its global searches and trackings.

    Args:
        publish: Sends a shared alignment to the team.
        reject: Counts a rejected message by reason.
    """
    from mrgs.fusion import FusionConfig, align
    from mrgs.fusion.track import track

    lenient = FusionConfig(min_acceptance=cfg.keep_acceptance)
    sharing = cfg.share_deadline > 0
    exchange = AlignmentExchange(
        cfg.robot_id, lambda a, b: align(a, b, method=cfg.method), track,
        publish=publish if sharing else None, reject=reject, deadline=cfg.share_deadline)
    tree = MergeTree(
        exchange if sharing else exchange.searcher(),
        track_growth=cfg.track_growth, tracker=exchange.tracker(),
        keeper=exchange.tracker(lambda a, b, t: track(a, b, t, lenient)),
    )
    return tree, exchange
