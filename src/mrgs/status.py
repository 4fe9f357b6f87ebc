"""What a robot reports about itself: ``status.json``, the status message, the dashboard feed.

One :class:`RobotStatus` per robot, serialised as JSON. The robot node writes it to
``<out>/status.json`` and answers (signed) queries for it on ``mrgs/<team>/<robot>/status``;
the dashboard and ``mrgs mission`` read it. Every field has a default so that older or newer
readers can parse what they understand (:meth:`RobotStatus.from_dict` ignores unknown keys).
"""

from __future__ import annotations

import json
import zlib
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

from mrgs.errors import DataError
from mrgs.geometry import Pose2

__all__ = [
    "CompleteStatus",
    "CompressionStatus",
    "FusionRecord",
    "PeerStatus",
    "RobotStatus",
    "SamplePoint",
    "parse_tag",
    "pose_dict",
    "version_tag",
]

SCHEMA_VERSION = 2
#: Entries kept in ``published`` and per robot in ``included_at``.
MAX_TAGS = 256


def version_tag(epoch: int, version: int) -> str:
    """``"<epoch>:<version>"``: a map version that stays unique across restarts."""
    return f"{epoch}:{version}"


def parse_tag(tag: str) -> tuple[int, int]:
    """``(epoch, version)`` of a :func:`version_tag` (a bare version: epoch 0).

    Epochs only grow (:func:`mrgs.wire.new_epoch`), so tuples compare in publication
    order.

    Raises:
        DataError: Not a version tag.
    """
    epoch, sep, version = tag.rpartition(":")
    try:
        return (int(epoch) if sep else 0, int(version))
    except ValueError:
        raise DataError(f"not a map version tag: {tag!r}") from None


def pose_dict(p: Pose2) -> dict[str, float]:
    """``{"x": .., "y": .., "theta": ..}``."""
    return {"x": p.x, "y": p.y, "theta": p.theta}


def pose_from_dict(d: Mapping[str, float]) -> Pose2:
    """The pose of a :func:`pose_dict`."""
    return Pose2(float(d["x"]), float(d["y"]), float(d["theta"]))


@dataclass
class PeerStatus:
    """What a robot knows of one teammate."""

    alive: bool = False
    mode: str = ""
    last_seen: float = 0.0          # wall-clock seconds (time.time()) of the last message
    map_version: int | None = None  # version of the teammate's map held here
    epoch: int | None = None
    bytes_received: int = 0         # from this teammate
    bytes_sent: int = 0             # to this teammate (replies, requests), where knowable
    messages: int = 0


@dataclass
class CompressionStatus:
    """Bytes of our own maps: raw cells, the seed's scheme (crop + LZ4), what we sent."""

    raw_bytes: int = 0
    seed_bytes: int = 0
    sent_bytes: int = 0


@dataclass
class FusionRecord:
    """One fusion decision of the merge tree."""

    left: list[str] = field(default_factory=list)
    right: list[str] = field(default_factory=list)
    accepted: bool = False
    acceptance: float = 0.0
    overlap: float = 0.0
    reason: str = ""
    source: str = "align"
    time: float = 0.0


@dataclass
class CompleteStatus:
    """The robot's complete map: who is placed where."""

    reference: str = ""
    version: int = 0
    placed: list[str] = field(default_factory=list)
    unplaced: list[str] = field(default_factory=list)
    transforms: dict[str, dict[str, float]] = field(default_factory=dict)  # robot map -> complete
    poses: dict[str, dict[str, float]] = field(default_factory=dict)       # base_link in complete
    pose_stamps: dict[str, float] = field(default_factory=dict)  # robot -> stamp of its pose
    width: int = 0
    height: int = 0
    resolution: float = 0.0
    origin: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    path: str = ""                  # YAML of the last written complete map, if any
    included: dict[str, int] = field(default_factory=dict)  # robot -> map version included
    included_epochs: dict[str, int] = field(default_factory=dict)  # robot -> its epoch
    footprint_radius: float = 0.0   # metres of the footprint filter (0: off)
    footprint_cleared: dict[str, int] = field(default_factory=dict)  # robot -> cells cleared


@dataclass
class SamplePoint:
    """One point of the byte-counter time series."""

    t: float = 0.0
    bytes_sent: int = 0
    bytes_received: int = 0


@dataclass
class RobotStatus:
    """Everything one robot reports."""

    robot: str = ""
    team: str = ""
    mode: str = "distributed"
    epoch: int = 0
    time: float = 0.0
    started: float = 0.0
    source_done: bool = False
    map_version: int | None = None
    map_held_back: bool = False              # the dam holds a newer map with changes
    pose: dict[str, float] | None = None     # own map -> base_link
    bytes_sent: int = 0
    bytes_received: int = 0
    messages_sent: int = 0
    messages_received: int = 0
    # bytes received from teammates per channel (map, digest, pose, req, status, ...)
    received_by_channel: dict[str, int] = field(default_factory=dict)
    # bytes sent per channel (map, pose, status, digest, repair, other; sums to bytes_sent)
    bytes_sent_by_channel: dict[str, int] = field(default_factory=dict)
    overhead_bytes: int = 0          # header and tag bytes of the messages sent
    pose_latency: list[float] = field(default_factory=list)  # teammates' poses: arrival - stamp
    rejected: dict[str, int] = field(default_factory=dict)
    peers: dict[str, PeerStatus] = field(default_factory=dict)
    compression: CompressionStatus = field(default_factory=CompressionStatus)
    fusion: list[FusionRecord] = field(default_factory=list)
    fusions_total: int = 0           # global alignments computed by the merge tree
    trackings_total: int = 0         # known transforms tracked (ICP + verification)
    complete: CompleteStatus | None = None
    versions_held: dict[str, int] = field(default_factory=dict)
    # own version tag (version_tag) -> wall time; the last MAX_TAGS
    published: dict[str, float] = field(default_factory=dict)
    # robot -> {version tag: wall time it first entered our complete map}; the last MAX_TAGS
    included_at: dict[str, dict[str, float]] = field(default_factory=dict)
    # inputs dropped before handling, by queue (bounded: see mrgs.node.ingress)
    dropped: dict[str, int] = field(default_factory=dict)
    history: list[SamplePoint] = field(default_factory=list)
    # global searches run here, trackings, and shared alignments received, accepted (their
    # check by tracking verified), rejected, waited for (mrgs.node.alignments)
    alignments: dict[str, int] = field(default_factory=dict)
    schema: int = SCHEMA_VERSION

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict."""
        return asdict(self)

    def to_json(self) -> str:
        """Compact JSON."""
        return json.dumps(self.to_dict(), separators=(",", ":"), allow_nan=False)

    @classmethod
    def from_dict(cls, doc: dict[str, Any]) -> RobotStatus:
        """Parse a dict, ignoring unknown keys.

        Raises:
            DataError: The document is not an object or a field has the wrong shape.
        """
        if not isinstance(doc, dict):
            raise DataError(f"robot status must be a JSON object, got {type(doc).__name__}")
        try:
            kw = _known(cls, doc)
            kw["peers"] = {k: PeerStatus(**_known(PeerStatus, v))
                           for k, v in dict(kw.get("peers", {})).items()}
            kw["compression"] = CompressionStatus(**_known(CompressionStatus,
                                                           kw.get("compression", {})))
            kw["fusion"] = [FusionRecord(**_known(FusionRecord, f)) for f in kw.get("fusion", [])]
            c = kw.get("complete")
            kw["complete"] = None if c is None else CompleteStatus(**_known(CompleteStatus, c))
            kw["history"] = [SamplePoint(**_known(SamplePoint, h)) for h in kw.get("history", [])]
            return cls(**kw)
        except (TypeError, AttributeError, ValueError) as exc:
            raise DataError(f"malformed robot status: {exc}") from exc

    def to_wire(self) -> bytes:
        """Compact JSON, zlib-compressed (what the status message carries)."""
        return zlib.compress(self.to_json().encode(), 6)

    @classmethod
    def from_json(cls, text: str | bytes) -> RobotStatus:
        """Parse JSON text, or the zlib-compressed JSON of :meth:`to_wire`.

        Raises:
            DataError: Not valid (compressed) JSON or not a status document.
        """
        try:
            if isinstance(text, bytes | bytearray) and text[:1] == b"\x78":
                text = _inflate(bytes(text))
            doc = json.loads(text)
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise DataError(f"robot status is not valid JSON: {exc}") from exc
        return cls.from_dict(doc)

    def write(self, path: Path) -> None:
        """Write atomically (temporary file + rename) so readers never see half a file."""
        tmp = path.with_suffix(path.suffix + ".tmp")
        tmp.write_text(json.dumps(self.to_dict(), indent=1, allow_nan=False))
        tmp.replace(path)

    @classmethod
    def read(cls, path: Path) -> RobotStatus:
        """Read ``status.json``.

        Raises:
            DataError: Missing or malformed.
        """
        try:
            text = path.read_text()
        except OSError as exc:
            raise DataError(f"cannot read robot status {path}: {exc}") from exc
        return cls.from_json(text)


MAX_STATUS_BYTES = 4 << 20


def _inflate(data: bytes) -> bytes:
    """zlib-decompress at most :data:`MAX_STATUS_BYTES` (a forged payload cannot blow up)."""
    d = zlib.decompressobj()
    try:
        out = d.decompress(data, MAX_STATUS_BYTES)
    except zlib.error as exc:
        raise DataError(f"robot status is not valid compressed JSON: {exc}") from exc
    if d.unconsumed_tail:
        raise DataError(f"robot status inflates beyond {MAX_STATUS_BYTES} bytes")
    return out


def _known(cls: type, doc: Any) -> dict[str, Any]:
    if not isinstance(doc, dict):
        raise TypeError(f"{cls.__name__} must be an object")
    names = {f.name for f in fields(cls)}
    return {k: v for k, v in doc.items() if k in names}
