"""Names the command parsers offer as choices, without importing what they name.

Building the parser must not load the implementations (OpenCV, numba, the fusion
stack), so the names live here; tests check them against the implementations'
registries (``mrgs.fusion.METHODS``).
"""

from __future__ import annotations

__all__ = ["FUSION_METHODS"]

#: Keys of :data:`mrgs.fusion.METHODS`, the alignment methods ``--method`` accepts
#: besides ``auto``.
FUSION_METHODS: tuple[str, ...] = ("hough", "features")
