"""``mrgs fuse`` and ``mrgs merge`` draw the same cells for the same transform (one renderer)."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from mrgs.cli.main import main
from mrgs.geometry import Pose2
from mrgs.io.mapfile import load_map

PairFiles = Callable[[float, Pose2], tuple[Path, Path, Pose2]]
CORRIDOR = "mrgs_multirobot/final_maps_pgm/isr_small__isr_small_gmapping__{}.yaml"


def fuse_and_merge(pa: Path, pb: Path, out: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """``mrgs merge A B``, then ``mrgs fuse A B --transform`` with merge's transform of B."""
    assert main(["merge", str(pa), str(pb), "--out", str(out / "m"),
                 "--json", str(out / "m.json")]) == 0
    doc = json.loads((out / "m.json").read_text())["transforms"]
    ta, tb = doc[pa.name], doc[pb.name]
    assert ta["placed"] and tb["placed"], "merge must place both maps for this comparison"
    assert (ta["x"], ta["y"], ta["theta"]) == (0.0, 0.0, 0.0)
    text = ",".join(repr(tb[k]) for k in ("x", "y", "theta"))
    assert main(["fuse", str(pa), str(pb), f"--transform={text}",
                 "-o", str(out / "f.yaml")]) == 0
    capsys.readouterr()
    merged = load_map(out / "m" / "complete.yaml").crop()
    fused = load_map(out / "f.yaml").crop()
    assert merged.data.size > 0
    assert fused.resolution == merged.resolution
    assert fused.origin.distance(merged.origin)[0] < 1e-6
    assert fused.shape == merged.shape
    assert np.array_equal(fused.data, merged.data)


def test_seed_corridor_maps(data_file: Callable[[str], Path], tmp_path: Path,
                            capsys: pytest.CaptureFixture[str]) -> None:
    fuse_and_merge(data_file(CORRIDOR.format(1)), data_file(CORRIDOR.format(2)), tmp_path,
                   capsys)


def test_rotated_window_off_the_cell_lattice(map_pair: PairFiles, tmp_path: Path,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    """A synthetic pair: B is a part of A rotated by 37° and moved by a fraction of a cell."""
    pa, pb, _ = map_pair(37.0, Pose2(3.013, -1.27, 0.4))
    fuse_and_merge(pa, pb, tmp_path, capsys)
