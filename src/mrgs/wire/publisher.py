"""Sender side: turns each published local map into keyframe or delta messages.

:class:`MapPublisher` is a pure state machine (no sockets): feed it maps from the
map dam and requests from teammates; it returns the signed bytes to send.
"""

from __future__ import annotations

import math
import time
from collections import OrderedDict
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from mrgs.codec import available
from mrgs.errors import ConfigError
from mrgs.geometry import Pose2
from mrgs.grid import CellArray, OccupancyGrid
from mrgs.lattice import cell_shift
from mrgs.wire import message as wm
from mrgs.wire.delta import (
    changed_tiles,
    diff_tiles,
    encode_tiles,
    mask_of,
    tile_digest,
)
from mrgs.wire.endpoint import Endpoint
from mrgs.wire.message import (
    Delta,
    DeltaMode,
    GridInfo,
    Keyframe,
    compress,
    map_hash,
)
from mrgs.wire.options import from_mapping
from mrgs.wire.receiver import HeldMap

__all__ = ["PREFERRED_CODECS", "MapPublisher", "StreamConfig", "default_codecs"]


@dataclass(frozen=True)
class StreamConfig:
    """Tuning of the map stream.

    Attributes:
        tile: Tile edge in cells.
        codecs: Codecs tried on every delta payload; the smallest wins (empty:
            :func:`default_codecs`).
        keyframe_codecs: Codecs tried on every keyframe (empty: as ``codecs``).
        keyframe_every: Force a keyframe after this many deltas (0: never by count).
        keyframe_interval: Force a keyframe after this many seconds (0: never by time).
        history: Versions kept to answer "everything since version v" requests.
        digest_interval: Send a digest after this many idle seconds (0: never).
        hash_bytes: Bytes per tile hash in digests (1..8).
        try_absolute: Also code each delta's tiles as absolute cells, keep the smaller.
        reply_interval: Ignore a repeat of the same request (same requester, mode and
            version held) within this many seconds.
        large_cells: A payload of more cells than this (a keyframe of a big map, or a
            redrawn map's delta) is coded with ``large_codecs`` instead (0: never).
        large_codecs: Codecs for large payloads (empty: ``keyframe_codecs`` when
            ``codecs`` was given, else ``mrgs-pack``, ~3x faster than ``mrgs-cm`` for
            ~1.5x the bytes), so that the time per map stays bounded.
    """

    tile: int = 32
    codecs: tuple[str, ...] = ()
    keyframe_codecs: tuple[str, ...] = ()
    keyframe_every: int = 0
    keyframe_interval: float = 120.0
    history: int = 32
    digest_interval: float = 30.0
    hash_bytes: int = 4
    try_absolute: bool = False
    reply_interval: float = 0.5
    large_cells: int = 1 << 17
    large_codecs: tuple[str, ...] = ()

    @classmethod
    def from_config(cls, section: Mapping[str, Any]) -> StreamConfig:
        """Build from a config mapping (e.g. the ``stream:`` section of a YAML file).

        Raises:
            ConfigError: Unknown key or a value of the wrong type or range.
        """
        return from_mapping(cls, section, "stream")

    def __post_init__(self) -> None:
        if not 4 <= self.tile <= 1024:
            raise ConfigError(f"stream tile size {self.tile} outside 4..1024")
        known = set(available())
        chosen = bool(self.codecs)
        if not self.codecs:
            object.__setattr__(self, "codecs", default_codecs())
        if not self.keyframe_codecs:
            object.__setattr__(self, "keyframe_codecs", self.codecs)
        if not self.large_codecs:
            fast = "mrgs-pack" if "mrgs-pack" in known else "zstd-3"
            object.__setattr__(self, "large_codecs", self.keyframe_codecs if chosen else (fast,))
        if self.large_cells < 0:
            raise ConfigError(f"stream large_cells must be >= 0, got {self.large_cells}")
        for name in (*self.codecs, *self.keyframe_codecs, *self.large_codecs):
            if name not in known:
                raise ConfigError(f"stream codec {name!r} unknown; known: {', '.join(known)}")
        if not 1 <= self.hash_bytes <= 8:
            raise ConfigError(f"stream hash_bytes {self.hash_bytes} outside 1..8")
        if self.history < 1 or self.keyframe_every < 0:
            raise ConfigError("stream history must be >= 1 and keyframe_every >= 0")
        for v in (self.keyframe_interval, self.digest_interval, self.reply_interval):
            if not math.isfinite(v) or v < 0:
                raise ConfigError(f"stream intervals must be finite and >= 0, got {v!r}")


#: Preferred default codecs, best first (measured by ``mrgs bench stream``: ``mrgs-cm``
#: gave the smallest payload on every map of the 22 bags, so trying more only costs time).
#: Also try a keyframe when more than 1/_KF_CHECK of the tiles changed.
_KF_CHECK = 4
PREFERRED_CODECS = ("mrgs-cm", "zstd-19")


def default_codecs() -> tuple[str, ...]:
    """The first of :data:`PREFERRED_CODECS` the codec registry has."""
    known = set(available())
    return next(((n,) for n in PREFERRED_CODECS if n in known), ("zstd-3",))


@dataclass
class _Version:
    info: GridInfo
    cells: CellArray
    hash: bytes


@dataclass
class _State:
    version: int = 0
    anchor: int = 0
    kf_version: int = 0
    kf_stamp: float = -math.inf
    last_sent: float = -math.inf
    history: OrderedDict[int, _Version] = field(default_factory=OrderedDict)
    replied: dict[tuple[str, int, int, int], float] = field(default_factory=dict)
    kf_bytes_per_cell: float = 0.0
    stamp: float = 0.0


class MapPublisher:
    """Encodes one robot's map stream and answers its teammates' requests.

    Args:
        endpoint: This robot's :class:`~mrgs.wire.endpoint.Endpoint`.
        config: Stream tuning.
    """

    def __init__(self, endpoint: Endpoint, config: StreamConfig | None = None) -> None:
        self.endpoint = endpoint
        self.config = config or StreamConfig()
        self._s = _State()
        self.pose: Pose2 | None = None
        self._resumed = False

    @property
    def version(self) -> int:
        """Version of the latest published map (0 before the first)."""
        return self._s.version

    def held(self) -> HeldMap | None:
        """The latest published map as teammates rebuild it (to persist it)."""
        s = self._s
        v = s.history.get(s.version)
        if v is None:
            return None
        return HeldMap(self.endpoint.robot_id, self.endpoint.epoch, s.version, v.info,
                       v.cells, v.hash, s.stamp, self.pose)

    def resume(self, held: HeldMap) -> None:
        """Continue the stream of an earlier run from its last map, in this run's epoch.

        The version numbering and the lattice go on, so a teammate that holds that map
        gets only what changed since (a delta from it, the map hash proving the base),
        and the first :meth:`tick` sends a digest that lets it confirm the map at once.
        Nothing is sent now.
        """
        s = self._s
        cells = np.array(held.cells, dtype=np.int8)
        cells.setflags(write=False)
        s.version = s.kf_version = held.version
        s.anchor = held.info.anchor
        s.history.clear()
        s.history[held.version] = _Version(held.info, cells, held.hash)
        # The keyframe interval restarts with the next map (the source's stamps may too).
        s.kf_stamp, s.last_sent, s.stamp = math.nan, -math.inf, held.stamp
        self.pose = held.pose
        self._resumed = True

    @property
    def current(self) -> OccupancyGrid | None:
        """The latest published map, as receivers rebuild it."""
        v = self._s.history.get(self._s.version)
        if v is None:
            return None
        return OccupancyGrid(v.cells, v.info.resolution, v.info.origin)

    # ------------------------------------------------------------------ publishing

    def publish(self, grid: OccupancyGrid, stamp: float, pose: Pose2 | None = None,
                now: float | None = None) -> list[bytes]:
        """Publish a new version of the local map (already cropped by the dam).

        Args:
            grid: The cropped map.
            stamp: The map's stamp (seconds; drives the keyframe interval).
            pose: The robot's pose in the map, if known.
            now: The clock :meth:`tick` is called with (default: ``time.monotonic()``,
                never ``stamp``: a replayed bag's stamps are not the caller's clock).

        Returns:
            One keyframe or delta message.
        """
        s, cfg = self._s, self.config
        cells = np.array(grid.data, dtype=np.int8)  # a private copy: history must not change
        cells.setflags(write=False)
        prev = s.history.get(s.version)
        s.version += 1
        s.stamp = stamp
        self.pose = pose if pose is not None else self.pose
        shift = None if prev is None else cell_shift(
            prev.info.origin, prev.info.resolution, grid.origin, grid.resolution)
        if prev is None or shift is None:
            s.anchor = s.version
            s.history.clear()
            info = GridInfo(grid.width, grid.height, grid.resolution, grid.origin, 0, 0,
                            cfg.tile, s.anchor)
        else:
            info = GridInfo(grid.width, grid.height, grid.resolution, grid.origin,
                            prev.info.row0 + shift[0], prev.info.col0 + shift[1], cfg.tile,
                            s.anchor)
        cur = _Version(info, cells, map_hash(info, cells))
        self._remember(cur)
        if math.isnan(s.kf_stamp):
            s.kf_stamp = stamp
        due = (cfg.keyframe_every and s.version - s.kf_version > cfg.keyframe_every) or (
            cfg.keyframe_interval and stamp - s.kf_stamp >= cfg.keyframe_interval)
        if prev is None or shift is None or due:
            body: Keyframe | Delta = self._keyframe(cur)
        else:
            body = self._smaller(self._delta(s.version - 1, prev, cur), cur)
        if isinstance(body, Keyframe):
            s.kf_version, s.kf_stamp = s.version, stamp
        return [self._send(body, stamp, now=now)]

    def pose_message(self, pose: Pose2, stamp: float) -> bytes:
        """A pose message (map to base_link at ``stamp``)."""
        self.pose = pose
        return self.endpoint.seal(self._s.version, stamp, wm.PoseUpdate(pose))

    def tick(self, now: float) -> list[bytes]:
        """A digest when nothing was sent for ``digest_interval`` seconds."""
        cfg, s = self.config, self._s
        cur = s.history.get(s.version)
        if cur is None:
            return []
        if self._resumed:  # teammates learn at once that the map they hold is still ours
            self._resumed = False
            return [self.digest(now)]
        if not cfg.digest_interval or now - s.last_sent < cfg.digest_interval:
            return []
        return [self.digest(now)]

    def digest(self, now: float, summary: bool = False) -> bytes:
        """A digest of the current map: version, whole-map hash, per-tile hashes.

        A ``summary`` carries no tile hashes: a receiver holding another version asks
        for the changes since its own (a delta from the history, else a keyframe).
        """
        s = self._s
        cur = s.history[s.version]
        nb = 0 if summary else self.config.hash_bytes
        hashes = (tile_digest(cur.info, cur.cells, nb) if nb
                  else np.zeros(0, np.uint64))
        body = wm.Digest(cur.info, cur.hash, nb, hashes)
        s.last_sent = now
        return self.endpoint.seal(s.version, now, body)

    # ------------------------------------------------------------------ requests

    def handle(self, msg: wm.Message, now: float) -> list[bytes]:
        """Answer a teammate's request addressed to this robot (other messages: nothing).

        A request from a robot holding a version still in the history (checked by
        hash, whatever epoch it names: a resumed stream keeps its versions) gets the
        XOR delta from it; a request for listed tiles gets exactly
        those tiles (plus those changed since the digest they came from); anything
        else, or anything larger than a keyframe, gets a keyframe.
        """
        req = msg.body
        s = self._s
        if not isinstance(req, wm.Request) or req.target != self.endpoint.robot_id:
            return []
        cur = s.history.get(s.version)
        if cur is None:
            return []
        seen_at = (msg.robot_id, int(req.mode), req.have, s.version)
        if now - s.replied.get(seen_at, -math.inf) < self.config.reply_interval:
            return []
        if len(s.replied) > 1024:
            s.replied.clear()
        s.replied[seen_at] = now
        body: Keyframe | Delta
        base = s.history.get(req.have)
        same_epoch = req.target_epoch == self.endpoint.epoch
        if req.mode == wm.RequestMode.KEYFRAME or req.have == 0:
            body = self._keyframe(cur)
        elif base is not None and base.hash == req.have_hash:
            body = self._smaller(self._delta(req.have, base, cur), cur)
        elif same_epoch and req.mode == wm.RequestMode.TILES and req.digest_version in s.history:
            seen = s.history[req.digest_version]
            mask = mask_of(cur.info, req.tiles)
            if seen is not cur:
                mask |= changed_tiles(seen.info, seen.cells, cur.info, cur.cells)
            body = self._smaller(self._tiles_body(req.have, cur, mask), cur)
        else:
            body = self._keyframe(cur)
        return [self._send(body, now, reply=True)]

    # ------------------------------------------------------------------ internals

    def _remember(self, v: _Version) -> None:
        h = self._s.history
        h[self._s.version] = v
        while len(h) > self.config.history:
            h.popitem(last=False)

    def _codecs(self, cells: int, keyframe: bool = False) -> tuple[str, ...]:
        cfg = self.config
        if cfg.large_cells and cells > cfg.large_cells:
            return cfg.large_codecs
        return cfg.keyframe_codecs if keyframe else cfg.codecs

    def _keyframe(self, cur: _Version) -> Keyframe:
        name, payload = compress(cur.cells.tobytes(), cur.info.width,
                                 self._codecs(cur.cells.size, keyframe=True))
        self._s.kf_bytes_per_cell = len(payload) / max(1, cur.cells.size)
        return Keyframe(cur.info, cur.hash, name, payload, cur.cells, self.pose)

    def _delta(self, base_version: int, base: _Version, cur: _Version) -> Delta:
        """XOR or absolute tiles changed since ``base``, whichever codes smaller."""
        mask, new, old = diff_tiles(base.info, base.cells, cur.info, cur.cells)
        t = cur.info.tile
        xor = np.bitwise_xor(new, old)
        mode, tiles = DeltaMode.XOR, xor
        codecs = self._codecs(xor.size)
        name, payload = encode_tiles(xor, t, codecs)
        if self.config.try_absolute and new.shape[0]:
            name2, payload2 = encode_tiles(new, t, codecs)
            if len(payload2) < len(payload):
                mode, tiles, name, payload = DeltaMode.ABSOLUTE, new, name2, payload2
        info = None if base.info == cur.info else cur.info
        return Delta(base_version, mode, info, cur.hash, name, payload, mask, tiles, self.pose)

    def _smaller(self, delta: Delta, cur: _Version) -> Keyframe | Delta:
        """``delta``, or a keyframe of ``cur`` when that is smaller on the wire."""
        n = delta.mask.shape[0]
        if delta.tiles.shape[0] * _KF_CHECK <= n:
            return delta
        if len(delta.payload) < 0.5 * self._s.kf_bytes_per_cell * cur.cells.size:
            return delta  # far below what the last keyframe suggests a keyframe costs
        kf = self._keyframe(cur)
        info_bytes = 50 if delta.info is not None else 6
        if len(kf.payload) + 50 < len(delta.payload) + (n + 7) // 8 + info_bytes + 4:
            return kf
        return delta

    def _tiles_body(self, have: int, cur: _Version, mask: npt.NDArray[np.bool_]) -> Delta:
        mask, tiles, _ = diff_tiles(cur.info, cur.cells, cur.info, cur.cells, mask)
        name, payload = encode_tiles(tiles, cur.info.tile, self._codecs(tiles.size))
        return Delta(have, DeltaMode.ABSOLUTE, cur.info, cur.hash, name, payload, mask,
                     tiles, self.pose)

    def _send(self, body: Keyframe | Delta, stamp: float, reply: bool = False,
              now: float | None = None) -> bytes:
        self._s.last_sent = time.monotonic() if now is None else now
        return self.endpoint.seal(self._s.version, stamp, body, reply)
