"""Smoke tests of ``mrgs map`` (raw log + relations) and ``mrgs bench mapper``."""

from __future__ import annotations

import bz2
import contextlib
import io
import json
from collections.abc import Callable
from pathlib import Path

import pytest
from PIL import Image

from mrgs.cli.main import main
from mrgs.cli.map_cmd import _default_name
from mrgs.datasets import bundled
from mrgs.io.carmen import read_scans
from mrgs.io.mapfile import load_map
from mrgs.mapping import build_map


@pytest.fixture
def short_log(tmp_path: Path) -> Path:
    """The first 50 scans of the bundled raw Intel log (with the ODOM lines between)."""
    lines = bz2.decompress(bundled("intel.clf.bz2").read_bytes()).decode().splitlines()
    flaser = [i for i, line in enumerate(lines) if line.startswith("FLASER")]
    path = tmp_path / "short.log"
    path.write_text("\n".join(lines[: flaser[49] + 1]) + "\n")
    return path


@pytest.fixture(scope="module")
def demo(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, str]:
    """``mrgs map --demo intel`` run once: (map folder, PNG, stdout)."""
    tmp = tmp_path_factory.mktemp("demo")
    out, png = tmp / "out", tmp / "pics" / "intel.png"
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        assert main(["map", "--demo", "intel", "--out", str(out), "--png", str(png),
                     "--no-progress"]) == 0
    return out, png, buf.getvalue()


@pytest.mark.slow
def test_demo_writes_map_and_png(demo: tuple[Path, Path, str]) -> None:
    out, png, text = demo
    grid = load_map(out / "intel.yaml")
    assert grid.resolution == 0.05
    # the Intel lab is about 40 m x 40 m; a smeared raw-odometry map is twice that
    assert 600 < grid.width < 1000 and 600 < grid.height < 1000
    occupied, free = int((grid.data == 100).sum()), int((grid.data == 0).sum())
    assert free > 150_000 and occupied < free / 10
    with Image.open(png) as im:
        assert im.size == (grid.width, grid.height)
    assert "read 13631 scans from intel.clf.bz2" in text
    assert "pose graph: 13631 poses, 16614 edges (2984 relations" in text and "converged" in text
    assert "integrating the 1791 of 13631 scans" in text
    assert "intel: 1791 scans" in text and "scans/s" in text


@pytest.mark.slow
def test_demo_map_matches_the_corrected_log(demo: tuple[Path, Path, str],
                                            data_file: Callable[[str], Path]) -> None:
    """The optimised map overlays the GMapping-corrected map (read from the shared folder)."""
    from mrgs.fusion import align

    ref = build_map(read_scans(data_file("intel/intel-corrected.log")))
    grid = load_map(demo[0] / "intel.yaml")
    result = align(ref, grid)
    # a raw-odometry map (every 7th scan) reaches only overlap 0.48 / acceptance 0.92
    assert result.overlap > 0.9 and result.acceptance > 0.93


def test_relations_option_on_a_raw_log(short_log: Path, tmp_path: Path,
                                       capsys: pytest.CaptureFixture[str]) -> None:
    # relations between the first scans of the log, in the format of intel.relations
    stamps = read_scans(short_log).stamps
    rel = tmp_path / "short.relations"
    rel.write_text("".join(f"{stamps[k]:.6f} {stamps[k + 5]:.6f} 0.1 0 0 0 0 0\n"
                           for k in range(0, 40, 5)))
    assert main(["map", str(short_log), "--relations", str(rel), "--out", str(tmp_path),
                 "--no-progress"]) == 0
    text = capsys.readouterr().out
    assert "pose graph: 50 poses, 57 edges (8 relations" in text
    assert "integrating the 9 of 50 scans" in text and "short: 9 scans" in text
    assert main(["map", str(short_log), "--relations", str(rel), "--scans", "all",
                 "--out", str(tmp_path), "--no-progress"]) == 0
    assert "short: 50 scans" in capsys.readouterr().out


def test_relations_errors(short_log: Path, tmp_path: Path,
                          capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad.relations"
    bad.write_text("1 2 3\n")
    assert main(["map", str(short_log), "--relations", str(bad), "--out", str(tmp_path)]) == 1
    assert f"{bad}:1: a relation needs 8 fields" in capsys.readouterr().err
    far = tmp_path / "far.relations"
    far.write_text("1.0 2.0 0 0 0 0 0 0\n")
    assert main(["map", str(short_log), "--relations", str(far), "--out", str(tmp_path)]) == 1
    assert f"{far}:1: time 1.000000 matches no scan stamp" in capsys.readouterr().err


def test_every_writes_intermediate_maps(short_log: Path, tmp_path: Path) -> None:
    out = tmp_path / "maps"
    assert main(["map", str(short_log), "--out", str(out), "--every", "20",
                 "--resolution", "0.1", "--no-progress"]) == 0
    names = sorted(p.name for p in out.glob("*.yaml"))
    assert names == ["short.yaml", "short_000020.yaml", "short_000040.yaml"]
    known = [int(load_map(out / n).known_mask().sum())
             for n in ("short_000020.yaml", "short_000040.yaml", "short.yaml")]
    assert known[0] < known[1] < known[2]
    assert load_map(out / "short.yaml").resolution == 0.1


def test_name_option_and_default_names(short_log: Path, tmp_path: Path) -> None:
    assert main(["map", str(short_log), "--out", str(tmp_path), "--name", "r1",
                 "--no-progress"]) == 0
    assert (tmp_path / "r1.yaml").exists() and (tmp_path / "r1.pgm").exists()
    assert _default_name(Path("x/freiburg-079-corrected.log.gz")) == "freiburg-079-corrected"
    assert _default_name(Path("intel.clf.bz2")) == "intel"
    assert _default_name(Path(".log")) == ".log"


def test_errors_are_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["map", str(tmp_path / "missing.log"), "--out", str(tmp_path / "o")]) == 1
    err = capsys.readouterr().err
    assert err.startswith("mrgs map: error:") and "no such log file" in err


@pytest.mark.parametrize(("args", "message"), [
    (["--every", "-1"], "argument --every: must be an integer >= 0"),
    (["--resolution", "0"], "argument --resolution: must be a number > 0"),
])
def test_bad_numbers_are_usage_errors(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                      args: list[str], message: str) -> None:
    with pytest.raises(SystemExit) as info:
        main(["map", "--demo", "intel", "--out", str(tmp_path / "o"), *args])
    assert info.value.code == 2 and message in capsys.readouterr().err


def test_log_without_scans(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    log = tmp_path / "odom.log"
    log.write_text("ODOM 0 0 0 0 0 0 1 host 1\n")
    assert main(["map", str(log), "--out", str(tmp_path)]) == 1
    assert "no FLASER or ROBOTLASER1 scans" in capsys.readouterr().err


def test_bench_mapper_table_and_json(data_file: Callable[[str], Path], tmp_path: Path,
                                     capsys: pytest.CaptureFixture[str]) -> None:
    data_file("aces/aces-corrected.log")
    out = tmp_path / "bench.json"
    assert main(["bench", "mapper", "--logs", "aces", "--repeat", "1",
                 "--json", str(out)]) == 0
    doc = json.loads(out.read_text())
    (row,) = doc["results"]
    assert row["log"] == "aces" and row["scans"] == 440 and row["beams"] == 440 * 180
    assert row["scans_per_s"] > 0 and row["known_cells"] > 100_000
    assert "scans/s" in capsys.readouterr().out
