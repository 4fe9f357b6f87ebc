"""The mrgs wire layer: signed messages, tiled deltas and the map-stream state machines.

Transport-agnostic: :class:`MapPublisher` turns local maps into bytes to send,
:class:`TeamMaps` turns received bytes into each teammate's latest map (and
the replies to send back). No sockets here::

    me = Endpoint("robot_1", team_key)            # id, key, epoch, sequence numbers
    pub = MapPublisher(me, StreamConfig())
    team = TeamMaps(me, pub)
    for data in pub.publish(cropped_map, stamp, pose):   # keyframe or delta
        transport.publish(data)
    for data in incoming:                          # anyone's maps, digests, requests
        for reply in team.receive(data, now):      # repair requests, our replies
            transport.publish(reply)
    team.get("robot_2").map                        # last good map, bit for bit
    team.rejected                                  # Counter by reason

The format is in :mod:`mrgs.wire.message`, the world-aligned tiles in
:mod:`mrgs.lattice` and :mod:`mrgs.wire.delta`.
"""

from mrgs.lattice import Placement, cell_shift
from mrgs.wire.endpoint import Endpoint, new_epoch
from mrgs.wire.message import (
    FORMAT_VERSION,
    MAGIC,
    Delta,
    DeltaMode,
    Digest,
    GridInfo,
    Keyframe,
    Kind,
    Limits,
    Message,
    PoseUpdate,
    Request,
    RequestMode,
    StatusBody,
    decode_message,
    encode_message,
    map_hash,
)
from mrgs.wire.publisher import MapPublisher, StreamConfig
from mrgs.wire.receiver import MapReceiver, Outcome
from mrgs.wire.replay import ReplayGuard
from mrgs.wire.team import RobotMap, TeamMaps

__all__ = [
    "FORMAT_VERSION",
    "MAGIC",
    "Delta",
    "DeltaMode",
    "Digest",
    "Endpoint",
    "GridInfo",
    "Keyframe",
    "Kind",
    "Limits",
    "MapPublisher",
    "MapReceiver",
    "Message",
    "Outcome",
    "Placement",
    "PoseUpdate",
    "ReplayGuard",
    "Request",
    "RequestMode",
    "RobotMap",
    "StatusBody",
    "StreamConfig",
    "TeamMaps",
    "cell_shift",
    "decode_message",
    "encode_message",
    "map_hash",
    "new_epoch",
]
