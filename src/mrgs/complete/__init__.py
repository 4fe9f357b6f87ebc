"""Complete-map generation (the seed's §4.3): the merge tree and the one renderer.

- :mod:`~mrgs.complete.tree`: the incremental merge tree of verified pairwise fusions, which
  keeps robot-to-robot transforms and renders the complete map from the original maps.
- :mod:`~mrgs.complete.mosaic`: the one renderer that draws several grids into one frame
  (``mrgs fuse``, ``mrgs merge``, the tree, the mission's agreement check, the dashboard).
- :mod:`~mrgs.complete.footprint`: teammates' bodies cleared from a rendered complete map.

Nothing is imported here, so that :mod:`mrgs.fusion` can use the renderer without loading
the tree.
"""
