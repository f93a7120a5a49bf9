"""Pairwise contour matching (paper section IV.E): flip, edge / gradient / height scores, transform search."""
from reassembly.matching.config import MatchConfig
from reassembly.matching.edge import edge_score
from reassembly.matching.edgeset import EdgeSet, edge_set_from_contour, edge_set_from_profile
from reassembly.matching.flip import complement_gradients, flip_profile
from reassembly.matching.gradient import gradient_score, local_gradient_score, orientation_histogram
from reassembly.matching.height import complementary_distance, height_range_ratio, height_score, profile_extrema
from reassembly.matching.pairwise import (
    PairMatch,
    ScoreBreakdown,
    match_edge_sets,
    match_pair,
    match_profiles,
    score_transform,
)

__all__ = [
    "EdgeSet", "MatchConfig", "PairMatch", "ScoreBreakdown", "complement_gradients", "complementary_distance",
    "edge_score", "edge_set_from_contour", "edge_set_from_profile", "flip_profile", "gradient_score",
    "height_range_ratio", "height_score", "local_gradient_score", "match_edge_sets", "match_pair", "match_profiles",
    "orientation_histogram", "profile_extrema", "score_transform",
]
