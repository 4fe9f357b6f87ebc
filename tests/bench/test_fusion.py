"""``mrgs bench fusion``: pair generation, summary and a tiny real run."""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from mrgs.bench.fusion import Record, per_draw, run_draws, summarize
from mrgs.bench.mexplore import mexplore_align
from mrgs.bench.pairs import crop_pair, rotated_copy, runs_pair
from mrgs.cli.main import main
from mrgs.errors import ConfigError
from mrgs.fusion import score
from mrgs.geometry import Pose2
from mrgs.grid import CellBounds, OccupancyGrid
from mrgs.io.carmen import read_scans
from mrgs.io.mapfile import load_map


@pytest.fixture
def intel(data_file: Callable[[str], Path]) -> OccupancyGrid:
    return load_map(data_file("mrgs_multirobot/final_maps_pgm/intel_inner.yaml"))


def test_crop_pair_truth_places_b_on_a(intel: OccupancyGrid) -> None:
    rng = np.random.default_rng(4)
    pair = crop_pair(intel, rng, 0.6, side=300)
    assert pair is not None and pair.truth is not None
    omega, overlap = score(pair.a, pair.b, pair.truth)
    assert omega > 0.95
    assert overlap > 0.2
    assert pair.a.origin != intel.origin


def test_crop_pairs_are_deterministic(intel: OccupancyGrid) -> None:
    p1 = crop_pair(intel, np.random.default_rng(9), 0.4)
    p2 = crop_pair(intel, np.random.default_rng(9), 0.4)
    assert p1 is not None and p2 is not None
    assert p1.truth == p2.truth
    assert p1.b.equals(p2.b)


def test_mexplore_baseline_convention(intel: OccupancyGrid) -> None:
    box = intel.known_bounds()
    assert box is not None
    a = intel.window(CellBounds(box.row0 + 100, box.row0 + 500, box.col0 + 100,
                                box.col0 + 500))
    b, truth = rotated_copy(a, math.radians(25.0), Pose2(2.0, 1.0, 0.4))
    result = mexplore_align(a, b)
    assert result.accepted
    dt, dr = result.transform.distance(truth)
    assert dt < 0.2 and dr < math.radians(1.0)
    empty = mexplore_align(a, OccupancyGrid.unknown(50, 50, 0.05))
    assert not empty.accepted


def test_summary_bands_and_rates() -> None:
    def rec(overlap: float, accepted: bool, err: float, method: str = "m") -> Record:
        return Record("runs", "p", overlap, method, accepted, err, 0.0, 0.5, "")

    records = [rec(0.9, True, 0.01), rec(0.5, True, 0.3), rec(0.1, True, 5.0),
               rec(0.2, False, 5.0)]
    rows = {(r["source"], r["band"], r["method"]): r for r in summarize(records)}
    hi = rows[("runs", ">=0.4", "m")]
    assert hi["pairs"] == 2
    assert hi["strict_pct"] == 50.0 and hi["loose_pct"] == 100.0
    low = rows[("runs", "<0.4", "m")]
    assert low["false_accept_pct"] == 50.0
    everything = rows[("all", "all", "m")]
    assert everything["pairs"] == 4 and everything["false_accept_pct"] == 25.0


def test_bench_cli_tiny_run(shared_data: Path, tmp_path: Path,
                            capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "fusion.json"
    code = main(["bench", "fusion", "--pairs", "2", "--methods", "hough,mexplore",
                 "--sources", "crops", "--split", "check", "--json", str(out)])
    assert code == 0
    doc = json.loads(out.read_text())
    assert doc["pairs"] == 2
    assert len(doc["records"]) == 4
    assert {r["method"] for r in doc["records"]} == {"hough", "mexplore"}
    assert any(row["band"] == "all" and row["source"] == "crops" for row in doc["summary"])
    assert "strict ok %" in capsys.readouterr().out


def test_runs_pair_from_a_real_log(data_file: Callable[[str], Path]) -> None:
    scans = read_scans(data_file("aces/aces-corrected.log"))
    pair = None
    rng = np.random.default_rng(3)
    while pair is None:
        pair = runs_pair(scans, rng, "aces")
    assert pair.truth is not None and pair.source == "runs"
    assert pair.a.resolution == pair.b.resolution
    omega, overlap = score(pair.a, pair.b, pair.truth)
    assert omega > 0.9
    assert overlap > 0.0
    # each map is in its own frame: the truth is far from the identity
    assert pair.truth.distance(Pose2())[0] > 0.5 or pair.truth.distance(Pose2())[1] > 0.1


def test_summary_reports_the_never_tuned_source_first() -> None:
    records = [Record(src, "p", 0.8, "auto", True, 0.01, 0.001, 0.1, "")
               for src in ("seed-maps", "runs", "holdout")]
    rows = summarize(records)
    assert rows[0]["source"] == "holdout"
    assert rows[-1]["source"] == "all"
    assert all(r["mid_pct"] == 100.0 for r in rows)


def test_per_draw_rates_pool_and_worst_draw() -> None:
    def rec(draw: int, ok: bool, source: str = "holdout", overlap: float = 0.8) -> Record:
        return Record(source, "p", overlap, "auto", True, 0.01 if ok else 9.0, 0.0, 0.1, "",
                      draw)

    records = [rec(0, True), rec(0, True), rec(1, True), rec(1, False),
               rec(1, True, overlap=0.1), rec(0, True, "seed-maps")]
    rows = {(r["source"], r["method"]): r for r in per_draw(records)}
    hold = rows[("holdout", "auto")]
    assert hold["draws"]["0"]["strict_pct"] == 100.0
    assert hold["draws"]["1"]["strict_pct"] == 50.0 and hold["draws"]["1"]["pairs"] == 2
    assert hold["pooled_pairs"] == 4 and hold["pooled_strict_pct"] == 75.0
    assert hold["lowest_pct"] == 50.0 and hold["highest_pct"] == 100.0
    assert hold["draws"]["1"]["false_accept_pct"] == 100.0 / 3
    assert ("seed-maps", "auto") not in rows      # the same pairs in every draw
    assert rows[("all", "auto")]["pooled_pairs"] == 4
    assert per_draw([rec(0, True)]) == []         # one draw: nothing to compare


def test_bench_cli_several_draws(shared_data: Path, tmp_path: Path,
                                 capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "fusion.json"
    code = main(["bench", "fusion", "--pairs", "2", "--methods", "hough", "--sources",
                 "crops", "--split", "check", "--seeds", "3,4", "--json", str(out)])
    assert code == 0
    doc = json.loads(out.read_text())
    assert doc["seeds"] == [3, 4]
    assert sorted({r["draw"] for r in doc["records"]}) == [3, 4]
    assert len(doc["records"]) == 4
    assert "per draw" in capsys.readouterr().out
    with pytest.raises(ConfigError, match="each draw once"):
        run_draws(2, [1, 1], ["hough"], ["crops"], "check")
