"""Regressions found by the fault tests: hash lengths and the digest clock."""

from __future__ import annotations

import pytest


def test_the_nodes_no_map_hash_is_a_valid_wire_hash() -> None:
    """The late-join keyframe request must decode (it carried 16 zero bytes, not 8)."""
    from mrgs.node.stream import _NO_HASH
    from mrgs.wire import Endpoint
    from mrgs.wire.message import Request, RequestMode

    me = Endpoint("r1", b"k" * 32)
    data = me.seal(0, 1.0, Request("r2", 5, RequestMode.KEYFRAME, 0, _NO_HASH))
    body = me.open(data).body
    assert isinstance(body, Request) and body.have == 0 and body.target == "r2"


def test_encoder_refuses_a_wrong_length_hash() -> None:
    """A hash of the wrong length is a bad_field at encode time, not undecodable bytes."""
    from mrgs.errors import WireError
    from mrgs.wire import Endpoint
    from mrgs.wire.message import Request, RequestMode

    me = Endpoint("r1", b"k" * 32)
    with pytest.raises(WireError, match="request hash is 16 bytes") as info:
        me.seal(0, 1.0, Request("r2", 5, RequestMode.KEYFRAME, 0, bytes(16)))
    assert info.value.reason == "bad_field"


def test_idle_publisher_sends_a_digest_whatever_the_map_stamps() -> None:
    """The digest clock is never the map's stamp (a replayed bag's stamps are from 2014)."""
    import time

    import numpy as np

    from mrgs.geometry import Pose2
    from mrgs.grid import OccupancyGrid
    from mrgs.wire import Endpoint, MapPublisher

    pub = MapPublisher(Endpoint("r1", b"k" * 32))
    cells = np.zeros((64, 64), dtype=np.int8)
    pub.publish(OccupancyGrid(cells, 0.05, Pose2()), stamp=1403707549.0)  # a bag's stamp
    later = time.monotonic() + pub.config.digest_interval + 1
    assert pub.tick(later), "no digest after digest_interval idle seconds"
