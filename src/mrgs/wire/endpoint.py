"""One robot's identity on the wire: id, team key, epoch and its sequence counter.

Receivers reject a lower epoch than the one they hold for good (a replayed old run), so
a restarted robot must get a larger epoch even if its clock was set back (no RTC, not
yet NTP-synced). An epoch is ``counter << 24 | random``: the counter is one more than
the last one persisted in the robot's state folder, and at least the clock's whole
seconds (so a robot that lost its state folder but has a good clock still moves up); the
random low bits keep two runs that picked the same counter apart.
"""

from __future__ import annotations

import logging
import os
import secrets
import time
from collections.abc import Callable
from pathlib import Path

from mrgs.wire.message import (
    DEFAULT_LIMITS,
    Body,
    Limits,
    Message,
    Verified,
    check_key,
    check_robot_id,
    decode_message,
    decode_verified,
    encode_message,
    verify_message,
)

__all__ = ["EPOCH_FILE", "Endpoint", "new_epoch"]

log = logging.getLogger(__name__)

_U64 = (1 << 64) - 1
_RANDOM_BITS = 24
_COUNTER_MAX = (1 << (64 - _RANDOM_BITS)) - 1
#: The file in a state folder that holds the last epoch counter.
EPOCH_FILE = "epoch"


def _last_counter(path: Path) -> int:
    try:
        text = path.read_text().strip()
    except FileNotFoundError:
        return -1
    except OSError as exc:
        log.warning("cannot read the epoch counter %s (%s): the clock decides", path, exc)
        return -1
    if not text.isdigit():
        log.warning("epoch counter %s is not a number (%r): the clock decides", path, text[:20])
        return -1
    return int(text)


def new_epoch(state: Path | None = None, clock: Callable[[], float] = time.time,
              random_bits: Callable[[int], int] = secrets.randbits) -> int:
    """A fresh epoch, larger than every epoch an earlier run with ``state`` took.

    Args:
        state: The robot's state folder (created if missing). ``None``: no memory of
            earlier runs, so only the clock orders them.
        clock: Wall clock in seconds (injectable for tests; may be wrong or set back).
        random_bits: Source of the low random bits.
    """
    now = max(0, int(clock()))
    path = None if state is None else state / EPOCH_FILE
    last = -1 if path is None else _last_counter(path)
    counter = min(_COUNTER_MAX, max(last + 1, now))
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(".tmp")
        with tmp.open("w") as f:
            f.write(f"{counter}\n")
            f.flush()
            os.fsync(f.fileno())
        tmp.replace(path)
    return (counter << _RANDOM_BITS) | random_bits(_RANDOM_BITS)


class Endpoint:
    """Seals this robot's outgoing messages and opens everybody's incoming ones.

    One ``Endpoint`` per robot process: its sequence number grows with every
    message sealed, whatever the kind, so receivers can reject replays.

    Args:
        robot_id: 1..64 characters of ``[A-Za-z0-9._:-]``.
        key: The team key (at least 16 bytes).
        epoch: This run's epoch (default :func:`new_epoch` without a state folder).
        limits: Bounds for decoding.
    """

    def __init__(self, robot_id: str, key: bytes, epoch: int | None = None,
                 limits: Limits = DEFAULT_LIMITS) -> None:
        check_robot_id(robot_id)
        self.robot_id = robot_id
        self._key = check_key(key)
        self.epoch = new_epoch() if epoch is None else int(epoch) & _U64
        self.limits = limits
        self.seq = 0

    def seal(self, version: int, stamp: float, body: Body, reply: bool = False) -> bytes:
        """Encode and sign ``body`` as this robot's next message."""
        self.seq += 1
        msg = Message(self.robot_id, self.epoch, self.seq, version, float(stamp), body, reply)
        return encode_message(msg, self._key)

    def verify(self, data: bytes) -> Verified:
        """Check a message's signature only (cheap: no body decoding).

        Raises:
            WireError: See :func:`~mrgs.wire.message.verify_message`.
        """
        return verify_message(data, self._key, self.limits)

    def open_verified(self, v: Verified) -> Message:
        """The message of a :meth:`verify` result, its body decoded and validated.

        Raises:
            WireError: See :func:`~mrgs.wire.message.decode_verified`.
        """
        return decode_verified(v, self.limits)

    def open(self, data: bytes) -> Message:
        """Decode and verify a message from any teammate.

        Raises:
            WireError: See :func:`~mrgs.wire.message.decode_message`.
        """
        return decode_message(data, self._key, self.limits)
