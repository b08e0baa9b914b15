"""Planar substrate curves and the legs' gait (chapter 5 groundwork)."""

from mbopt.geometry.curves import PlanarCurve
from mbopt.geometry.gait import Gait

__all__ = ["Gait", "PlanarCurve"]
