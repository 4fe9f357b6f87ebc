"""Fault tests: real ``mrgs robot`` processes in network namespaces (needs root).

Each test runs one scenario of :mod:`mrgs.bench.faults` in a fresh
:class:`~mrgs.netlab.NetLab` (torn down, processes killed, even on failure) and asserts
on the figures it measured.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest

from mrgs.bench.faults import FaultResult, run_scenario


@pytest.fixture
def run_fault(netns_ok: None, tmp_path: Path) -> Callable[[str], FaultResult]:
    """Run one fault scenario under ``tmp_path`` and check the common promises.

    Every scenario must end with no robot process dead, every good map kept and the
    team converged (:func:`mrgs.node.mission.convergence`).
    """

    def run(name: str) -> FaultResult:
        res = run_scenario(name, tmp_path)
        assert res.alive, f"{name}: a robot process died ({res.reason})"
        assert res.converged, f"{name}: the team did not converge: {res.reason}"
        assert res.converge_s is not None
        return res

    return run
