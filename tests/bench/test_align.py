"""``mrgs bench align``: in-process and CLI timings of one alignment, side by side."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import pytest

from mrgs.cli.main import main


@pytest.mark.slow
def test_bench_align_table_and_json(tmp_path: Path, data_file: Callable[[str], Path],
                                    capsys: pytest.CaptureFixture[str]) -> None:
    a = data_file("mrgs_multirobot/final_maps_pgm/arena__arena_gmapping__1.yaml")
    b = data_file("mrgs_multirobot/final_maps_pgm/arena__arena_gmapping__2.yaml")
    out = tmp_path / "align.json"
    assert main(["bench", "align", "--pair", str(a), str(b), "--runs", "1",
                 "--json", str(out)]) == 0
    assert "CLI CPU s" in capsys.readouterr().out
    doc = json.loads(out.read_text())
    (row,) = doc["results"]
    assert row["same_result_cli"]  # the CLI decides exactly as the library
    for case in ("in_process", "cli"):
        for clock in ("wall", "cpu"):
            t = row[case][clock]
            assert 0.0 <= t["min_s"] <= t["median_s"] <= t["max_s"]


def test_bench_align_refuses_a_missing_map(tmp_path: Path,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    missing = tmp_path / "none.yaml"
    assert main(["bench", "align", "--pair", str(missing), str(missing), "--runs", "1"]) == 1
    assert "no such map file" in capsys.readouterr().err
