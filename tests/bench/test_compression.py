"""``mrgs bench compression`` on the real seed grids."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import pytest

from mrgs.bench.compression import (
    KILLIAN,
    SEED_TABLE,
    killian_inputs,
    measure,
    smaller_means,
    targets,
)
from mrgs.bench.compression_seed import SEED_BYTES
from mrgs.cli.main import main
from mrgs.codec import CODECS, UNAVAILABLE

GRIDS = "seed_grids/mrgs_compression_benchmark"


@pytest.mark.slow
def test_bench_runs_every_codec_on_the_three_grids(
        data_file: Callable[[str], Path], tmp_path: Path,
        capsys: pytest.CaptureFixture[str]) -> None:
    data = data_file(GRIDS)
    out = tmp_path / "bench.json"
    png = tmp_path / "bench.png"
    assert main(["bench", "compression", "--data", str(data), "--runs", "2", "--killian", "none",
                 "--json", str(out), "--plot", str(png)]) == 0
    doc = json.loads(out.read_text())
    assert set(doc["datasets"]) == {"intel", "aces", "csail"}
    sizes = {"intel": 888 * 848, "aces": 1129 * 1134, "csail": 1597 * 1208}
    for key, ds in doc["datasets"].items():
        assert ds["bytes"] == sizes[key]
        assert 0 < ds["entropy_bound_bytes"] < ds["bytes"]
        assert set(ds["codecs"]) == set(CODECS)
        for rec in ds["codecs"].values():
            assert set(rec) >= {"ratio", "tc_ms", "td_ms", "sd_c", "sd_d", "E"}
            assert rec["ratio"] > 1 and rec["E"] > 0
            assert rec["ratio"] * rec["payload_bytes"] == pytest.approx(ds["bytes"])
        assert ds["codecs"]["deflate"]["ratio"] == pytest.approx(
            SEED_TABLE.get(key, {}).get("deflate", (ds["codecs"]["deflate"]["ratio"],))[0],
            rel=0.01)
        assert ds["unavailable"] == UNAVAILABLE
    assert png.stat().st_size > 10_000
    printed = capsys.readouterr().out
    assert "entropy bound" in printed and "quicklz" in printed


def test_bench_subset_json_and_targets(data_file: Callable[[str], Path], tmp_path: Path) -> None:
    data = data_file(GRIDS)
    out = tmp_path / "b.json"
    assert main(["bench", "compression", "--data", str(data), "--runs", "1",
                 "--killian", "none", "--codec", "lz4", "--codec", "mrgs-cm",
                 "--json", str(out)]) == 0
    doc = json.loads(out.read_text())
    for ds in doc["datasets"].values():
        assert set(ds["codecs"]) == {"lz4", "mrgs-cm"}
        # the ratio is deterministic: the context coder beats LZ4 by far
        assert ds["codecs"]["mrgs-cm"]["ratio"] > 3 * ds["codecs"]["lz4"]["ratio"]
    assert doc["targets"] == {}


def test_missing_data_folder_is_a_clear_error(tmp_path: Path,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["bench", "compression", "--data", str(tmp_path / "nope"), "--runs", "1"]) == 1
    assert "no such folder" in capsys.readouterr().err
    assert main(["bench", "compression", "--data", str(tmp_path), "--runs", "1"]) == 1
    assert "intel.pgm: grid missing" in capsys.readouterr().err


def test_unknown_codec_is_a_clear_error(tmp_path: Path,
                                        capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["bench", "compression", "--data", str(tmp_path), "--codec", "zip"]) == 1
    assert "unknown codec(s) zip" in capsys.readouterr().err


def test_targets_need_lz4_and_lzma_slow() -> None:
    assert targets({}) == {}


def test_seed_tables_cover_five_datasets_with_consistent_e() -> None:
    assert set(SEED_TABLE) == {"intel", "aces", "csail", "killian-low", "killian-high"}
    for key, rows in SEED_TABLE.items():
        assert len(rows) == 10, key
        for name, (r, e, tc, _, td, _) in rows.items():
            # the seed's own E (Table 3.1) and the derived ones follow eq. 3.2 to rounding
            assert e == pytest.approx(r / (tc + td), rel=0.01), (key, name)
    # the larger Killian grid takes about as much longer to code as it is larger
    growth = SEED_TABLE["killian-high"]["lz4"][2] / SEED_TABLE["killian-low"]["lz4"][2]
    assert growth == pytest.approx(SEED_BYTES["killian-high"] / SEED_BYTES["killian-low"],
                                   rel=0.05)


def test_fig_3_5_means_use_the_seeds_three_smaller_grids() -> None:
    ours = {k: {"lz4": {"ratio": 10.0 * (i + 1), "E": 1.0}} for i, k in
            enumerate(("intel", "aces", "csail"))}
    means = smaller_means(ours)
    assert means["lz4"]["ratio"] == pytest.approx(20.0)
    assert means["lz4"]["seed_ratio"] == pytest.approx((11.741 + 12.5734 + 18.236) / 3)
    assert "ratio" not in means["quicklz"] and means["quicklz"]["seed_E"] > 0
    assert smaller_means({"intel": ours["intel"]}) == {}


def test_killian_grid_smoke(data_file: Callable[[str], Path]) -> None:
    path = data_file("mit-killian/killian.g2o.gz")
    inputs = killian_inputs(path, {"killian-low": 300_000}, scans=400)
    grid = inputs["killian-low"]
    assert abs(grid.width * grid.height - 300_000) <= max(grid.width, grid.height)
    assert len(grid.raw) == grid.width * grid.height
    assert set(grid.raw) == {0, 205, 254}  # map_server trinary, as the seed's grids
    assert grid.info["scans"] == 400 and grid.info["poses"] == "g2o vertices"
    res = measure(inputs, 1, {n: CODECS[n] for n in ("lz4", "mrgs-pack")})
    doc = res["killian-low"].to_json("killian-low")
    assert doc["seed_bytes"] == 9_732_154 and doc["seed"]["lz4"]["ratio"] == 40.553
    assert doc["codecs"]["mrgs-pack"]["ratio"] > doc["codecs"]["lz4"]["ratio"] > 1


def test_killian_targets_are_the_seed_sizes_less_the_pgm_header() -> None:
    assert KILLIAN == {"killian-low": 9_732_096, "killian-high": 49_561_600}
    assert 49_561_600 == 7040 * 7040


def test_bad_killian_choice_is_a_clear_error(data_file: Callable[[str], Path],
                                             capsys: pytest.CaptureFixture[str]) -> None:
    data = data_file(GRIDS)
    assert main(["bench", "compression", "--data", str(data), "--killian", "medium"]) == 1
    assert "--killian 'medium'" in capsys.readouterr().err
