"""Two sites of three robot processes linked by two ``mrgs router`` processes over a
1 Mbit/s link with 10 % loss, cut and healed (:mod:`mrgs.bench.faults_sites`)."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest

from mrgs.bench.faults import FaultResult
from mrgs.bench.faults_sites import LOG, SITES

pytestmark = [pytest.mark.netns, pytest.mark.slow]


def test_two_sites_converge_through_routers_and_each_keeps_working_while_cut(
        run_fault: Callable[[str], FaultResult], data_file: Callable[[str], Path]) -> None:
    data_file(LOG)   # skips without the shared data
    res = run_fault("two-site")
    x = res.extra
    # while the link was down, each site converged on its own
    assert set(x["site_converge_while_cut_s"]) == set(SITES)
    # every byte between the sites crossed the routers' link; almost none while it was down
    assert x["wan_bytes_before_cut"] > 0 and x["wan_bytes_after_heal"] > 0
    assert x["wan_bytes_while_cut"] < 0.02 * x["wan_bytes"]
    assert x["wan_bytes_per_update"] is not None and x["map_updates"] >= 6
    # the robots received more from the other site than crossed the link (headers and
    # retransmissions included): each message crossed once and the router fanned it out
    assert x["fanout"] > 1.0
    # the peers of a site talk directly; each router holds its three peers and the other
    for robots in (r for _, r in SITES.values()):
        for robot in robots:
            assert x["direct_site_links"][robot] == sorted(set(robots) - {robot})
    for router in (r for r, _ in SITES.values()):
        assert x["router_sessions"][router] == {"peer": 3, "router": 1}
