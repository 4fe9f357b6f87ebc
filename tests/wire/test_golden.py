"""Golden bytes: the wire format of every message kind, byte for byte.

The digests were taken from the encoder before the varint, grid-codec and wire code
shared one varint implementation; any change to the bytes on the wire fails here.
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
    "keyframe-mrgs-pack": ("4660ac5d1780273b7984ff1e8307a8ceac4858a90e87541ebb20e3a284f2d249", 655),
    "keyframe-mrgs-cm": ("7274e9795eb28674975bb7a606da03abd69608618a77a5bae4427240434e333c", 646),
    "keyframe-zstd-3": ("bae6c362fd1a5825330f273ae5fdffd818e2555380882f9b0e27b82d69c64d6a", 796),
    "keyframe-lz4": ("798649aa7432a0944ad781a4416291176289f720caf38aef69862cce44922d2d", 1402),
    "keyframe-deflate": ("befa620c2ec151206689753acbd586189988e8e825bbf5f38573258721cbb871", 747),
    "delta-same-grid": ("da031456911d2a41c1d7a447b8469532483a496bdd2df6decb01186015a7890f", 294),
    "delta-new-grid": ("6d43c799f5325af2113cd7ca39de150e48ba4cc3acd5d7d710df229979fd7678", 368),
    "pose": ("f2137133fd68a96a1484d933a8a5395f60b032c91aa1fc70bc324002ebb99d1c", 66),
    "digest": ("53ac56f60364af25daf6533a868c64aa6afc8c98e353d26f32a34b9a30a3dc61", 236),
    "request-tiles": ("9e4c6346c131c19b283e73ba32c09df4550dc67ac017a1a796868f071de4c178", 88),
    "status": ("4fa98a96f9b4f20a732d83e7bd823c0f73b22e297f9f4c66161b3884c30894e6", 66),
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
