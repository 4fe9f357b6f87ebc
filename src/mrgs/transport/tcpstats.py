"""Per-socket TCP byte counters from the kernel (``ss -tin``), summed across reconnections.

Zenoh's Python wheel has no per-link byte statistics, but each Zenoh TCP link is one
kernel socket whose ``tcp_info`` counts the payload bytes sent (retransmissions
included), acknowledged, received and retransmitted. :func:`read_sockets` reads them
for every established socket of this network namespace; :class:`LinkBytes` keeps a
running total per link owner (a Zenoh id) from repeated samples, so a link that closes
and reopens keeps the bytes it carried. Bytes moved after the last sample of a socket
that then closed are not seen (the totals are a lower bound by at most one period).
"""

from __future__ import annotations

import re
import shutil
import subprocess
import threading
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

__all__ = ["FIELDS", "LinkBytes", "SocketBytes", "normalize", "parse_ss", "read_sockets"]

#: The ``tcp_info`` counters kept, as ``ss`` names them.
FIELDS = ("bytes_sent", "bytes_received", "bytes_retrans")
_COUNTER = re.compile(r"\b(bytes_sent|bytes_received|bytes_retrans|bytes_acked):(\d+)")


@dataclass(frozen=True)
class SocketBytes:
    """One established TCP socket: its two ends and its counters so far."""

    local: str
    remote: str
    bytes_sent: int = 0
    bytes_received: int = 0
    bytes_retrans: int = 0


def normalize(address: str) -> str:
    """``host:port`` with brackets and an IPv4-mapped ``::ffff:`` prefix removed.

    Accepts Zenoh locators (``tcp/[::ffff:10.0.0.1]:7447``) and ``ss`` columns alike.
    """
    address = address.partition("/")[2] if "/" in address else address
    host, _, port = address.rpartition(":")
    host = host.strip("[]")
    if host.lower().startswith("::ffff:") and "." in host:
        host = host[7:]
    return f"{host}:{port}"


def parse_ss(text: str) -> list[SocketBytes]:
    """The sockets in ``ss -tinH state established`` output (a line of addresses,
    then an indented line of ``tcp_info`` fields)."""
    out: list[SocketBytes] = []
    ends: tuple[str, str] | None = None
    for line in text.splitlines():
        if not line.strip():
            continue
        if not line[0].isspace():
            cols = line.split()
            # Recv-Q Send-Q Local Peer [Process]; with a state filter there is no State.
            ends = (normalize(cols[2]), normalize(cols[3])) if len(cols) >= 4 else None
            continue
        if ends is None:
            continue
        counts = {k: int(v) for k, v in _COUNTER.findall(line)}
        out.append(SocketBytes(ends[0], ends[1], **{k: counts.get(k, 0) for k in FIELDS}))
        ends = None
    return out


def read_sockets() -> list[SocketBytes] | None:
    """Every established TCP socket of this namespace, or ``None`` without ``ss``."""
    ss = shutil.which("ss")
    if ss is None:
        return None
    try:
        done = subprocess.run([ss, "-tinH", "state", "established"], capture_output=True,
                              text=True, timeout=5, check=False)
    except (OSError, subprocess.TimeoutExpired):
        return None
    return parse_ss(done.stdout) if done.returncode == 0 else None


class LinkBytes:
    """Running per-owner totals of the bytes of the sockets that carry its links.

    Call :meth:`sample` with the current sockets and which owner each link
    ``(local, remote)`` belongs to; a socket's growth since its last sample is
    added to its owner. Thread-safe.
    """

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._last: dict[tuple[str, str], SocketBytes] = {}
        self._totals: dict[str, dict[str, int]] = {}

    def sample(self, sockets: Iterable[SocketBytes],
               owners: Mapping[tuple[str, str], str]) -> None:
        """Add each owned socket's growth since the previous sample."""
        with self._lock:
            seen: dict[tuple[str, str], SocketBytes] = {}
            for s in sockets:
                key = (s.local, s.remote)
                owner = owners.get(key)
                if owner is None:
                    continue
                seen[key] = s
                prev = self._last.get(key)
                total = self._totals.setdefault(owner, dict.fromkeys(FIELDS, 0))
                for f in FIELDS:
                    now, before = getattr(s, f), 0 if prev is None else getattr(prev, f)
                    # a smaller count is a new socket on the same ports
                    total[f] += now - before if now >= before else now
            self._last = seen

    def totals(self) -> dict[str, dict[str, int]]:
        """``{owner: {bytes_sent, bytes_received, bytes_retrans}}`` so far."""
        with self._lock:
            return {k: dict(v) for k, v in self._totals.items()}
