"""RIHS01 hashes against values published by ROS 2 itself."""

from __future__ import annotations

import pytest

from mrgs.errors import ConfigError
from mrgs.ros2.keys import Distro
from mrgs.ros2.typehash import TYPE_HASH_NOT_SUPPORTED, type_hash

from .standin import PUBLISHED_HASHES


@pytest.mark.parametrize("distro", [Distro.JAZZY, Distro.KILTED, Distro.ROLLING])
@pytest.mark.parametrize("msgtype", sorted(PUBLISHED_HASHES))
def test_published_hashes(distro: Distro, msgtype: str) -> None:
    assert type_hash(msgtype, distro) == PUBLISHED_HASHES[msgtype]


def test_string_hash_from_design_md() -> None:
    assert type_hash("std_msgs/msg/String", "jazzy") == (
        "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18")


def test_humble_has_no_type_hash() -> None:
    assert type_hash("nav_msgs/msg/OccupancyGrid", "humble") == TYPE_HASH_NOT_SUPPORTED
    assert TYPE_HASH_NOT_SUPPORTED == "TypeHashNotSupported"


def test_errors() -> None:
    with pytest.raises(ConfigError, match="distribution"):
        type_hash("nav_msgs/msg/OccupancyGrid", "iron_man")
    with pytest.raises(ConfigError, match="no message type"):
        type_hash("nav_msgs/msg/NoSuchThing", "jazzy")
