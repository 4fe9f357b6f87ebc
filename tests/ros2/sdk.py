"""The independent rmw_zenoh client ``zenoh-ros2-sdk``, run offline, for interop tests.

The SDK finds message definitions in a local registry folder and otherwise clones
ROS 2 interface repositories at run time. :func:`offline_sdk` writes the ``.msg``
files it needs from rosbags' Jazzy typestore (an implementation independent of both
the SDK and mrgs) and makes any attempt to clone fail the test.

Known bugs of the SDK that the tests work around (they are its, not mrgs'):

* its "transient local" publisher keeps no cache: publish periodically, as slam_toolbox
  does with its map;
* its late-joiner query mangles topics of more than one name segment: start its
  subscriber before mrgs publishes.
"""

from __future__ import annotations

import socket
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import pytest

ROUTER_MODE = '"router"'


def _msg_type(node: tuple[Any, Any]) -> str:
    """A rosbags field type as ``.msg`` text (``int8[]``, ``geometry_msgs/Pose``...)."""
    from rosbags.typesys.base import Nodetype

    kind, arg = node
    if kind == Nodetype.BASE:
        name, bound = arg
        return f"{name}<={bound}" if bound else str(name)
    if kind == Nodetype.NAME:
        pkg, _, name = str(arg).split("/")
        return f"{pkg}/{name}"
    inner, size = arg
    if kind == Nodetype.ARRAY:
        return f"{_msg_type(inner)}[{size}]"
    return f"{_msg_type(inner)}[<={size}]" if size else f"{_msg_type(inner)}[]"


def write_msg_definitions(root: Path, msgtype: str) -> list[Path]:
    """``<root>/<pkg>/msg/<Type>.msg`` for ``msgtype`` and every type it uses (Jazzy)."""
    from rosbags.typesys import Stores, get_typestore
    from rosbags.typesys.base import Nodetype

    store = get_typestore(Stores.ROS2_JAZZY)
    written: list[Path] = []
    todo, done = [msgtype], set()
    while todo:
        name = todo.pop()
        if name in done:
            continue
        done.add(name)
        consts, fields = store.fielddefs[name]
        lines = [f"{ctype} {cname}={value}" for cname, ctype, value in consts]
        for fname, node in fields:
            lines.append(f"{_msg_type(node)} {fname}")
            inner = node[1][0] if node[0] in (Nodetype.ARRAY, Nodetype.SEQUENCE) else node
            if inner[0] == Nodetype.NAME:
                todo.append(inner[1])
        pkg, sub, base = name.split("/")
        path = root / pkg / sub / f"{base}.msg"
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text("\n".join(lines) + "\n")
        written.append(path)
    return written


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def open_router(port: int) -> Any:
    """A Zenoh router on loopback, as ``rmw_zenohd`` is on a ROS 2 robot."""
    import zenoh

    conf = zenoh.Config()
    conf.insert_json5("mode", ROUTER_MODE)
    conf.insert_json5("listen/endpoints", f'["tcp/127.0.0.1:{port}"]')
    conf.insert_json5("scouting/multicast/enabled", "false")
    return zenoh.open(conf)


@contextmanager
def offline_sdk(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                msgtypes: tuple[str, ...]) -> Iterator[Any]:
    """The ``zenoh_ros2_sdk`` module with a local registry of ``msgtypes`` and no network.

    Its one session (a process-wide singleton) is closed afterwards.
    """
    # GitPython, which the SDK imports, must not need a git binary: nothing is cloned.
    monkeypatch.setenv("GIT_PYTHON_REFRESH", "quiet")
    import zenoh_ros2_sdk as sdk
    from zenoh_ros2_sdk import _cache, message_registry
    from zenoh_ros2_sdk.session import ZenohSession

    registry = tmp_path / "sdk_registry"
    for t in msgtypes:
        write_msg_definitions(registry, t)

    def no_network(*args: object, **kwargs: object) -> str:
        raise AssertionError(f"zenoh-ros2-sdk tried to fetch message definitions: {args}")

    monkeypatch.setenv("ZENOH_ROS2_SDK_CACHE", str(tmp_path / "sdk_cache"))
    for name in ("ROS_DOMAIN_ID", "ZENOH_CONFIG_OVERRIDE", "ZENOH_SESSION_CONFIG_URI"):
        monkeypatch.delenv(name, raising=False)   # domain 0 and the SDK's own config
    monkeypatch.setattr(_cache, "clone_to_cache", no_network)
    monkeypatch.setattr(message_registry, "clone_to_cache", no_network)
    monkeypatch.setattr(message_registry, "_registry",
                        message_registry.MessageRegistry(str(registry)))
    monkeypatch.setattr(ZenohSession, "_instance", None)
    try:
        yield sdk
    finally:
        if ZenohSession._instance is not None:
            ZenohSession._instance.close()
