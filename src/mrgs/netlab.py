"""Test hosts as Linux network namespaces: veth pairs on bridges, loss, rate, partitions.

A :class:`NetLab` builds robot hosts on its own private segments and tears everything
down on exit, also on a test failure or ``KeyboardInterrupt``::

    with NetLab() as lab:
        lab.add_segment("lan")
        a = lab.add_host("a", ["lan"]); b = lab.add_host("b", ["lan"])
        proc = lab.run("a", ["python3", "-c", "..."])
        lab.set_loss("b", 30); lab.set_rate("b", "1mbit"); lab.partition("b"); lab.heal("b")

Layout: every lab has one *switch* namespace holding a Linux bridge per segment;
every host is a namespace whose ``ethK`` interface is a veth pair with its other end
on the bridge of its K-th segment. Segment ``k`` is the subnet ``10.77.k.0/24`` and a
host's address on it is ``.(index + 1)``. Nothing is created in the root namespace
and only the lab's own addresses are ever used. Hosts on two segments (a chain
``A-B-C`` with segments ``ab`` and ``bc``) do not forward IP between them, so A and
C have no direct path: whatever reaches C from A was relayed by B's application.

Names are ``mrgsnl-<pid>-<tag>-<name>``: unique per run, and :func:`cleanup_stale`
removes the namespaces of labs whose process is dead (an aborted run).

Faults:
    ``set_loss`` drops packets at random with nftables on TCP and UDP (egress,
    ingress or both), on the wire rather than in the host's own stack. Over TCP
    (which Zenoh uses by default) a drop is not a lost message but a retransmission:
    latency and throughput suffer (RTO back-off), and if keep-alives stall longer
    than the Zenoh lease the session closes and is re-opened. ``set_rate`` shapes
    both directions of a host link with ``tc tbf``.
    ``partition`` sets the host's links down; ``heal`` sets them up again.
    ``netem`` is not needed (nor available).
"""

from __future__ import annotations

import atexit
import contextlib
import json
import logging
import os
import re
import shutil
import signal
import subprocess
import uuid
import weakref
from collections.abc import Sequence
from dataclasses import dataclass, field
from types import TracebackType
from typing import Any, Literal, Self

from mrgs.errors import ConfigError, NetLabError

__all__ = [
    "PREFIX",
    "Host",
    "NetLab",
    "NetLabError",
    "cleanup_stale",
    "netlab_unavailable",
]

log = logging.getLogger(__name__)

#: Prefix of every namespace a lab creates.
PREFIX = "mrgsnl"
SUBNET = "10.77"
_NAME = re.compile(r"[a-z][a-z0-9]{0,7}")
_RATE = re.compile(r"\d+(\.\d+)?(bit|kbit|mbit|gbit|bps|kbps|mbps)")
_NFT_TABLE = "mrgslab"


def _ip(*args: str, check: bool = True) -> subprocess.CompletedProcess[str]:
    result = subprocess.run(["ip", *args], capture_output=True, text=True, check=False)
    if check and result.returncode != 0:
        raise NetLabError(f"ip {' '.join(args)} failed: {result.stderr.strip()}")
    return result


def _in_ns(ns: str, argv: Sequence[str], *, check: bool = True, stdin: str | None = None
           ) -> subprocess.CompletedProcess[str]:
    result = subprocess.run(["ip", "netns", "exec", ns, *argv], capture_output=True,
                            text=True, check=False, input=stdin)
    if check and result.returncode != 0:
        raise NetLabError(f"in {ns}: {' '.join(argv)} failed: {result.stderr.strip()}")
    return result


def netlab_unavailable() -> str | None:
    """Why no lab can be built here (not root, no ``ip``/``nft``/``tc``...), or ``None``."""
    if os.geteuid() != 0:
        return "network-namespace lab needs root"
    for tool in ("ip", "nft", "tc"):
        if shutil.which(tool) is None:
            return f"network-namespace lab needs the {tool!r} command (scripts/setup-system.sh)"
    probe = f"{PREFIX}-{os.getpid()}-probe{uuid.uuid4().hex[:4]}"
    made = _ip("netns", "add", probe, check=False)
    if made.returncode != 0:
        return f"ip netns add failed: {made.stderr.strip()}"
    try:
        ok = _in_ns(probe, ["nft", "list", "tables"], check=False)
        if ok.returncode != 0:
            return f"nftables unusable in a namespace: {ok.stderr.strip()}"
    finally:
        _ip("netns", "del", probe, check=False)
    return None


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _namespaces() -> list[str]:
    out = _ip("netns", "list", check=False).stdout
    return [line.split()[0] for line in out.splitlines() if line.strip()]


def _kill_ns_processes(ns: str) -> None:
    """SIGKILL the processes still inside ``ns`` (started by the lab that owns it)."""
    pids = _ip("netns", "pids", ns, check=False).stdout.split()
    for pid in pids:
        with contextlib.suppress(ProcessLookupError, ValueError):
            os.kill(int(pid), signal.SIGKILL)


def cleanup_stale(prefix: str = PREFIX) -> list[str]:
    """Delete namespaces ``<prefix>-<pid>-...`` whose creating process is dead.

    Returns:
        The names removed.
    """
    removed = []
    for ns in _namespaces():
        parts = ns.split("-")
        if len(parts) < 3 or parts[0] != prefix or not parts[1].isdigit():
            continue
        if _pid_alive(int(parts[1])):
            continue
        _kill_ns_processes(ns)
        _ip("netns", "del", ns, check=False)
        removed.append(ns)
    return removed


@dataclass
class Host:
    """One robot host: a namespace with an address on each of its segments."""

    name: str
    netns: str
    segments: list[str]
    addresses: list[str] = field(default_factory=list)

    @property
    def address(self) -> str:
        """The host's address on its first segment."""
        return self.addresses[0]

    def endpoint(self, port: int, segment: int = 0, proto: str = "tcp") -> str:
        """A Zenoh endpoint ``proto/addr:port`` on the host's ``segment``-th link."""
        return f"{proto}/{self.addresses[segment]}:{port}"


_LIVE_LABS: weakref.WeakSet[NetLab] = weakref.WeakSet()


@atexit.register
def _close_live_labs() -> None:
    for lab in list(_LIVE_LABS):
        lab.close()


class NetLab:
    """A set of namespaces built for one test; use it as a context manager.

    Args:
        prefix: Namespace-name prefix (keep the default so :func:`cleanup_stale` finds them).

    Raises:
        NetLabError: the machine cannot host a lab (see :func:`netlab_unavailable`).
    """

    def __init__(self, prefix: str = PREFIX) -> None:
        reason = netlab_unavailable()
        if reason is not None:
            raise NetLabError(reason)
        cleanup_stale(prefix)
        self.tag = f"{prefix}-{os.getpid()}-{uuid.uuid4().hex[:6]}"
        self.hosts: dict[str, Host] = {}
        self.segments: list[str] = []
        self._processes: list[subprocess.Popen[Any]] = []
        self._created: list[str] = []
        self._closed = False
        self._switch = f"{self.tag}-sw"
        self._make_ns(self._switch)
        _LIVE_LABS.add(self)

    def _make_ns(self, ns: str) -> None:
        _ip("netns", "add", ns)
        self._created.append(ns)
        _ip("-n", ns, "link", "set", "lo", "up")

    def add_segment(self, name: str) -> int:
        """A new broadcast segment (a bridge); returns its index ``k`` (subnet 10.77.k.0/24)."""
        if not _NAME.fullmatch(name):
            raise ConfigError(f"netlab segment name {name!r}: use 1-8 of a-z 0-9, a letter first")
        if name in self.segments:
            raise ConfigError(f"netlab segment {name!r} exists already")
        if len(self.segments) >= 250:
            raise ConfigError("netlab supports at most 250 segments")
        _ip("-n", self._switch, "link", "add", f"br-{name}", "type", "bridge")
        _ip("-n", self._switch, "link", "set", f"br-{name}", "up")
        self.segments.append(name)
        return len(self.segments) - 1

    def add_host(self, name: str, segments: Sequence[str]) -> Host:
        """A new host attached to the named segments (``eth0``, ``eth1``... in that order)."""
        if not _NAME.fullmatch(name):
            raise ConfigError(f"netlab host name {name!r}: use 1-8 of a-z 0-9, a letter first")
        if name in self.hosts:
            raise ConfigError(f"netlab host {name!r} exists already")
        if not segments:
            raise ConfigError(f"netlab host {name!r} needs at least one segment")
        index = len(self.hosts) + 1
        if index > 250:
            raise ConfigError("netlab supports at most 250 hosts")
        host = Host(name, f"{self.tag}-{name}", list(segments))
        self._make_ns(host.netns)
        _in_ns(host.netns, ["sysctl", "-q", "-w", "net.ipv4.ip_forward=0"], check=False)
        for k, segment in enumerate(segments):
            if segment not in self.segments:
                raise ConfigError(f"netlab host {name!r}: unknown segment {segment!r}")
            seg = self.segments.index(segment)
            dev, peer = f"eth{k}", f"{name}-{k}"
            _ip("-n", host.netns, "link", "add", dev, "type", "veth",
                "peer", "name", peer, "netns", self._switch)
            _ip("-n", self._switch, "link", "set", peer, "master", f"br-{segment}")
            _ip("-n", self._switch, "link", "set", peer, "up")
            address = f"{SUBNET}.{seg}.{index}"
            _ip("-n", host.netns, "addr", "add", f"{address}/24", "dev", dev)
            _ip("-n", host.netns, "link", "set", dev, "up")
            host.addresses.append(address)
        self.hosts[name] = host
        return host

    @classmethod
    def star(cls, names: Sequence[str]) -> NetLab:
        """A lab with every named host on one segment ``lan``."""
        lab = cls()
        try:
            lab.add_segment("lan")
            for name in names:
                lab.add_host(name, ["lan"])
        except BaseException:
            lab.close()
            raise
        return lab

    @classmethod
    def chain(cls, names: Sequence[str]) -> NetLab:
        """A line ``names[0] - names[1] - ...``: neighbours share a segment, no one else does."""
        if len(names) < 2:
            raise ConfigError("a netlab chain needs at least two hosts")
        lab = cls()
        try:
            links = [f"s{i}" for i in range(len(names) - 1)]
            for link in links:
                lab.add_segment(link)
            for i, name in enumerate(names):
                lab.add_host(name, [s for s in (links[i - 1] if i else None,
                                                links[i] if i < len(links) else None) if s])
        except BaseException:
            lab.close()
            raise
        return lab

    def host(self, name: str) -> Host:
        """The host called ``name``."""
        try:
            return self.hosts[name]
        except KeyError:
            raise ConfigError(
                f"netlab has no host {name!r} (hosts: {sorted(self.hosts)})") from None

    def run(self, host: str, argv: Sequence[str], **popen: Any) -> subprocess.Popen[Any]:
        """Start ``argv`` inside ``host``'s namespace; the lab kills it at teardown."""
        netns = self.host(host).netns
        process: subprocess.Popen[Any] = subprocess.Popen(
            ["ip", "netns", "exec", netns, *argv], **popen)
        self._processes.append(process)
        return process

    def exec(self, host: str, argv: Sequence[str]) -> subprocess.CompletedProcess[str]:
        """Run ``argv`` in ``host`` to completion and return its result (no check)."""
        return _in_ns(self.host(host).netns, argv, check=False)

    def _devices(self, host: Host, segment: str | None = None) -> list[str]:
        """The host's interfaces, or only the one on ``segment``."""
        if segment is None:
            return [f"eth{k}" for k in range(len(host.segments))]
        if segment not in host.segments:
            raise ConfigError(f"netlab host {host.name!r} is not on segment {segment!r} "
                              f"(its segments: {host.segments})")
        return [f"eth{host.segments.index(segment)}"]

    def device(self, host: str, segment: str) -> str:
        """The name of ``host``'s interface on ``segment`` (inside its namespace)."""
        return self._devices(self.host(host), segment)[0]

    def link_bytes(self, host: str, segment: str) -> dict[str, int]:
        """``host``'s interface counters on ``segment``: ``tx_bytes``, ``rx_bytes``,
        ``tx_packets``, ``rx_packets`` (every frame on the wire, headers included)."""
        h = self.host(host)
        dev = self.device(host, segment)
        out = _ip("-n", h.netns, "-s", "-j", "link", "show", "dev", dev).stdout
        stats = json.loads(out)[0]["stats64"]
        return {"tx_bytes": int(stats["tx"]["bytes"]), "rx_bytes": int(stats["rx"]["bytes"]),
                "tx_packets": int(stats["tx"]["packets"]),
                "rx_packets": int(stats["rx"]["packets"])}

    def set_loss(self, host: str, percent: float,
                 direction: Literal["egress", "ingress", "both"] = "egress",
                 segment: str | None = None) -> None:
        """Drop ``percent`` % of the host's TCP and UDP packets at random (0 removes the rule).

        ``segment`` limits the drops to the host's link on that segment (all its links
        by default).

        Drops happen "on the wire" (nftables ``netdev`` ingress hooks: on the switch
        side of the host's links for egress, on the host's interfaces for ingress), so
        the sending application sees no error, as on a lossy radio link.
        """
        if not 0 <= percent <= 100:
            raise ConfigError(f"netlab loss must be in [0, 100] %, got {percent}")
        if direction not in ("egress", "ingress", "both"):
            raise ConfigError(f"netlab loss direction {direction!r}: egress, ingress or both")
        h = self.host(host)
        table = f"{_NFT_TABLE}_{h.name}"
        sides = {"egress": [(self._switch, True)], "ingress": [(h.netns, False)],
                 "both": [(self._switch, True), (h.netns, False)]}
        for ns in (self._switch, h.netns):
            _in_ns(ns, ["nft", "delete", "table", "netdev", table], check=False)
        if percent == 0:
            return
        threshold = round(percent)
        for ns, switch_side in sides[direction]:
            lines = [f"table netdev {table} {{"]
            for dev in self._devices(h, segment):
                k = int(dev[3:])
                device = f"{h.name}-{k}" if switch_side else dev
                lines += [
                    f"  chain loss{k} {{",
                    f'    type filter hook ingress device "{device}" priority 0; policy accept;',
                    f"    meta l4proto {{ tcp, udp }} numgen random mod 100 < {threshold} drop",
                    "  }",
                ]
            lines.append("}")
            _in_ns(ns, ["nft", "-f", "-"], stdin="\n".join(lines) + "\n")

    def loss_rules(self, host: str) -> str:
        """The nftables rules currently dropping the host's packets (both sides)."""
        h = self.host(host)
        table = f"{_NFT_TABLE}_{h.name}"
        return "".join(_in_ns(ns, ["nft", "list", "table", "netdev", table], check=False).stdout
                       for ns in (self._switch, h.netns))

    def set_rate(self, host: str, rate: str | None, *, burst: str = "32kbit",
                 latency: str = "400ms", segment: str | None = None) -> None:
        """Shape both directions of the host's links (or only its link on ``segment``) to
        ``rate`` (``"1mbit"``); ``None`` clears."""
        if rate is not None and not _RATE.fullmatch(rate):
            raise ConfigError(f"netlab rate {rate!r}: use tc syntax such as 1mbit or 500kbit")
        h = self.host(host)
        for dev in self._devices(h, segment):
            k = int(dev[3:])
            for ns, name in ((h.netns, dev), (self._switch, f"{h.name}-{k}")):
                _in_ns(ns, ["tc", "qdisc", "del", "dev", name, "root"], check=False)
                if rate is not None:
                    _in_ns(ns, ["tc", "qdisc", "add", "dev", name, "root", "tbf", "rate", rate,
                                "burst", burst, "latency", latency])

    def partition(self, host: str, segment: str | None = None) -> None:
        """Cut every link of ``host``, or only its link on ``segment`` (interfaces down)."""
        h = self.host(host)
        for dev in self._devices(h, segment):
            _ip("-n", h.netns, "link", "set", dev, "down")

    def heal(self, host: str, segment: str | None = None) -> None:
        """Bring ``host``'s links (or its link on ``segment``) back up after
        :meth:`partition`."""
        h = self.host(host)
        for dev in self._devices(h, segment):
            _ip("-n", h.netns, "link", "set", dev, "up")

    def close(self) -> None:
        """Kill the lab's processes and delete its namespaces; idempotent."""
        if self._closed:
            return
        self._closed = True
        for process in self._processes:
            if process.poll() is None:
                process.terminate()
        for process in self._processes:
            try:
                process.wait(3)
            except subprocess.TimeoutExpired:
                process.kill()
                with contextlib.suppress(subprocess.TimeoutExpired):
                    process.wait(3)
        for ns in reversed(self._created):
            _kill_ns_processes(ns)
            result = _ip("netns", "del", ns, check=False)
            if result.returncode != 0:
                log.warning("netlab: cannot delete %s: %s", ns, result.stderr.strip())
        _LIVE_LABS.discard(self)

    def __enter__(self) -> Self:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()
