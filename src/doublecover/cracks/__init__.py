"""Stage 2, the crack network and the crack graph G_c.

- :mod:`.io` reads crack maps (PNG/JPG images, ``.mat`` skeletons, ``.npy``
  masks, GeoJSON); :mod:`.raster`, :mod:`.tiles`, :mod:`.pixels` and
  :mod:`.skeleton` turn raster maps into crack polylines, :mod:`.rasterize`
  draws polylines into masks;
- :mod:`.generator` makes synthetic, seeded crack networks;
- :mod:`.simplify` is the optimal min-# a-covering polyline simplification;
- :mod:`.graph` partitions the network into branches and builds G_c.
"""

from __future__ import annotations

from doublecover.cracks.generator import generate_crack_network
from doublecover.cracks.graph import CrackEdge, CrackGraph, branch_curvature, build_crack_graph
from doublecover.cracks.io import load_crack_map
from doublecover.cracks.simplify import min_node_cover

__all__ = ["CrackEdge", "CrackGraph", "branch_curvature", "build_crack_graph",
           "generate_crack_network", "load_crack_map", "min_node_cover"]
