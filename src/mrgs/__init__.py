"""mrgs: multi-robot occupancy-grid sharing and fusion over unreliable ad hoc networks.

A Python reimplementation and extension of G. S. Martins, "A Cooperative SLAM
Framework with Efficient Information Sharing over Mobile Ad Hoc Networks" (2014).

``Pose2`` and ``OccupancyGrid`` are loaded on first use, so that ``import mrgs`` (and the
command-line parser) does not pay for numpy.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from mrgs.errors import MrgsError

if TYPE_CHECKING:
    from mrgs.geometry import Pose2
    from mrgs.grid import OccupancyGrid

__version__ = "0.1.0"

__all__ = ["MrgsError", "OccupancyGrid", "Pose2", "__version__"]


def __getattr__(name: str) -> Any:
    if name == "Pose2":
        from mrgs.geometry import Pose2

        return Pose2
    if name == "OccupancyGrid":
        from mrgs.grid import OccupancyGrid

        return OccupancyGrid
    raise AttributeError(f"module 'mrgs' has no attribute {name!r}")
