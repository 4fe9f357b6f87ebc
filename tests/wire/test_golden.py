"""Golden bytes: the wire format of every message kind, byte for byte.

The digests of wire format 2 were taken from its encoder before the varint, grid-codec and
wire code shared one varint implementation (and agree with it after); any change to the
bytes on the wire fails here.
"""

from __future__ import annotations

import hashlib

import numpy as np
import pytest

from mrgs import wire
from mrgs.geometry import Pose2
from mrgs.wire.message import compress

KEY = b"golden-team-key-0123456789abcdef"

#: Message name -> (sha256 of its bytes, length).
GOLDEN: dict[str, tuple[str, int]] = {
    "keyframe-mrgs-pack": ("2194033ea1c04bdaf17df97777045775e60d9315b1a6987f54b013d47cef4479", 637),
    "keyframe-mrgs-cm": ("0a8c9061d04c3ed7dba11d8b06fce15eb673e3833531341c682998021d481e8a", 628),
    "keyframe-zstd-3": ("9ad9b2a3dbba069ff5582c1c530f40802c865b6d01a9779eac4ed60194bba534", 778),
    "keyframe-lz4": ("4723d95c5714a194f994d5d10078852b21d28a4733cbbd3e7b11ff1306dcadae", 1384),
    "keyframe-deflate": ("ad8689f73a1b2f05cb98373bf6259d2fd809d3ff64bfa1427bc98189fc02ed9e", 729),
    "delta-same-grid": ("58cd5b1cb6c464bd9a486870fd9f229ca4ab1bf21cafcf84d1d49ad4a06d8e5b", 276),
    "delta-new-grid": ("952495af24dad79c30371e10017e579ddc6a3c4b0f640677403102a5d9138748", 350),
    "pose": ("828b592f508dd5af122b4ba6ae799ea8da0e549372d027d87188b64f2ce7d439", 42),
    "digest": ("69fb6c369bcec3449ac9ec7a308ed6d19cb987d6c5dca0a119debe56df41ded2", 218),
    "request-tiles": ("5995924137dceab71eeb2921a09a9d61b6dc1c1be2707a62dce4be2ffbf51c81", 70),
    "status": ("bb7bb94f99ceae7c68cc2d355faf48819bfbf80d6f65c522efc13d231caf15fd", 48),
}


def golden_messages() -> list[tuple[str, wire.Message]]:
    rng = np.random.default_rng(7)
    cells = rng.choice(np.array([-1, 0, 100, 37], np.int8), size=(40, 52), p=[.4, .4, .15, .05])
    info = wire.GridInfo(52, 40, 0.05, Pose2(-3.25, 1.5, 0.0), -130, 65, 16, 4_000_000_000)
    digest = wire.map_hash(info, cells)
    out = []
    for codec in ("mrgs-pack", "mrgs-cm", "zstd-3", "lz4", "deflate"):
        name, payload = compress(cells.tobytes(), 52, [codec])
        kf = wire.Keyframe(info, digest, name, payload, cells, Pose2(1.0, -2.0, 0.5))
        out.append((f"keyframe-{codec}", wire.Message("r1", 3, 17, 9, 1234.5, kf)))
    mask = np.zeros(info.placement.n_tiles, bool)
    mask[[1, 5, 11]] = True
    tiles = rng.choice(np.array([-1, 0, 100], np.int8), size=(3, 16, 16))
    name, payload = compress(tiles.tobytes(), 16, ["mrgs-pack"])
    d = wire.Delta(8, wire.DeltaMode.XOR, None, digest, name, payload, mask, tiles)
    out.append(("delta-same-grid", wire.Message("r1", 3, 18, 10, 1235.0, d)))
    d2 = wire.Delta(8, wire.DeltaMode.ABSOLUTE, info, digest, name, payload, mask, tiles,
                    Pose2(0.5, 0.25, -1.0))
    out.append(("delta-new-grid", wire.Message("robot-two", 2**40, 2**33, 2**31, 99.0, d2, True)))
    out.append(("pose", wire.Message("r1", 0, 0, 0, 0.0, wire.PoseUpdate(Pose2(-7.5, 3.0, 3.0)))))
    hashes = rng.integers(0, 2**63, size=info.placement.n_tiles, dtype=np.uint64)
    out.append(("digest", wire.Message("r1", 3, 19, 10, 1236.0,
                                       wire.Digest(info, digest, 8, hashes))))
    req = wire.Request("r2", 5, wire.RequestMode.TILES, 41, bytes(range(8)), 40,
                       np.array([[0, 0], [-1, 2], [-2**31, 2**31 - 1], [300, -300]], np.int32))
    out.append(("request-tiles", wire.Message("r3", 1, 2, 3, 4.0, req)))
    out.append(("status", wire.Message("r3", 1, 3, 3, 5.0, wire.StatusBody(b'{"ok": true}'))))
    return out


MESSAGES = golden_messages()


@pytest.mark.parametrize(("name", "msg"), MESSAGES, ids=[name for name, _ in MESSAGES])
def test_bytes_are_unchanged(name: str, msg: wire.Message) -> None:
    data = wire.encode_message(msg, KEY)
    assert (hashlib.sha256(data).hexdigest(), len(data)) == GOLDEN[name]
    back = wire.decode_message(data, KEY)
    assert wire.encode_message(back, KEY) == data
