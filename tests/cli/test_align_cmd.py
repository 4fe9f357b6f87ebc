"""``mrgs align`` and ``mrgs fuse`` on real map files."""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from pathlib import Path

import pytest

from mrgs.cli.fuse_cmd import parse_transform
from mrgs.cli.main import main
from mrgs.errors import ConfigError
from mrgs.geometry import Pose2
from mrgs.grid import OccupancyGrid
from mrgs.io.mapfile import load_map, save_map


@pytest.fixture
def maps(map_pair: Callable[[float, Pose2], tuple[Path, Path, Pose2]]) -> tuple[Path, Path, Pose2]:
    return map_pair(-100.0, Pose2(3.0, 4.0, 0.7))


def test_align_json(maps: tuple[Path, Path, Pose2], capsys: pytest.CaptureFixture[str]) -> None:
    pa, pb, truth = maps
    assert main(["align", str(pa), str(pb), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    for key in ("x", "y", "theta", "accepted", "acceptance", "overlap", "method", "reason"):
        assert key in doc
    assert doc["accepted"] is True and doc["reason"] == ""
    got = Pose2(doc["x"], doc["y"], doc["theta"])
    dt, dr = got.distance(truth)
    assert dt < 0.1 and dr < math.radians(1.0)


def test_align_text_and_method(maps: tuple[Path, Path, Pose2],
                               capsys: pytest.CaptureFixture[str]) -> None:
    pa, pb, _ = maps
    assert main(["align", str(pa), str(pb), "--method", "hough"]) == 0
    out = capsys.readouterr().out
    assert "accepted" in out and "theta=" in out


def test_align_missing_file_is_one_clear_error(tmp_path: Path,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["align", str(tmp_path / "no.yaml"), str(tmp_path / "no.yaml")]) == 1
    assert "mrgs align: error" in capsys.readouterr().err


def test_fuse_writes_merged_map(maps: tuple[Path, Path, Pose2], tmp_path: Path) -> None:
    pa, pb, _ = maps
    out = tmp_path / "merged.yaml"
    assert main(["fuse", str(pa), str(pb), "-o", str(out)]) == 0
    merged = load_map(out)
    a = load_map(pa)
    assert merged.resolution == a.resolution
    assert (merged.data >= 0).sum() > (a.data >= 0).sum()


def test_fuse_rejected_is_an_error_unless_forced(maps: tuple[Path, Path, Pose2],
                                                 tmp_path: Path,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    pa, _, _ = maps
    blank = tmp_path / "blank.yaml"
    save_map(OccupancyGrid.unknown(40, 40, 0.05), blank)
    out = tmp_path / "m.yaml"
    assert main(["fuse", str(pa), str(blank), "-o", str(out)]) == 1
    assert "rejected" in capsys.readouterr().err
    assert main(["fuse", str(pa), str(blank), "-o", str(out), "--transform", "0,0,0"]) == 0
    assert out.exists()


def test_parse_transform() -> None:
    assert parse_transform("1,2,0.5") == Pose2(1.0, 2.0, 0.5)
    with pytest.raises(ConfigError):
        parse_transform("1,2")
    with pytest.raises(ConfigError):
        parse_transform("1,nan,0")
