"""Distances between robot bodies and obstacles with their time derivatives: the pair set
(`pair_set.py`, tables in `tables.py`), its point path for robot spheres
(`sphere_path.py`) and its feature path for other bodies (`feature_path.py`: the closest
points in `closest_points.py`, the features holding them in `pair_features.py`), the exact
distances of moving features (`feature_distance.py`, on the jets of `jets.py`) and the band
that fades the curvature term near a feature switch (`switch_band.py`)."""

from invqp.constraints.pairs.pair_set import PairConstraint, PairSet
from invqp.constraints.pairs.sphere_path import closest_features
from invqp.constraints.pairs.tables import CORE_CONTACT, DistanceJets

__all__ = ["CORE_CONTACT", "DistanceJets", "PairConstraint", "PairSet", "closest_features"]
