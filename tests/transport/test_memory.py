"""The in-memory hub: delivery, queries, liveliness, loss, partitions, byte accounting."""

from __future__ import annotations

import pytest
import zenoh
from hypothesis import given
from hypothesis import strategies as st

from mrgs.errors import ConfigError, TransportError
from mrgs.transport import MemoryHub, Query, Sample, TeamKeys, key_matches

KEYS = TeamKeys("t")


def test_publish_reaches_matching_subscribers_synchronously() -> None:
    hub = MemoryHub()
    a, b, c = hub.connect("a"), hub.connect("b"), hub.connect("c")
    got_b: list[Sample] = []
    got_c: list[Sample] = []
    b.subscribe(KEYS.all("map"), got_b.append)
    c.subscribe(KEYS.pose("a"), got_c.append)
    a.publish(KEYS.map("a"), b"m1")
    a.publish(KEYS.pose("a"), b"p1")
    assert got_b == [Sample("mrgs/t/a/map", b"m1")]
    assert got_c == [Sample("mrgs/t/a/pose", b"p1")]
    assert hub.link_bytes() == {("a", "b"): 2, ("a", "c"): 2}
    sa, sb = a.stats.snapshot(), b.stats.snapshot()
    assert sa.bytes_sent == 4 and sa.messages_sent == 2
    assert sb.received_by_channel == {"map": 2} and sb.bytes_received == 2


def test_closed_handle_stops_delivery_and_wildcard_publish_is_refused() -> None:
    hub = MemoryHub()
    a, b = hub.connect("a"), hub.connect("b")
    got: list[Sample] = []
    handle = b.subscribe("mrgs/**", got.append)
    a.publish(KEYS.map("a"), b"1")
    handle.close()
    handle.close()
    a.publish(KEYS.map("a"), b"2")
    assert [s.payload for s in got] == [b"1"]
    with pytest.raises(TransportError, match="concrete key"):
        a.publish("mrgs/t/*/map", b"x")
    with pytest.raises(TransportError, match="already has"):
        hub.connect("a")


def test_queryable_answers_get_and_foreign_keys_are_filtered() -> None:
    hub = MemoryHub()
    a, b = hub.connect("a"), hub.connect("b")
    asked: list[Query] = []

    def answer(query: Query) -> list[tuple[str, bytes]]:
        asked.append(query)
        return [(f"{KEYS.map('a')}/tile/0", b"t0"), (KEYS.pose("a"), b"not in query")]

    a.declare_queryable(KEYS.map_query("a"), answer)
    replies = b.get(KEYS.map_query("a"), b"since=3")
    assert [(r.key, r.payload) for r in replies] == [("mrgs/t/a/map/tile/0", b"t0")]
    assert asked == [Query("mrgs/t/a/map/**", b"since=3")]
    assert hub.link_bytes()[("a", "b")] == 2
    assert b.get(KEYS.map_query("zz")) == []


def test_failing_callback_is_counted_not_raised() -> None:
    hub = MemoryHub()
    a, b = hub.connect("a"), hub.connect("b")

    def boom(sample: Sample) -> None:
        raise ValueError("consumer bug")

    b.subscribe("mrgs/**", boom)
    a.publish(KEYS.map("a"), b"x")
    assert b.stats.snapshot().callback_errors == 1


def test_liveliness_follows_tokens_partitions_and_close() -> None:
    hub = MemoryHub()
    a, b, c = hub.connect("a"), hub.connect("b"), hub.connect("c")
    a.declare_token(KEYS.alive("a"))
    events: list[tuple[str, str]] = []
    c.subscribe_liveliness(KEYS.all_alive(), lambda k: events.append(("join", k)),
                           lambda k: events.append(("leave", k)))
    assert events == [("join", "mrgs/t/alive/a")]
    token_b = b.declare_token(KEYS.alive("b"))
    hub.partition("a")
    hub.heal("a")
    token_b.close()
    a.close()
    assert events == [("join", "mrgs/t/alive/a"), ("join", "mrgs/t/alive/b"),
                      ("leave", "mrgs/t/alive/a"), ("join", "mrgs/t/alive/a"),
                      ("leave", "mrgs/t/alive/b"), ("leave", "mrgs/t/alive/a")]
    with pytest.raises(TransportError, match="closed"):
        a.publish(KEYS.map("a"), b"x")


def test_liveliness_without_history_reports_only_changes() -> None:
    hub = MemoryHub()
    a, c = hub.connect("a"), hub.connect("c")
    a.declare_token(KEYS.alive("a"))
    events: list[str] = []
    c.subscribe_liveliness(KEYS.all_alive(), events.append, events.append, history=False)
    assert events == []
    hub.connect("b").declare_token(KEYS.alive("b"))
    assert events == ["mrgs/t/alive/b"]


def test_partition_and_cut_block_traffic_until_healed() -> None:
    hub = MemoryHub()
    a, b, c = hub.connect("a"), hub.connect("b"), hub.connect("c")
    got: dict[str, list[bytes]] = {"b": [], "c": []}
    b.subscribe("mrgs/**", lambda s: got["b"].append(s.payload))
    c.subscribe("mrgs/**", lambda s: got["c"].append(s.payload))
    hub.cut("a", "c")
    a.publish(KEYS.map("a"), b"1")
    assert a.peers() == ["b"]
    hub.partition("a")
    a.publish(KEYS.map("a"), b"2")
    assert a.peers() == []
    hub.heal()
    a.publish(KEYS.map("a"), b"3")
    assert got == {"b": [b"1", b"3"], "c": [b"3"]}


def test_seeded_loss_is_reproducible_and_close_to_the_rate() -> None:
    def run(seed: int) -> list[bytes]:
        hub = MemoryHub(loss=0.3, seed=seed)
        a, b = hub.connect("a"), hub.connect("b")
        got: list[bytes] = []
        b.subscribe("mrgs/**", lambda s: got.append(s.payload))
        for i in range(2000):
            a.publish(KEYS.map("a"), i.to_bytes(2, "big"))
        return got

    first = run(1)
    assert first == run(1)
    assert first != run(2)
    assert 0.66 < len(first) / 2000 < 0.74
    with pytest.raises(ConfigError, match="loss"):
        MemoryHub(loss=1.0)


exprs = st.lists(st.sampled_from(["a", "b", "*", "**"]), min_size=1, max_size=4).map("/".join)
keys = st.lists(st.sampled_from(["a", "b", "c"]), min_size=1, max_size=5).map("/".join)


@given(expr=exprs, key=keys)
def test_key_matching_agrees_with_zenoh(expr: str, key: str) -> None:
    canon = str(zenoh.KeyExpr.autocanonize(expr))
    assert key_matches(expr, key) == zenoh.KeyExpr(canon).includes(key)


def test_a_closed_endpoint_can_rejoin_under_the_same_name() -> None:
    hub = MemoryHub()
    watcher = hub.connect("w")
    events: list[str] = []
    watcher.subscribe_liveliness(KEYS.all_alive(), lambda k: events.append("+" + k),
                                 lambda k: events.append("-" + k))
    first = hub.connect("r1")
    first.declare_token(KEYS.alive("r1"))
    first.close()
    again = hub.connect("r1")
    again.declare_token(KEYS.alive("r1"))
    assert events == ["+mrgs/t/alive/r1", "-mrgs/t/alive/r1", "+mrgs/t/alive/r1"]
    assert watcher.peers() == ["r1"]


def test_invented_keys_do_not_grow_the_counters() -> None:
    """Counters are per channel: 500 invented robot names and channels add no entry."""
    hub = MemoryHub()
    a, b = hub.connect("a"), hub.connect("b")
    b.subscribe("mrgs/t/**", lambda s: None)
    for i in range(500):
        a.publish(f"mrgs/t/ghost{i}/map", b"x")
        a.publish(f"mrgs/t/ghost{i}/chan{i}", b"y")
    snap = b.stats.snapshot()
    assert snap.received_by_channel == {"map": 500, "other": 500}
    assert set(a.stats.snapshot().sent_by_channel) == {"map", "other"}


def test_transport_backend_has_five_abstract_methods() -> None:
    from mrgs.transport import Transport

    assert sorted(Transport.__abstractmethods__) == ["_declare", "_put", "_query", "close",
                                                     "peers"]
