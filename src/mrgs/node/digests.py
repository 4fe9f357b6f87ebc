"""When a robot sends a digest of its map: when one can help, rarely otherwise.

A digest lets a teammate notice what it missed (a lost delta, a partition) and ask for
exactly that. It helps

* shortly after the map changed (``quiet`` seconds after the last publication of a
  burst of changes): a summary (version and hash, tens of bytes) lets a teammate
  that lost the last delta ask for the changes since its version. The summary is
  repeated with a growing gap (``4 quiet``, ``16 quiet``, ... while the gap is under
  ``rare``), so that on a lossy link the loss of the last delta *and* of the summary
  costs seconds, not a ``rare`` period (the teammate's repair request is retried by
  the teammate itself, :meth:`mrgs.wire.receiver.MapReceiver.retry`): at loss ``p``
  per message, ``k`` repeats leave the last version unknown with probability about
  ``p^(k+1)``, for tens of bytes per repeat;
* when a teammate comes back from a partition (or restarts): a full digest (per-tile
  hashes), so a teammate holding an older version its owner no longer keeps asks for
  the differing tiles only (a new teammate asks for a keyframe itself);
* after a restart that read the map back: a full digest at once;
* otherwise, once every ``rare`` seconds (a summary), for a loss nothing else revealed.

:class:`DigestSchedule` is a pure state machine; the node asks :meth:`due` each turn.
"""

from __future__ import annotations

import math
from enum import Enum

__all__ = ["DigestKind", "DigestSchedule"]


class DigestKind(Enum):
    """Which digest to send."""

    SUMMARY = "summary"
    FULL = "full"


class DigestSchedule:
    """Digest timing (see the module docstring); times are monotonic seconds.

    Args:
        quiet: Seconds after the last map change before the summary.
        rare: Seconds between two digests when nothing happens (0: never).
        join_delay: Seconds after a join before the full digest (lets the joiner's
            subscriptions settle).
    """

    def __init__(self, quiet: float = 2.0, rare: float = 60.0, join_delay: float = 1.0
                 ) -> None:
        self.quiet = quiet
        self.rare = rare
        self.join_delay = join_delay
        self._last = -math.inf
        self._summary_at: float | None = None
        self._gap = quiet
        self._full_at: float | None = None

    def changed(self, now: float) -> None:
        """The map was published at ``now``: a summary is due ``quiet`` s after the burst."""
        self._summary_at = now + self.quiet
        self._gap = self.quiet
        self._last = now  # the map message itself tells teammates the new version

    def joined(self, now: float) -> None:
        """A teammate joined (or came back) at ``now``: a full digest is due soon."""
        if self._full_at is None:
            self._full_at = now + self.join_delay

    def resumed(self) -> None:
        """The map was read back after a restart: a full digest at once, so teammates
        holding it confirm it (by hash) without a transfer."""
        self._full_at = -math.inf

    def due(self, now: float, have_map: bool) -> DigestKind | None:
        """The digest to send now, or ``None``; marks it sent."""
        if not have_map:
            return None
        if self._last == -math.inf:
            self._last = now  # the rare digest counts from the first map held
        if self._full_at is not None and now >= self._full_at:
            self._full_at = self._summary_at = None
            self._last = now
            return DigestKind.FULL
        if self._summary_at is not None and now >= self._summary_at:
            self._gap *= 4
            repeat = self.rare == 0 or self._gap < self.rare
            self._summary_at = now + self._gap if repeat and self._gap > 0 else None
            self._last = now
            return DigestKind.SUMMARY
        if self.rare and now - self._last >= self.rare:
            self._last = now
            return DigestKind.SUMMARY
        return None
