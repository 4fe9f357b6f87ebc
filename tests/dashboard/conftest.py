"""A real 3-robot corridor mission for the dashboard tests, from the seed's ISR bags.

:class:`CorridorMission` replays the three ISR GMapping runs
(``isr_small__isr_small_gmapping__{1,2,3}.bag``): at every step each robot takes its
next real map and pose, publishes it with the real wire :class:`~mrgs.wire.MapPublisher`
on an in-memory transport hub, receives its teammates' streams with real
:class:`~mrgs.wire.TeamMaps`, fuses what it holds with the real
:class:`~mrgs.complete.tree.MergeTree`, and publishes the :class:`~mrgs.status.RobotStatus` that
results (counters, compression figures, fusion decisions, complete-map transforms).
It stands in for the robot node, which is being written elsewhere; every figure is computed.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import pytest

from mrgs.codec import get_codec
from mrgs.complete.tree import MergeTree
from mrgs.io.bag import StampedMap, read_maps
from mrgs.status import (
    CompleteStatus,
    CompressionStatus,
    FusionRecord,
    PeerStatus,
    RobotStatus,
    pose_dict,
)
from mrgs.transport import MemoryHub, MemoryTransport, TeamKeys
from mrgs.wire import Endpoint, MapPublisher, StatusBody, TeamMaps, decode_message

TEAM = "corridor"
KEY = b"corridor-team-key-0123456789"
ROBOTS = ("r1", "r2", "r3")

_BAGS: dict[str, list[StampedMap]] = {}


def corridor_bags() -> dict[str, list[StampedMap]]:
    """The three corridor runs' maps (read once per test session)."""
    if not _BAGS:
        root = resources.files("mrgs") / "data" / "bags"
        for i, robot in enumerate(ROBOTS, start=1):
            with resources.as_file(root / f"isr_small__isr_small_gmapping__{i}.bag") as p:
                if not Path(p).exists():
                    pytest.skip(f"bundled bag {p} is missing")
                _BAGS[robot] = read_maps(p)
    return _BAGS


def status_key(robot: str) -> str:
    return f"mrgs/{TEAM}/{robot}/status"


@dataclass
class _Robot:
    name: str
    maps: list[StampedMap]
    transport: MemoryTransport
    publisher: MapPublisher
    team_maps: TeamMaps
    token: object
    index: int = -1
    sent: int = 0
    received: int = 0
    messages_sent: int = 0
    messages_received: int = 0
    raw: int = 0
    seed: int = 0
    wire: int = 0
    from_peer: dict[str, int] = field(default_factory=dict)
    alive: bool = True
    last_kind: str = ""


class CorridorMission:
    """Three robots replaying the corridor bags on a :class:`MemoryHub`.

    Args:
        stride: Bag maps to advance per step.
    """

    def __init__(self, stride: int = 5) -> None:
        bags = corridor_bags()
        self.hub = MemoryHub()
        self.team = TEAM
        self.key = KEY
        self._observers = 0
        self.keys = TeamKeys(TEAM)
        self.stride = stride
        self.step_no = 0
        self.tree = MergeTree()
        self.fusions: list[FusionRecord] = []
        self.lz4 = get_codec("lz4")
        self.robots: dict[str, _Robot] = {}
        for name in ROBOTS:
            t = self.hub.connect(name)
            ep = Endpoint(name, KEY)
            publisher = MapPublisher(ep)
            r = _Robot(name, bags[name], t, publisher, TeamMaps(ep, publisher),
                       t.declare_token(self.keys.alive(name)))
            t.subscribe(self.keys.all("map"), self._receiver(r))
            t.declare_queryable(self.keys.map_query(name), self._queryable(r))
            self.robots[name] = r

    def _receiver(self, r: _Robot):  # type: ignore[no-untyped-def]
        def on_sample(sample):  # type: ignore[no-untyped-def]
            src = sample.key.split("/")[2]
            if src == r.name or not r.alive:
                return
            r.team_maps.receive(sample.payload)
            r.received += len(sample.payload)
            r.messages_received += 1
            r.from_peer[src] = r.from_peer.get(src, 0) + len(sample.payload)
        return on_sample

    def _queryable(self, r: _Robot):  # type: ignore[no-untyped-def]
        def answer(query):  # type: ignore[no-untyped-def]
            return [(self.keys.map(r.name), m) for m in r.team_maps.receive(query.payload)]
        return answer

    def observer(self) -> MemoryTransport:
        """A new endpoint on the hub for a dashboard to listen on."""
        self._observers += 1
        return self.hub.connect(f"observer{self._observers}")

    def kill(self, name: str) -> None:
        """The robot crashes: its session closes, its token vanishes."""
        r = self.robots[name]
        r.alive = False
        r.transport.close()

    def forge(self) -> None:
        """An intruder without the team key sends a map: every robot must reject it."""
        intruder = self.hub.connect("intruder")
        fake = MapPublisher(Endpoint("r9", b"not-the-team-key-at-all"))
        grid = self.robots["r1"].maps[0].grid.crop()
        for payload in fake.publish(grid, 0.0):
            intruder.publish(self.keys.map("r9"), payload)
        intruder.close()

    def step(self, now: float) -> dict[str, RobotStatus]:
        """Advance every live robot by ``stride`` bag maps and publish their statuses."""
        self.step_no += 1
        live = [r for r in self.robots.values() if r.alive]
        for r in live:
            r.index = min(len(r.maps) - 1, r.index + self.stride) if r.index >= 0 else 0
            sm = r.maps[r.index]
            crop = sm.grid.crop()
            r.raw += sm.grid.data.size
            r.seed += len(self.lz4.encode(crop.data.tobytes(), crop.width))
            for payload in r.publisher.publish(crop, now, sm.pose):
                r.last_kind = decode_message(payload, KEY).kind.name.lower()
                r.transport.publish(self.keys.map(r.name), payload)
                r.sent += len(payload)
                r.wire += len(payload)
                r.messages_sent += 1
        before = len(self.tree.decisions)
        self.tree.update_many({r.name: r.maps[r.index].grid for r in live})
        for d in self.tree.decisions[before:]:
            self.fusions.append(FusionRecord(list(d.left), list(d.right), d.accepted,
                                             d.acceptance, d.overlap, d.reason, d.source,
                                             now))
        out = {}
        for r in live:
            st = self._status(r, now)
            sealed = r.publisher.endpoint.seal(st.map_version or 0, now,
                                               StatusBody(st.to_json().encode()))
            r.transport.publish(status_key(r.name), sealed)
            out[r.name] = st
        return out

    def _status(self, r: _Robot, now: float) -> RobotStatus:
        complete = self.tree.complete(reference=r.name)
        poses = {}
        for other, t in complete.transforms.items():
            pose = self.robots[other].maps[self.robots[other].index].pose
            if pose is not None:
                poses[other] = pose_dict(t @ pose)
        held = {k: v.version for k, v in r.team_maps.maps().items()}
        peers = {o.name: PeerStatus(alive=o.alive, mode="distributed",
                                    last_seen=now if o.alive else 0.0,
                                    map_version=held.get(o.name),
                                    bytes_received=r.from_peer.get(o.name, 0),
                                    messages=self.step_no)
                 for o in self.robots.values() if o.name != r.name}
        own = r.maps[r.index]
        return RobotStatus(
            robot=r.name, team=TEAM, mode="distributed", epoch=r.publisher.endpoint.epoch,
            time=now, started=now - self.step_no, map_version=r.publisher.version,
            pose=pose_dict(own.pose) if own.pose is not None else None,
            bytes_sent=r.sent, bytes_received=r.received, messages_sent=r.messages_sent,
            messages_received=r.messages_received, rejected=dict(r.team_maps.rejected),
            peers=peers, compression=CompressionStatus(r.raw, r.seed, r.wire),
            fusion=list(self.fusions[-20:]), fusions_total=self.tree.fusions_total,
            complete=CompleteStatus(
                reference=r.name, version=self.step_no, placed=sorted(complete.transforms),
                unplaced=list(complete.unplaced),
                transforms={k: pose_dict(v) for k, v in complete.transforms.items()},
                poses=poses, width=complete.grid.width, height=complete.grid.height,
                resolution=complete.grid.resolution, origin=list(complete.grid.origin),
                included={k: self.robots[k].publisher.version for k in complete.transforms}),
            versions_held=held,
        )

    def write_folders(self, root: Path, statuses: dict[str, RobotStatus]) -> None:
        """Write each robot's ``status.json`` (and its own map) as ``mrgs robot --out`` would."""
        from mrgs.io.mapfile import save_map

        for name, st in statuses.items():
            d = root / name
            (d / "maps").mkdir(parents=True, exist_ok=True)
            r = self.robots[name]
            save_map(r.maps[r.index].grid, d / "maps" / f"{name}.yaml")
            st.write(d / "status.json")


@pytest.fixture
def corridor() -> Iterator[CorridorMission]:
    """A fresh corridor mission (skips if the bundled bags are missing)."""
    mission = CorridorMission()
    yield mission
    for r in mission.robots.values():
        if r.alive:
            r.transport.close()
