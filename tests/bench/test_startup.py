"""``mrgs bench startup``: a table and JSON of command start-up times."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from mrgs.cli.main import main


def test_bench_startup_table_and_json(tmp_path: Path,
                                      capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "startup.json"
    assert main(["bench", "startup", "--runs", "1", "--json", str(out)]) == 0
    assert "mrgs --help" in capsys.readouterr().out
    doc = json.loads(out.read_text())
    cases = {r["case"]: r for r in doc["results"]}
    assert set(cases) >= {"python (no mrgs)", "mrgs --help", "mrgs align --help"}
    assert cases["python (no mrgs)"]["ratio_to_python"] == 1.0
    assert all(r["min_s"] <= r["median_s"] <= r["max_s"] for r in cases.values())
