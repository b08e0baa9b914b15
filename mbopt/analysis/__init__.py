"""Error norms and convergence measures."""

from mbopt.analysis.norms import h1_distance, l2_distance, shape_error

__all__ = ["h1_distance", "l2_distance", "shape_error"]
