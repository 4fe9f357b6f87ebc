"""g2o SE(2) pose graphs and the scans of their vertices."""

from __future__ import annotations

import gzip
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from mrgs.errors import LogError
from mrgs.io.g2o import read_g2o, vertex_scans
from mrgs.mapping.posegraph import optimize

_SCAN = ("ROBOTLASER1 0 -1.570796 3.141593 1.570796 50.0 0.1 0 3 1.0 2.0 50.0 0 "
         "{lx} {ly} {lt} {x} {y} {t} 0 0 0 0 0 {ts} host {ts}")


def _write(path: Path, lines: list[str]) -> Path:
    path.write_bytes(gzip.compress("\n".join(lines).encode()))
    return path


def _graph(tmp_path: Path) -> Path:
    lines = []
    for k, (x, y, t) in enumerate([(0.0, 0.0, 0.0), (1.0, 0.0, 0.5), (1.0, 1.0, 1.0)]):
        lines.append(f"VERTEX_SE2 {10 + k} {x} {y} {t}")
        # logged robot pose (x, y, t), laser mounted 0.2 m ahead of it
        c, s = np.cos(t), np.sin(t)
        lines.append(_SCAN.format(lx=x + 0.2 * c, ly=y + 0.2 * s, lt=t, x=x, y=y, t=t, ts=k))
    lines += ["#SEQUENTIAL EDGES",
              "EDGE_SE2 10 11 1.0 0.0 0.5 500 0 0 500 0 5000",
              "EDGE_SE2 11 12 0.5 0.8 0.5 500 1 2 500 3 5000",
              "#LOOP EDGES",
              "EDGE_SE2 10 12 1.0 1.0 1.0 100 0 0 100 0 1000"]
    return _write(tmp_path / "g.g2o.gz", lines)


def test_vertices_edges_and_loop_section(tmp_path: Path) -> None:
    g = read_g2o(_graph(tmp_path))
    assert g.ids.tolist() == [10, 11, 12]
    assert g.edges.i.tolist() == [0, 1, 0] and g.edges.j.tolist() == [1, 2, 2]
    assert g.loop.tolist() == [False, False, True]
    np.testing.assert_allclose(g.edges.info[1], [[500, 1, 2], [1, 500, 3], [2, 3, 5000]])
    assert g.scan_vertex.tolist() == [0, 1, 2]


def test_scans_move_with_their_vertex_and_keep_the_laser_mount(tmp_path: Path) -> None:
    path = _graph(tmp_path)
    moved = read_g2o(path).poses + np.array([0.0, 3.0, 0.0])
    moved[2, 2] = 0.0
    s = vertex_scans(path, moved)
    np.testing.assert_allclose(s.poses[2], [1.2, 4.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(vertex_scans(path).poses[1],
                               [1.0 + 0.2 * np.cos(0.5), 0.2 * np.sin(0.5), 0.5], atol=1e-9)
    assert s.returns()[0].tolist() == [True, True, False]  # 50.0 is the scan's no-return value


@pytest.mark.parametrize("line, match", [
    ("EDGE_SE2 10 99 1 0 0 1 0 0 1 0 1", "unknown vertex"),
    ("EDGE_SE2 10 11 1 0 0 1 0 0 1 0", "needs 12 fields"),
    ("VERTEX_SE2 10 0 0 0", "repeated"),
    ("VERTEX_SE2 13 0 nan 0", "not finite"),
])
def test_malformed_graphs_name_the_problem(tmp_path: Path, line: str, match: str) -> None:
    path = _write(tmp_path / "bad.g2o.gz",
                  ["VERTEX_SE2 10 0 0 0", "VERTEX_SE2 11 1 0 0", line])
    with pytest.raises(LogError, match=match):
        read_g2o(path)


def test_scan_before_any_vertex_is_an_error(tmp_path: Path) -> None:
    path = _write(tmp_path / "s.g2o.gz", [_SCAN.format(lx=0, ly=0, lt=0, x=0, y=0, t=0, ts=0)])
    with pytest.raises(LogError, match="before any VERTEX_SE2"):
        read_g2o(path)


def test_killian_vertices_are_already_optimal(data_file: Callable[[str], Path]) -> None:
    path = data_file("mit-killian/killian.g2o.gz")
    g = read_g2o(path)
    assert (len(g.ids), len(g.edges), int(g.loop.sum())) == (3873, 4987, 1115)
    poses, report = optimize(g.poses, g.edges, init="none")
    assert report.chi2_final <= report.chi2_initial < 1.01 * report.chi2_final
    assert np.abs(poses[:, :2] - g.poses[:, :2]).max() < 0.05
    s = vertex_scans(path)
    assert len(s) == 3873 and s.ranges.shape[1] == 180
