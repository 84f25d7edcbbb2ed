"""Stage 2, the crack network and the crack graph G_c.

- :mod:`.io` reads crack maps (PNG/JPG images, ``.mat`` skeletons, GeoJSON);
- :mod:`.generator` makes synthetic, seeded crack networks;
- :mod:`.simplify` is the optimal min-# a-covering polyline simplification;
- :mod:`.graph` partitions the network into branches and builds G_c.
"""

from __future__ import annotations

from doublecover.cracks.graph import CrackEdge, CrackGraph, build_crack_graph

__all__ = ["CrackEdge", "CrackGraph", "build_crack_graph"]
