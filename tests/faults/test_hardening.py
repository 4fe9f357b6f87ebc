"""Hardening scenarios on real robot processes (:mod:`mrgs.bench.faults_hardening`)."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest

from mrgs.bench.faults import FaultResult, run_scenario

pytestmark = [pytest.mark.netns, pytest.mark.slow]


def test_a_restart_with_the_clock_ten_years_back_is_accepted(
        run_fault: Callable[[str], FaultResult]) -> None:
    res = run_fault("clock-back")
    assert res.extra["status_time_behind_s"] > 9 * 365 * 86400  # the clock really was back
    assert res.extra["epoch_grew"] and res.extra["stale_epoch_after"] == 0
    assert res.extra["held_at_restart"] == ["r1", "r2"]   # teammates' maps back at once


def test_an_unsigned_flood_of_invented_robots_leaves_no_state(
        run_fault: Callable[[str], FaultResult]) -> None:
    res = run_fault("flood")
    assert res.extra["flood"]["sent"] >= 10_000 and res.extra["flood"]["names"] >= 100
    assert res.extra["ghost_free"], res.extra["why"]
    assert all(set(p) <= {"r1", "r2", "r3"} for p in res.extra["peers"].values())
    assert res.extra["rejected_total"] >= 10_000


def test_a_short_soak_keeps_memory_flat_and_status_bounded(netns_ok: None, tmp_path: Path
                                                            ) -> None:
    """CI's version of the soak benchmark (the benchmark runs 30 minutes; in one minute
    the status's bounded tables are still filling, so only their bound is checked)."""
    from mrgs.bench.faults_hardening import FLAT, STATUS_BOUND

    res = run_scenario("soak", tmp_path, soak_minutes=1.0)
    assert res.alive and res.converged, res.reason
    assert res.extra["samples"] >= 8
    assert all(g is not None and g <= FLAT for g in res.extra["rss_growth"].values())
    assert res.extra["status_max_bytes"] <= STATUS_BOUND
