"""Waiting in tests: on a condition, with a deadline, never a fixed sleep."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable


def wait_until(pred: Callable[[], object], timeout: float, interval: float = 0.1) -> bool:
    """Whether ``pred()`` became true within ``timeout`` seconds (checked every
    ``interval``; true at once returns at once)."""
    deadline = time.monotonic() + timeout
    tick = threading.Event()
    while not pred():
        left = deadline - time.monotonic()
        if left <= 0:
            return bool(pred())
        tick.wait(min(interval, left))
    return True
