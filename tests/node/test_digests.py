"""Digest timing (:mod:`mrgs.node.digests`)."""

from __future__ import annotations

from mrgs.node.digests import DigestKind, DigestSchedule


def _sent(s: DigestSchedule, until: float, events: dict[float, str],
          have_map: bool = True) -> list[tuple[float, DigestKind]]:
    out = []
    for k in range(int(until * 10) + 1):
        t = k / 10
        ev = events.get(t)
        if ev == "change":
            s.changed(t)
        elif ev == "join":
            s.joined(t)
        kind = s.due(t, have_map)
        if kind is not None:
            out.append((t, kind))
    return out


def test_summaries_after_a_burst_back_off_then_come_rarely() -> None:
    s = DigestSchedule(quiet=2.0, rare=60.0)
    sent = _sent(s, 250.0, {1.0: "change", 2.0: "change", 3.0: "change"})
    assert sent[0] == (5.0, DigestKind.SUMMARY)
    # gaps 8 and 32 after the first summary (the next, 128, is past rare), then rarely
    assert [t for t, _ in sent] == [5.0, 13.0, 45.0, 105.0, 165.0, 225.0]


def test_a_change_restarts_the_back_off() -> None:
    s = DigestSchedule(quiet=2.0, rare=60.0)
    sent = _sent(s, 60.0, {1.0: "change", 6.0: "change"})
    assert [t for t, _ in sent] == [3.0, 8.0, 16.0, 48.0]


def test_a_join_brings_a_full_digest() -> None:
    s = DigestSchedule(quiet=2.0, rare=0.0, join_delay=1.0)
    sent = _sent(s, 30.0, {10.0: "join", 10.5: "join"})
    assert sent == [(11.0, DigestKind.FULL)]


def test_no_map_no_digest() -> None:
    s = DigestSchedule(rare=1.0)
    assert _sent(s, 10.0, {1.0: "change", 2.0: "join"}, have_map=False) == []
