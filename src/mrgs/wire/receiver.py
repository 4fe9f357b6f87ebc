"""Receiver side: rebuilds one teammate's map, bit for bit, from its messages.

:class:`MapReceiver` is a pure state machine. Every message is checked in full
before anything changes: a rejected message (gap, stale, bad hash, cells out of
range) leaves the last good map untouched, and a gap yields a repair request.

A teammate's new epoch (it restarted) keeps the map held as the base of the new
stream: a digest with the same hash confirms it without any transfer, and a delta
from its version (a restarted publisher that resumed its last map) applies to it,
the whole-map hash deciding; otherwise the request names the map held by version and
hash, which a resumed publisher answers with a delta.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from mrgs.errors import WireError
from mrgs.geometry import Pose2
from mrgs.grid import CellArray, OccupancyGrid
from mrgs.lattice import reframe
from mrgs.wire.delta import apply_tiles, lattice_tiles, tile_digest
from mrgs.wire.message import (
    HASH_BYTES,
    Delta,
    DeltaMode,
    Digest,
    GridInfo,
    Keyframe,
    Message,
    PoseUpdate,
    Request,
    RequestMode,
    map_hash,
)

__all__ = ["RETRY_MAX_GAP", "HeldMap", "MapReceiver", "Outcome"]

_NO_HASH = bytes(HASH_BYTES)
#: Longest gap between two tries of an unanswered repair request, seconds.
RETRY_MAX_GAP = 16.0


@dataclass
class Outcome:
    """What handling one message did.

    Attributes:
        accepted: The message was applied (or confirmed the map held).
        reason: Why it was rejected (``None`` when accepted).
        requests: Requests to send to the map's owner.
    """

    accepted: bool
    reason: str | None = None
    requests: list[Request] = field(default_factory=list)


@dataclass(frozen=True)
class HeldMap:
    """One robot's map exactly as the wire knows it (to persist and resume a stream).

    Attributes:
        robot_id: Whose map.
        epoch: The epoch the map was published in.
        version: Its version in that epoch.
        info: Metadata and lattice placement.
        cells: The cells (read-only).
        hash: ``map_hash(info, cells)``.
        stamp: The map's stamp.
        pose: The robot's last pose in it, if known.
    """

    robot_id: str
    epoch: int
    version: int
    info: GridInfo
    cells: CellArray
    hash: bytes
    stamp: float
    pose: Pose2 | None = None

    def intact(self) -> bool:
        """Whether the hash matches the cells and metadata (a file read back, say)."""
        return map_hash(self.info, self.cells) == self.hash


class MapReceiver:
    """The latest map and pose of one remote robot.

    Args:
        robot_id: The remote robot.
        request_interval: Do not repeat a repair request within this many seconds.
        retries: Times an unanswered repair request is asked again by :meth:`retry`
            (the gap doubles from ``2 request_interval`` up to :data:`RETRY_MAX_GAP`).
    """

    def __init__(self, robot_id: str, request_interval: float = 1.0, retries: int = 6
                 ) -> None:
        self.robot_id = robot_id
        self.request_interval = request_interval
        self.retries = retries
        #: The last request asked and not yet answered (mode, digest version, tiles).
        self._unanswered: tuple[RequestMode, int, np.ndarray | None] | None = None
        self._retry_at = float("inf")
        self._retry_gap = 0.0
        self._retried = 0
        self.epoch: int | None = None
        self.map_epoch: int | None = None
        self.version = 0
        self.synced = False
        self.info: GridInfo | None = None
        self.cells: CellArray | None = None
        self.hash = _NO_HASH
        self.stamp = 0.0
        self.pose: Pose2 | None = None
        self.pose_stamp = -float("inf")
        self._last_request = -float("inf")
        self._grid: tuple[tuple[object, object, float], OccupancyGrid] | None = None

    @property
    def map(self) -> OccupancyGrid | None:
        """The last good map (kept through rejections, gaps and sender restarts).

        Built once per map held (its cells are read-only): a status report of a large
        team reads every teammate's map and must not scan every grid each time."""
        if self.info is None or self.cells is None:
            return None
        key = (self.cells, self.info, self.stamp)
        if self._grid is not None and self._grid[0][0] is key[0] and \
                self._grid[0][1] is key[1] and self._grid[0][2] == key[2]:
            return self._grid[1]
        grid = OccupancyGrid(self.cells, self.info.resolution, self.info.origin,
                             stamp=self.stamp)
        self._grid = (key, grid)
        return grid

    def held(self) -> HeldMap | None:
        """The map held, as it was verified (``None`` before the first)."""
        if self.info is None or self.cells is None or self.map_epoch is None:
            return None
        return HeldMap(self.robot_id, self.map_epoch, self.version, self.info, self.cells,
                       self.hash, self.stamp, self.pose)

    def restore(self, held: HeldMap) -> None:
        """Start from a map held before (a restart): synced on its epoch and version."""
        cells = np.array(held.cells, dtype=np.int8)
        cells.setflags(write=False)
        self.epoch = self.map_epoch = held.epoch
        self.info, self.cells, self.hash = held.info, cells, held.hash
        self.version, self.synced, self.stamp = held.version, True, held.stamp
        self._set_pose(held.pose, held.stamp)

    def handle(self, msg: Message, now: float) -> Outcome:
        """Apply one verified message from this robot (replays already filtered)."""
        if self.epoch is None or msg.epoch > self.epoch:
            self.epoch, self.synced = msg.epoch, False  # the map held stays the base
            if self.cells is None:
                self.version = 0
        elif msg.epoch < self.epoch:
            return Outcome(False, "stale_epoch")
        body = msg.body
        try:
            if isinstance(body, Keyframe):
                return self._keyframe(msg, body)
            if isinstance(body, Delta):
                return self._delta(msg, body, now)
            if isinstance(body, Digest):
                return self._digest(msg, body, now)
            if isinstance(body, PoseUpdate):
                self._set_pose(body.pose, msg.stamp)
                return Outcome(True)
        except WireError as e:
            return Outcome(False, e.reason, self._ask(now, RequestMode.KEYFRAME))
        return Outcome(False, "not_for_us")

    # ------------------------------------------------------------------ kinds

    def _set_pose(self, pose: Pose2 | None, stamp: float) -> None:
        if pose is not None and stamp >= self.pose_stamp:
            self.pose, self.pose_stamp = pose, stamp

    def _commit(self, msg: Message, info: GridInfo, cells: CellArray, h: bytes,
                pose: Pose2 | None) -> Outcome:
        cells.setflags(write=False)
        self.info, self.cells, self.hash = info, cells, h
        self.version, self.synced, self.stamp = msg.version, True, msg.stamp
        self.map_epoch = msg.epoch
        self._set_pose(pose, msg.stamp)
        self._answered()
        return Outcome(True)

    def _answered(self) -> None:
        self._last_request = -float("inf")
        self._unanswered, self._retry_at = None, float("inf")

    def _keyframe(self, msg: Message, kf: Keyframe) -> Outcome:
        if self.synced and msg.version <= self.version:
            return Outcome(False, "stale")
        if map_hash(kf.info, kf.cells) != kf.map_hash:
            return Outcome(False, "bad_hash")
        return self._commit(msg, kf.info, np.array(kf.cells), kf.map_hash, kf.pose)

    def _delta(self, msg: Message, d: Delta, now: float) -> Outcome:
        if self.synced and msg.version <= self.version:
            return Outcome(False, "stale")
        if self.info is None or self.cells is None:
            return Outcome(False, "gap", self._ask(now, RequestMode.KEYFRAME))
        if d.base != self.version:
            return Outcome(False, "gap", self._ask(now, RequestMode.SINCE))
        info = d.info or self.info
        if info.placement.n_tiles != d.mask.shape[0] or info.tile != d.tiles.shape[-1]:
            return Outcome(False, "bad_field", self._ask(now, RequestMode.KEYFRAME))
        cells = apply_tiles(self.info, self.cells, info, d.mask, d.tiles,
                            xor=d.mode == DeltaMode.XOR)
        if map_hash(info, cells) != d.map_hash:
            # Not synced: a new epoch's delta from a base that only shares our number.
            reason = "bad_hash" if self.synced else "gap"
            return Outcome(False, reason, self._ask(now, RequestMode.KEYFRAME))
        if cells.size and (int(cells.min()) < -1 or int(cells.max()) > 100):
            # A key holder can sign a XOR that lands outside the cell range.
            return Outcome(False, "bad_cells", self._ask(now, RequestMode.KEYFRAME))
        return self._commit(msg, info, cells, d.map_hash, d.pose)

    def _digest(self, msg: Message, dg: Digest, now: float) -> Outcome:
        if self.synced and msg.version == self.version and dg.map_hash == self.hash:
            self._answered()
            return Outcome(True)
        if not self.synced and self.info is not None and dg.map_hash == self.hash \
                and dg.info == self.info:
            # A restarted teammate still has the map held: adopt it in the new epoch.
            self.version, self.synced, self.map_epoch = msg.version, True, msg.epoch
            self._answered()
            return Outcome(True)
        if self.synced and msg.version < self.version:
            return Outcome(False, "stale")
        info, cells = self.info, self.cells
        if dg.hash_bytes == 0:  # a summary: version and hash only; ask for what changed
            return Outcome(True, None, self._ask(now, RequestMode.SINCE))
        if (not self.synced or info is None or cells is None or info.anchor != dg.info.anchor
                or info.tile != dg.info.tile):
            return Outcome(True, None, self._ask(now, RequestMode.KEYFRAME))
        mine = tile_digest(dg.info, reframe(cells, info.placement, dg.info.placement),
                           dg.hash_bytes)
        differ = lattice_tiles(dg.info, mine != dg.hashes)
        return Outcome(True, None, self._ask(now, RequestMode.TILES, msg.version, differ))

    def retry(self, now: float) -> list[Request]:
        """The unanswered repair request again, when its (doubling) gap has passed.

        On a lossy link the request or its answer can be lost as well as the message
        whose loss caused it; without a retry the gap would wait for the owner's next
        digest. A request is answered by the map it asked for (or a digest saying we
        hold the owner's map); after :attr:`retries` tries it is dropped (the owner may
        be gone; its next digest asks anew).
        """
        if self._unanswered is None or now < self._retry_at:
            return []
        if self._retried >= self.retries:
            self._unanswered, self._retry_at = None, float("inf")
            return []
        self._retried += 1
        self._retry_gap = min(2 * self._retry_gap, RETRY_MAX_GAP)
        mode, digest_version, tiles = self._unanswered
        self._last_request = -float("inf")
        return self._ask(now, mode, digest_version, tiles, retry=True)

    def _ask(self, now: float, mode: RequestMode, digest_version: int = 0,
             tiles: np.ndarray | None = None, retry: bool = False) -> list[Request]:
        if now - self._last_request < self.request_interval or self.epoch is None:
            return []
        self._last_request = now
        if not retry:
            self._retried, self._retry_gap = 0, 2 * self.request_interval
        self._unanswered = (mode, digest_version, tiles)
        self._retry_at = now + self._retry_gap
        have = self.version if self.cells is not None else 0
        if have and not self.synced:
            mode = RequestMode.SINCE  # a new epoch: ask from the map held, by hash
        req = Request(self.robot_id, self.epoch, mode if have else RequestMode.KEYFRAME, have,
                      self.hash if have else _NO_HASH, digest_version)
        if tiles is not None and have:
            req.tiles = tiles.astype(np.int32)
        return [req]
