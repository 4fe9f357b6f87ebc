"""The public surface of :mod:`mrgs.transport` is exactly its ``__all__``."""

from __future__ import annotations

from mrgs import transport


def test_all_matches_public_names() -> None:
    public = {name for name in vars(transport) if not name.startswith("_")}
    modules = {"base", "inbox", "keys", "memory", "pacing", "zenoh_config", "zenoh_transport",
               "probe", "router", "tcpstats"}
    assert set(transport.__all__) == public - modules
    for name in transport.__all__:
        assert getattr(transport, name) is not None
