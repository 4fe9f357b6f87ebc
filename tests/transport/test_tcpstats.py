"""Per-link TCP byte counters from ``ss`` output, summed across samples and reconnections."""

from __future__ import annotations

import socket

import pytest
from hypothesis import given
from hypothesis import strategies as st

from mrgs.transport.tcpstats import LinkBytes, SocketBytes, normalize, parse_ss, read_sockets

SS = """\
0      0          10.77.2.4:7447    10.77.2.8:53938
\t bbr wscale:10,10 rto:216 mss:1448 bytes_sent:51096 bytes_retrans:2721 bytes_acked:9583 \
bytes_received:3762 segs_out:1701
0      0      [::ffff:10.77.0.4]:7447 [::ffff:10.77.0.1]:40001
\t cubic bytes_sent:10 bytes_acked:10 bytes_received:20 segs_out:3
0      0               [::1]:7447            [::1]:5000
\t cubic rto:204 segs_out:1
"""


def test_parse_reads_both_ends_and_the_counters() -> None:
    socks = parse_ss(SS)
    assert socks == [
        SocketBytes("10.77.2.4:7447", "10.77.2.8:53938", 51096, 3762, 2721),
        SocketBytes("10.77.0.4:7447", "10.77.0.1:40001", 10, 20, 0),
        SocketBytes("::1:7447", "::1:5000", 0, 0, 0),   # no counters yet: zeros
    ]


def test_normalize_matches_zenoh_locators_and_ss_columns() -> None:
    assert normalize("tcp/10.0.0.1:7447") == normalize("10.0.0.1:7447") == "10.0.0.1:7447"
    assert normalize("tcp/[::ffff:10.0.0.1]:7447") == "10.0.0.1:7447"
    assert normalize("tcp/[fe80::1]:7447") == "fe80::1:7447"


def test_totals_add_growth_and_keep_the_bytes_of_a_closed_socket() -> None:
    link = ("10.0.0.1:7447", "10.0.0.2:5000")
    owners = {link: "z1"}
    totals = LinkBytes()
    totals.sample([SocketBytes(*link, 100, 50, 1)], owners)
    totals.sample([SocketBytes(*link, 160, 70, 1)], owners)
    assert totals.totals() == {"z1": {"bytes_sent": 160, "bytes_received": 70,
                                      "bytes_retrans": 1}}
    # closed, then a new socket on the same ports starts from zero again
    totals.sample([], owners)
    totals.sample([SocketBytes(*link, 30, 5, 0)], owners)
    assert totals.totals()["z1"] == {"bytes_sent": 190, "bytes_received": 75,
                                     "bytes_retrans": 1}


def test_sockets_of_no_known_link_are_ignored() -> None:
    totals = LinkBytes()
    totals.sample([SocketBytes("1.1.1.1:1", "2.2.2.2:2", 999, 999, 0)], {})
    assert totals.totals() == {}


@given(st.lists(st.integers(0, 10_000), min_size=1, max_size=20))
def test_totals_never_decrease(counts: list[int]) -> None:
    link = ("a:1", "b:2")
    totals = LinkBytes()
    seen = 0
    for c in counts:
        totals.sample([SocketBytes(*link, c, c, 0)], {link: "z"})
        now = totals.totals()["z"]["bytes_sent"]
        assert now >= seen
        seen = now
    assert seen >= max(counts)


def test_a_real_socket_pair_is_counted_from_the_kernel() -> None:
    server = socket.create_server(("127.0.0.1", 0))
    port = server.getsockname()[1]
    client = socket.create_connection(("127.0.0.1", port))
    conn, _ = server.accept()
    try:
        client.sendall(b"x" * 5000)
        got = 0
        while got < 5000:
            got += len(conn.recv(65536))
        socks = read_sockets()
        if socks is None:
            pytest.skip("no ss command here")
        local = f"127.0.0.1:{client.getsockname()[1]}"
        mine = [s for s in socks if s.local == local and s.remote == f"127.0.0.1:{port}"]
        assert mine and mine[0].bytes_sent >= 5000
    finally:
        for s in (client, conn, server):
            s.close()
