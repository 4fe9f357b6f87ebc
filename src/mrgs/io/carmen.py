"""CARMEN laser logs: ``FLASER``, ``ROBOTLASER1``, ``ODOM`` and ``PARAM`` messages.

Reads plain, ``.gz`` and ``.bz2`` logs (raw ``*.clf`` logs, GMapping-corrected
``*-corrected.log`` files and the g2o + ``ROBOTLASER1`` Killian Court file) into
vectorised arrays. ``NEFF``, ``SYNC``, ``RLASER``, ``TRUEPOS``, ``VERTEX_SE2``,
``EDGE_SE2`` and comment lines are skipped; any other message is an error.

Beam geometry (``FLASER`` has no angle fields): beam ``i`` points at
``-pi/2 + i * res`` in the laser frame, with ``res = 1 deg`` for 180/181 beams and
``0.5 deg`` for 360/361 beams (another count needs ``laser_*_resolution`` in a
``PARAM`` line). ``ROBOTLASER1`` carries its own start angle, resolution and
maximum range.

No return: a reading at or beyond the laser's saturation value carries no hit.
For ``ROBOTLASER1`` that value is the line's ``max_range`` field. For ``FLASER``
it is found in the data: the readings within ``SATURATION_BAND`` metres of the
log's largest reading are saturated (no return) when there are at least
``SATURATION_MIN_COUNT`` of them, ``SATURATION_RATIO`` times more than in the
metre of readings just below the band, and fewer than half of all readings. That
is the spike at the top of the range that SICK lasers write at 81.83 / 81.91 m
(ACES: 50.0 m, Killian-style logs: 51.1 m, Orebro: 32.767 m). When a log has
no such spike, the ``robot_front_laser_max`` ``PARAM`` (if any) is used, else
every reading is a return. ``read_log(..., max_range=R)`` overrides all of this.

Public API::

    log = read_log(path)            # CarmenLog: .scans, .odometry, .params, .path
    scans = read_scans(path)        # just the Scans
    scans.ranges, scans.angles      # (N, B) float64, NaN-padded past each beam count
    scans.poses, scans.odom         # (N, 3) laser pose in the world / odometry pose
    scans.max_range                 # (N,) no-return threshold of each scan
    scans.returns()                 # (N, B) bool: real hits
    scans[10:20], scans.transformed(T), scans.endpoints()
"""

from __future__ import annotations

import bz2
import gzip
import math
import zlib
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import numpy.typing as npt

from mrgs.errors import LogError
from mrgs.geometry import FloatArray, Pose2

__all__ = [
    "SATURATION_BAND",
    "SATURATION_MIN_COUNT",
    "SATURATION_RATIO",
    "CarmenLog",
    "Odometry",
    "Scans",
    "flaser_angles",
    "read_log",
    "read_scans",
]

#: Readings within this many metres of the log's largest reading are saturated.
SATURATION_BAND = 0.2
#: Fewest readings in the band for it to be a saturation spike.
SATURATION_MIN_COUNT = 3
#: The band must hold this many times more readings than the metre just below it.
SATURATION_RATIO = 5.0

_SKIPPED = frozenset({"NEFF", "SYNC", "RLASER", "TRUEPOS", "VERTEX_SE2", "EDGE_SE2",
                      "VERTEX_XY", "EDGE_SE2_XY", "FIX", "NMEA-GGA", "NMEA-RMC"})
_FLASER_EXTRA = 11      # FLASER n [r...] x y th ox oy oth ts host ts
_ROBOTLASER_EXTRA = 24  # header (9) + n_rem (1) + tail (14)
_ODOM_FIELDS = 10       # ODOM x y th tv rv acc ts host ts

IntArray = npt.NDArray[np.int64]
BoolArray = npt.NDArray[np.bool_]


def flaser_angles(n: int, resolution_deg: float | None = None) -> FloatArray:
    """Beam angles (rad, laser frame) of an ``n``-beam ``FLASER`` scan.

    Args:
        n: Number of beams.
        resolution_deg: Angular resolution from a ``PARAM`` line, used for counts
            other than 180/181/360/361.

    Raises:
        ValueError: ``n`` is not a known count and no resolution was given.
    """
    if n in (180, 181):
        res = math.pi / 180.0
    elif n in (360, 361):
        res = math.pi / 360.0
    elif resolution_deg is not None and resolution_deg > 0:
        res = math.radians(resolution_deg)
    else:
        raise ValueError(f"FLASER with {n} beams: unknown resolution (only 180/181/360/361 "
                         "are known without a laser_*_resolution PARAM)")
    out: FloatArray = -math.pi / 2.0 + res * np.arange(n, dtype=np.float64)
    return out


@dataclass(frozen=True, eq=False)
class Scans:
    """A batch of laser scans with their poses, stored as ``(N, ...)`` arrays.

    Attributes:
        stamps: ``(N,)`` ipc timestamps (s).
        poses: ``(N, 3)`` laser pose ``(x, y, theta)`` in the world frame.
        odom: ``(N, 3)`` odometry pose of each scan (raw odometry frame).
        ranges: ``(N, B)`` readings in metres, NaN past each scan's beam count.
        angles: ``(N, B)`` beam angles in the laser frame (rad), NaN where ``ranges`` is.
        max_range: ``(N,)`` no-return threshold: readings ``>=`` it are no return.
    """

    stamps: FloatArray
    poses: FloatArray
    odom: FloatArray
    ranges: FloatArray
    angles: FloatArray
    max_range: FloatArray

    def __post_init__(self) -> None:
        n = self.stamps.shape[0]
        shapes = {
            "stamps": (self.stamps.shape, (n,)),
            "poses": (self.poses.shape, (n, 3)),
            "odom": (self.odom.shape, (n, 3)),
            "angles": (self.angles.shape, self.ranges.shape),
            "max_range": (self.max_range.shape, (n,)),
        }
        for name, (got, want) in shapes.items():
            if got != want:
                raise LogError(f"Scans.{name} has shape {got}, expected {want}")
        if self.ranges.ndim != 2 or self.ranges.shape[0] != n:
            raise LogError(f"Scans.ranges has shape {self.ranges.shape}, expected ({n}, B)")

    @classmethod
    def empty(cls, beams: int = 0) -> Scans:
        """A batch with no scans."""
        z = np.zeros((0,), np.float64)
        return cls(z, np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((0, beams)),
                   np.zeros((0, beams)), z.copy())

    @classmethod
    def concat(cls, parts: Sequence[Scans]) -> Scans:
        """Concatenate batches (beam columns are NaN-padded to the widest)."""
        if not parts:
            return cls.empty()
        width = max(p.ranges.shape[1] for p in parts)

        def pad(a: FloatArray) -> FloatArray:
            return np.pad(a, ((0, 0), (0, width - a.shape[1])), constant_values=np.nan)

        return cls(
            np.concatenate([p.stamps for p in parts]),
            np.concatenate([p.poses for p in parts]),
            np.concatenate([p.odom for p in parts]),
            np.concatenate([pad(p.ranges) for p in parts]),
            np.concatenate([pad(p.angles) for p in parts]),
            np.concatenate([p.max_range for p in parts]),
        )

    def __len__(self) -> int:
        return int(self.stamps.shape[0])

    def __getitem__(self, index: int | slice | npt.ArrayLike) -> Scans:
        """Select scans by slice, integer array or boolean mask (an int keeps one scan)."""
        if isinstance(index, int | np.integer):
            index = slice(int(index), int(index) + 1 or None)
        idx = index if isinstance(index, slice) else np.asarray(index)
        return Scans(self.stamps[idx], self.poses[idx], self.odom[idx], self.ranges[idx],
                     self.angles[idx], self.max_range[idx])

    def __iter__(self) -> Iterator[Scans]:
        for i in range(len(self)):
            yield self[i]

    @property
    def beam_counts(self) -> IntArray:
        """``(N,)`` number of beams of each scan."""
        counts: IntArray = np.count_nonzero(~np.isnan(self.ranges), axis=1).astype(np.int64)
        return counts

    def valid(self) -> BoolArray:
        """``(N, B)`` beams that exist (not padding)."""
        ok: BoolArray = ~np.isnan(self.ranges)
        return ok

    def returns(self) -> BoolArray:
        """``(N, B)`` beams with a real return (exist and below ``max_range``)."""
        with np.errstate(invalid="ignore"):
            hit: BoolArray = self.ranges < self.max_range[:, None]
        return hit

    def pose(self, i: int) -> Pose2:
        """The world pose of scan ``i``."""
        x, y, th = self.poses[i]
        return Pose2(float(x), float(y), float(th))

    def transformed(self, transform: Pose2) -> Scans:
        """The same scans with every pose mapped by ``transform`` (``p' = T ∘ p``).

        Odometry is left untouched: it lives in the robot's own odometry frame.
        """
        x, y, th = self.poses[:, 0], self.poses[:, 1], self.poses[:, 2]
        c, s = math.cos(transform.theta), math.sin(transform.theta)
        new = np.column_stack((
            transform.x + c * x - s * y,
            transform.y + s * x + c * y,
            (th + transform.theta + math.pi) % (2.0 * math.pi) - math.pi,
        ))
        return Scans(self.stamps, new, self.odom, self.ranges, self.angles, self.max_range)

    def endpoints(self, only_returns: bool = True) -> FloatArray:
        """``(M, 2)`` world coordinates of beam end points (of real returns by default)."""
        mask = self.returns() if only_returns else self.valid()
        rows, cols = np.nonzero(mask)
        r = self.ranges[rows, cols]
        a = self.angles[rows, cols] + self.poses[rows, 2]
        return np.column_stack((self.poses[rows, 0] + r * np.cos(a),
                                self.poses[rows, 1] + r * np.sin(a)))


@dataclass(frozen=True, eq=False)
class Odometry:
    """``ODOM`` messages: ``stamps (M,)``, ``poses (M, 3)``, ``velocities (M, 3)``.

    ``velocities`` holds ``(tv, rv, accel)`` of each message.
    """

    stamps: FloatArray
    poses: FloatArray
    velocities: FloatArray

    def __len__(self) -> int:
        return int(self.stamps.shape[0])


@dataclass(frozen=True, eq=False)
class CarmenLog:
    """A parsed CARMEN log: the scans, the ``ODOM`` messages and the ``PARAM`` values."""

    path: Path
    scans: Scans
    odometry: Odometry
    params: dict[str, str] = field(default_factory=dict)
    lines: int = 0


def _open_text(path: Path) -> str:
    try:
        with path.open("rb") as fh:
            magic = fh.read(3)
        if magic[:2] == b"\x1f\x8b":
            raw = gzip.decompress(path.read_bytes())
        elif magic == b"BZh":
            raw = bz2.decompress(path.read_bytes())
        else:
            raw = path.read_bytes()
    except FileNotFoundError as exc:
        raise LogError(f"{path}: no such log file") from exc
    except (OSError, EOFError, ValueError, zlib.error) as exc:
        raise LogError(f"{path}: cannot read or decompress: {exc}") from exc
    return raw.decode("latin-1")


class _Group:
    """Lines of one message kind and token count, parsed together into one array."""

    __slots__ = ("columns", "linenos", "rows")

    def __init__(self, columns: npt.NDArray[np.intp]) -> None:
        self.columns = columns
        self.rows: list[list[str]] = []
        self.linenos: list[int] = []

    def array(self, path: Path, what: str) -> FloatArray:
        """The rows as floats, keeping :attr:`columns`."""
        try:
            out: FloatArray = np.array(self.rows, dtype=np.float64)[:, self.columns]
        except ValueError:
            for lineno, row in zip(self.linenos, self.rows, strict=True):
                for tok in row:
                    try:
                        float(tok)
                    except ValueError:
                        raise LogError(
                            f"{path}:{lineno}: {what}: non-numeric field {tok!r}") from None
            raise
        return out


def _numeric(fields: list[str]) -> list[str]:
    """The message's tokens with its name and host replaced by ``"0"``: all numeric."""
    fields[0] = fields[-2] = "0"
    return fields


def _columns(start: int, stop: int, width: int) -> npt.NDArray[np.intp]:
    """Columns ``start:stop`` of a ``width``-token row, then its two timestamps."""
    cols: npt.NDArray[np.intp] = np.r_[start:stop, width - 3, width - 1]
    return cols


def _check_finite(path: Path, linenos: list[int], values: FloatArray, what: str) -> None:
    bad = ~np.isfinite(values)
    if bad.any():
        row = int(np.flatnonzero(bad.any(axis=1))[0])
        raise LogError(f"{path}:{linenos[row]}: {what} is not finite")


def _saturation(ranges: FloatArray) -> float | None:
    finite = ranges[np.isfinite(ranges)]
    if finite.size == 0:
        return None
    low = float(finite.max()) - SATURATION_BAND
    spike = np.count_nonzero(finite >= low)
    below = np.count_nonzero((finite >= low - 1.0) & (finite < low))
    if SATURATION_MIN_COUNT <= spike < 0.5 * finite.size and spike >= SATURATION_RATIO * below:
        return low
    return None


def read_log(path: str | Path, max_range: float | None = None) -> CarmenLog:
    """Parse a CARMEN log (plain, gzip or bzip2; the format is detected from the bytes).

    Args:
        path: The log file.
        max_range: No-return threshold to use instead of the detected one (see module doc).

    Returns:
        The scans (``FLASER`` and ``ROBOTLASER1``, in file order), ``ODOM`` messages and
        ``PARAM`` values.

    Raises:
        LogError: The file cannot be read, or a line is malformed (the message gives
            ``file:line``): too few fields, a non-numeric field, a beam count that does
            not match the number of fields, a non-finite pose or reading, an unknown message.
    """
    p = Path(path)
    lines = _Lines(p)
    for lineno, line in enumerate(_open_text(p).splitlines(), start=1):
        fields = line.split()
        if fields and not fields[0].startswith("#"):
            lines.add(lineno, fields)
        lines.count = lineno
    scans = _assemble(p, lines.flaser, lines.robotlaser, lines.order, lines.params, max_range)
    return CarmenLog(p, scans, _odometry(p, lines.odom), lines.params, lines.count)


class _Lines:
    """The log's messages as read line by line, grouped by kind and token count."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.params: dict[str, str] = {}
        self.flaser: dict[int, _Group] = {}
        self.robotlaser: dict[tuple[int, int], _Group] = {}
        self.odom = _Group(_columns(1, 7, _ODOM_FIELDS))
        self.order: list[tuple[str, object, int]] = []  # (kind, group key, row in group)
        self.count = 0   # lines read

    def add(self, lineno: int, fields: list[str]) -> None:
        """One message line (``fields[0]`` is its kind)."""
        p, kind = self.path, fields[0]
        if kind == "FLASER":
            n = _int_field(p, lineno, fields, 1, "beam count")
            _check_count(p, lineno, fields, n, n + _FLASER_EXTRA)
            if n not in self.flaser:
                self.flaser[n] = _Group(_columns(2, n + 8, len(fields)))
            self._scan("F", n, self.flaser[n], lineno, fields)
        elif kind == "ROBOTLASER1":
            n = _int_field(p, lineno, fields, 8, "beam count")
            k = _int_field(p, lineno, fields, 9 + n, "remission count")
            _check_count(p, lineno, fields, n, n + k + _ROBOTLASER_EXTRA)
            if (n, k) not in self.robotlaser:
                self.robotlaser[n, k] = _Group(_columns(1, len(fields) - 3, len(fields)))
            self._scan("R", (n, k), self.robotlaser[n, k], lineno, fields)
        elif kind == "ODOM":
            if len(fields) != _ODOM_FIELDS:
                raise LogError(f"{p}:{lineno}: ODOM needs {_ODOM_FIELDS} fields, "
                               f"got {len(fields)}")
            self.odom.rows.append(_numeric(fields))
            self.odom.linenos.append(lineno)
        elif kind == "PARAM":
            if len(fields) < 3:
                raise LogError(f"{p}:{lineno}: PARAM needs a name and a value")
            self.params[fields[1]] = fields[2]
        elif kind not in _SKIPPED:
            raise LogError(f"{p}:{lineno}: unknown message type {kind!r}")

    def _scan(self, kind: str, key: object, grp: _Group, lineno: int,
              fields: list[str]) -> None:
        self.order.append((kind, key, len(grp.rows)))
        grp.rows.append(_numeric(fields))
        grp.linenos.append(lineno)


def _odometry(path: Path, odom: _Group) -> Odometry:
    """The ``ODOM`` messages as arrays (checked finite)."""
    if not len(odom.rows):
        return Odometry(np.zeros(0), np.zeros((0, 3)), np.zeros((0, 3)))
    o = odom.array(path, "ODOM")
    _check_finite(path, odom.linenos, o[:, :3], "ODOM pose")
    return Odometry(o[:, 6].copy(), o[:, 0:3].copy(), o[:, 3:6].copy())


def read_scans(path: str | Path, max_range: float | None = None) -> Scans:
    """The scans of a CARMEN log (see :func:`read_log`)."""
    return read_log(path, max_range).scans


def _int_field(path: Path, lineno: int, fields: list[str], pos: int, what: str) -> int:
    kind = fields[0]
    if len(fields) <= pos:
        raise LogError(f"{path}:{lineno}: {kind} has too few fields ({len(fields)})")
    try:
        n = int(fields[pos])
    except ValueError:
        raise LogError(f"{path}:{lineno}: {kind} {what} {fields[pos]!r} is not an integer"
                       ) from None
    if n < 0:
        raise LogError(f"{path}:{lineno}: {kind} {what} {n} is negative")
    return n


def _check_count(path: Path, lineno: int, fields: list[str], n: int, need: int) -> None:
    if len(fields) != need:
        raise LogError(f"{path}:{lineno}: {fields[0]} beam count {n} does not match the "
                       f"line's {len(fields)} fields (needs {need})")


def _param_float(params: dict[str, str], *names: str) -> float | None:
    for name in names:
        if name in params:
            try:
                return float(params[name])
            except ValueError:
                continue
    return None


def _assemble(path: Path, flaser: dict[int, _Group],
              robotlaser: dict[tuple[int, int], _Group],
              order: list[tuple[str, object, int]], params: dict[str, str],
              max_range: float | None) -> Scans:
    total = len(order)
    width = max([*flaser, *(n for n, _ in robotlaser), 0])
    stamps = np.empty(total)
    poses = np.empty((total, 3))
    odom = np.empty((total, 3))
    ranges = np.full((total, width), np.nan)
    angles = np.full((total, width), np.nan)
    maxr = np.full(total, np.inf)
    kinds = np.array([k == "F" for k, _, _ in order], dtype=bool)
    pos_of: dict[tuple[str, object], list[int]] = {}
    for i, (kind, key, _) in enumerate(order):
        pos_of.setdefault((kind, key), []).append(i)
    res_deg = _param_float(params, "laser_front_laser_resolution", "laser_frontlaser_resolution")
    for n, grp in flaser.items():
        a = grp.array(path, "FLASER")
        rows = np.asarray(pos_of[("F", n)])
        _check_finite(path, grp.linenos, a[:, n:n + 6], "FLASER pose")
        _check_finite(path, grp.linenos, a[:, :n], "FLASER reading")
        try:
            ang = flaser_angles(n, res_deg)
        except ValueError as exc:
            raise LogError(f"{path}:{grp.linenos[0]}: {exc}") from None
        ranges[rows, :n] = a[:, :n]
        angles[rows, :n] = ang
        poses[rows] = a[:, n:n + 3]
        odom[rows] = a[:, n + 3:n + 6]
        stamps[rows] = a[:, n + 6]
    for (n, k), grp in robotlaser.items():
        a = grp.array(path, "ROBOTLASER1")
        rows = np.asarray(pos_of[("R", (n, k))])
        # columns: type start fov res maxr acc rmode n r*n k rem*k lx ly lth rx ry rth ... ts ts
        tail = 9 + n + k
        _check_finite(path, grp.linenos, a[:, 1:5], "ROBOTLASER1 geometry")
        _check_finite(path, grp.linenos, a[:, tail:tail + 6], "ROBOTLASER1 pose")
        _check_finite(path, grp.linenos, a[:, 8:8 + n], "ROBOTLASER1 reading")
        ranges[rows, :n] = a[:, 8:8 + n]
        angles[rows, :n] = a[:, 1:2] + a[:, 3:4] * np.arange(n)
        maxr[rows] = a[:, 4]
        poses[rows] = a[:, tail:tail + 3]
        odom[rows] = a[:, tail + 3:tail + 6]
        stamps[rows] = a[:, -2]
    if kinds.any():
        sat = _saturation(ranges[kinds])
        if sat is None:
            sat = _param_float(params, "robot_front_laser_max", "laser_front_laser_max")
        maxr[kinds] = np.inf if sat is None else sat
    if max_range is not None:
        if not math.isfinite(max_range) or max_range <= 0:
            raise LogError(f"{path}: max_range must be finite and positive, got {max_range!r}")
        maxr[:] = max_range
    poses[:, 2] = (poses[:, 2] + math.pi) % (2.0 * math.pi) - math.pi
    return Scans(stamps, poses, odom, ranges, angles, maxr)
