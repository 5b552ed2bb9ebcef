"""Bridges: from supporting triplets to the catalogue of bridges and their geometry.

Owns the inference of supporting triplets for packings without a deposition history
(`triplets`), the identification of bridges as clusters of mutual stabilisations
(`catalogue`: `find_bridges`, `BridgeCatalogue`), and the geometry of each bridge: main
axis, orientation, base extension, end-to-end distance and extents (`geometry`).
"""

from .catalogue import BridgeCatalogue as BridgeCatalogue
from .catalogue import find_bridges as find_bridges
from .triplets import TripletReport as TripletReport
from .triplets import infer_supports as infer_supports
