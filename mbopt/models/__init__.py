"""Reduced-order models: A (shape tracking)."""

from mbopt.models.shape_tracking import GAIN_NAMES, ShapeTrackingModel

__all__ = ["GAIN_NAMES", "ShapeTrackingModel"]
