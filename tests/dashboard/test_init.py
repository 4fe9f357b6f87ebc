"""The public names of mrgs.dashboard."""

from __future__ import annotations

from mrgs import dashboard


def test_all_names_are_public_and_present() -> None:
    assert sorted(dashboard.__all__) == sorted(
        n for n in vars(dashboard) if not n.startswith("_")
        and n not in {"annotations", "app", "compose", "feed", "report", "series", "server",
                      "sources",
                      "state", "tiles", "traffic"})
    for name in dashboard.__all__:
        assert getattr(dashboard, name) is not None
