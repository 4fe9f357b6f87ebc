"""The robot node's merge tree, with its global searches shared across the team or not."""

from __future__ import annotations

from mrgs.complete.tree import MergeTree
from mrgs.node.alignments import AlignmentExchange
from mrgs.node.config import NodeConfig

__all__ = ["merge_tree"]


def merge_tree(cfg: NodeConfig) -> tuple[MergeTree, AlignmentExchange]:
    """The node's merge tree and the exchange that counts (and, with
    ``cfg.share_deadline`` > 0, shares: :meth:`AlignmentExchange.connect`) its global
    searches and trackings."""
    from mrgs.fusion import FusionConfig, align
    from mrgs.fusion.track import track

    lenient = FusionConfig(min_acceptance=cfg.keep_acceptance)
    exchange = AlignmentExchange(cfg.robot_id, lambda a, b: align(a, b, method=cfg.method),
                                 track, deadline=cfg.share_deadline)
    tree = MergeTree(
        exchange if cfg.share_deadline > 0 else exchange.searcher(),
        track_growth=cfg.track_growth, tracker=exchange.tracker(),
        keeper=exchange.tracker(lambda a, b, t: track(a, b, t, lenient)),
    )
    return tree, exchange
