"""The public names of mrgs.dashboard."""

from __future__ import annotations

from types import ModuleType

from mrgs import dashboard


def test_all_names_are_public_and_present() -> None:
    assert sorted(dashboard.__all__) == sorted(
        n for n, v in vars(dashboard).items() if not n.startswith("_")
        and n != "annotations" and not isinstance(v, ModuleType))
    for name in dashboard.__all__:
        assert getattr(dashboard, name) is not None
