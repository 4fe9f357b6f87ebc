"""A robot's state folder: what a restart with the same ``--out`` reads back.

``<out>/state/`` holds the epoch counter (:func:`mrgs.wire.new_epoch`) and, per robot,
the last map verified (teammates') or published (our own) as
``maps/<robot>.npz``: the cells bit for bit, the wire metadata and the map hash, so a
resumed stream can go on with deltas. Files are replaced atomically (a ``kill -9``
leaves the previous good map, never half a file), and a file read back must hash to
its recorded map hash or it is ignored (logged).
"""

from __future__ import annotations

import json
import logging
import os
from pathlib import Path
from typing import Any

import numpy as np

from mrgs.geometry import Pose2
from mrgs.wire.message import GridInfo, check_robot_id
from mrgs.wire.receiver import HeldMap

__all__ = ["StateStore"]

log = logging.getLogger(__name__)


def _meta(held: HeldMap) -> str:
    i = held.info
    return json.dumps({
        "robot": held.robot_id, "epoch": held.epoch, "version": held.version,
        "stamp": held.stamp, "hash": held.hash.hex(),
        "pose": None if held.pose is None else list(held.pose),
        "info": [i.width, i.height, i.resolution, list(i.origin), i.row0, i.col0, i.tile,
                 i.anchor],
    })


def _held(meta: dict[str, Any], cells: np.ndarray) -> HeldMap:
    w, h, res, origin, row0, col0, tile, anchor = meta["info"]
    info = GridInfo(int(w), int(h), float(res), Pose2(*map(float, origin)), int(row0),
                    int(col0), int(tile), int(anchor))
    pose = meta["pose"]
    return HeldMap(str(meta["robot"]), int(meta["epoch"]), int(meta["version"]), info,
                   cells.astype(np.int8).reshape(info.height, info.width),
                   bytes.fromhex(str(meta["hash"])), float(meta["stamp"]),
                   None if pose is None else Pose2(*map(float, pose)))


class StateStore:
    """The state folder of one robot.

    Args:
        folder: ``<out>/state`` (created on the first write).
    """

    def __init__(self, folder: Path) -> None:
        self.folder = folder
        self._saved: dict[str, tuple[int, int]] = {}

    def _path(self, robot: str) -> Path:
        check_robot_id(robot)
        return self.folder / "maps" / f"{robot}.npz"

    def save(self, held: HeldMap) -> bool:
        """Persist ``held`` if it is newer than what was saved; True when written."""
        tag = (held.epoch, held.version)
        if self._saved.get(held.robot_id) == tag:
            return False
        path = self._path(held.robot_id)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(path.name + ".tmp")
        with tmp.open("wb") as f:
            np.savez(f, cells=np.ascontiguousarray(held.cells), meta=np.array(_meta(held)))
            f.flush()
            os.fsync(f.fileno())
        tmp.replace(path)
        self._saved[held.robot_id] = tag
        return True

    def load(self) -> dict[str, HeldMap]:
        """Every intact map of the folder, by robot (damaged files are skipped, logged)."""
        out: dict[str, HeldMap] = {}
        folder = self.folder / "maps"
        if not folder.is_dir():
            return out
        for path in sorted(folder.glob("*.npz")):
            try:
                with np.load(path, allow_pickle=False) as z:
                    held = _held(json.loads(str(z["meta"])), np.array(z["cells"]))
            except (OSError, ValueError, KeyError, TypeError, json.JSONDecodeError) as exc:
                log.warning("state file %s unreadable, ignored: %s", path, exc)
                continue
            if held.robot_id != path.stem or not held.intact():
                log.warning("state file %s does not hash to its map, ignored", path)
                continue
            out[held.robot_id] = held
            self._saved[held.robot_id] = (held.epoch, held.version)
        return out
