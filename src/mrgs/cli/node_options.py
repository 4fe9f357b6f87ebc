"""The map dam, map stream and complete-map options, shared by ``mrgs robot`` and
``mrgs mission``.

``mrgs robot`` builds its :class:`~mrgs.dam.DamPolicy` and
:class:`~mrgs.wire.publisher.StreamConfig` from them; ``mrgs mission`` takes the same
options and hands them on to every robot process (:func:`robot_passthrough`).
"""

from __future__ import annotations

import argparse
from typing import Any

from mrgs.cli.args import number

#: :data:`mrgs.complete.footprint.DEFAULT_RADIUS`, not imported here: that loads OpenCV and SciPy
#: for every command line (a test checks they agree).
DEFAULT_RADIUS = 0.30

__all__ = ["add_dam_stream_options", "dam_policy", "robot_passthrough", "stream_config"]


#: :attr:`mrgs.node.config.NodeConfig.skip_empty`'s default, kept here so that parsing a
#: command line does not import the node (a test checks they agree).
SKIP_EMPTY = 60.0


def add_dam_stream_options(p: argparse.ArgumentParser) -> None:
    """Add the ``--dam-*``, ``--stream-*``, ``--footprint-radius``, ``--share-deadline``
    and ``--skip-empty`` options to ``p``."""
    g = p.add_argument_group("map dam and map stream")
    g.add_argument("--dam-interval", type=number(float, 0), default=5.0, metavar="SECONDS",
                   help="map dam: minimum seconds between published maps (default: 5)")
    g.add_argument("--dam-min-change", type=number(int, 0), default=50, metavar="CELLS",
                   help="map dam: minimum changed cells to publish (default: 50)")
    g.add_argument("--stream-tile", type=number(int, 4, 1024), default=32, metavar="CELLS",
                   help="map stream: tile edge in cells (default: 32)")
    g.add_argument("--stream-codec", action="append", default=[], metavar="CODEC",
                   help="map stream: codec tried on each delta, the smallest wins "
                        "(repeatable; default: mrgs-cm)")
    g.add_argument("--stream-keyframe-codec", action="append", default=[], metavar="CODEC",
                   help="map stream: codec tried on each keyframe (repeatable; default: as "
                        "--stream-codec)")
    g.add_argument("--stream-large-codec", action="append", default=[], metavar="CODEC",
                   help="map stream: codec for payloads over --stream-large-cells cells")
    g.add_argument("--stream-large-cells", type=number(int, 0), default=1 << 17,
                   metavar="CELLS",
                   help="map stream: cells above which a payload counts as large "
                        "(default: 131072; 0 = never)")
    g.add_argument("--stream-keyframe-every", type=number(int, 0), default=0, metavar="N",
                   help="map stream: a keyframe after this many deltas (default: 0 = never)")
    g.add_argument("--stream-keyframe-interval", type=number(float, 0), default=120.0,
                   metavar="SECONDS",
                   help="map stream: a keyframe after this many seconds (default: 120)")
    g.add_argument("--stream-digest-interval", type=number(float, 0), default=30.0,
                   metavar="SECONDS",
                   help="map stream: a digest after this many idle seconds (default: 30)")
    c = p.add_argument_group("complete map")
    c.add_argument("--footprint-radius", type=number(float, 0), default=DEFAULT_RADIUS,
                   metavar="METRES",
                   help="clear the robots' bodies from the complete map within this many "
                        f"metres of their trajectories (default: {DEFAULT_RADIUS}; 0 = off)")
    c.add_argument("--share-deadline", type=number(float, 0), default=8.0, metavar="SECONDS",
                   help="global searches are divided across the team and shared; a robot "
                        "searches a teammate's pair itself after this many seconds without "
                        "its result (default: 8; 0 = every robot searches every pair)")
    r = p.add_argument_group("replay")
    r.add_argument("--skip-empty", type=number(float, 0, above=True), default=SKIP_EMPTY,
                   metavar="SECONDS",
                   help="a stretch of the recording with nothing in it for longer than this "
                        "is replayed as this long, like rosbag play --skip-empty (a log "
                        "whose clock jumps: CSAIL's 10,000 s, Infinite Corridor's 32-bit "
                        f"wrap; default: {SKIP_EMPTY:g})")


def dam_policy(args: argparse.Namespace) -> Any:
    """The :class:`~mrgs.dam.DamPolicy` of the options."""
    from mrgs.dam import DamPolicy

    return DamPolicy(min_interval=args.dam_interval, min_changed_cells=args.dam_min_change)


def stream_config(args: argparse.Namespace) -> Any:
    """The :class:`~mrgs.wire.publisher.StreamConfig` of the options.

    Raises:
        ConfigError: An unknown codec.
    """
    from mrgs.wire.publisher import StreamConfig

    return StreamConfig(tile=args.stream_tile, codecs=tuple(args.stream_codec),
                        keyframe_codecs=tuple(args.stream_keyframe_codec),
                        large_codecs=tuple(args.stream_large_codec),
                        large_cells=args.stream_large_cells,
                        keyframe_every=args.stream_keyframe_every,
                        keyframe_interval=args.stream_keyframe_interval,
                        digest_interval=args.stream_digest_interval)


def robot_passthrough(args: argparse.Namespace) -> tuple[str, ...]:
    """The ``mrgs robot`` flags that repeat the dam, stream and complete-map options.

    Only options that differ from their defaults are written, so a mission without
    them starts its robots exactly as before.
    """
    reference = argparse.ArgumentParser(add_help=False)
    add_dam_stream_options(reference)
    argv: list[str] = []
    for action in reference._actions:
        value, flag = getattr(args, action.dest), action.option_strings[0]
        if value == action.default:
            continue
        for v in value if isinstance(value, list) else [value]:
            argv += [flag, str(v)]
    return tuple(argv)
