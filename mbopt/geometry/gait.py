"""Leg kinematics of the millipede gait (thesis eqs 2.1-2.4).

Each leg tip turns with angular speed ``omega`` on a circle of radius ``r``; rolling
without slipping (``v_c = v_o + omega x r_oc = 0``) gives the body a forward speed
``v = omega r`` (eq 2.4). Adjacent legs of a wave of ``n`` legs are phase shifted by
``2 pi / n`` (eq 2.2), and the leg tips trace the metachronal wave
``sin(2 pi (x - c t) / k)`` (eq 2.1). The gait drives the moving target of the head
along the path: ``s*(t) = s0 + v t``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mbopt._validate import count, positive, real

__all__ = ["Gait"]


@dataclass(frozen=True)
class Gait:
    """A metachronal gait.

    Parameters
    ----------
    omega : float
        Leg angular speed (> 0), nondimensional.
    radius : float
        Distance ``r_oc`` from the leg's pivot to its tip (> 0).
    legs_per_wave : int
        ``n`` in eq 2.2 (>= 2).
    wavelength : float
        ``k`` in eq 2.1 (> 0).
    s0 : float
        Start of the head on the path.

    Examples
    --------
    >>> g = Gait(omega=0.05, radius=0.1, legs_per_wave=4, wavelength=0.25)
    >>> round(g.speed, 6), round(g.phase, 6)
    (0.005, 1.570796)
    """

    omega: float
    radius: float
    legs_per_wave: int = 4
    wavelength: float = 0.25
    s0: float = 0.0

    def __post_init__(self) -> None:
        positive("omega", self.omega)
        positive("radius", self.radius)
        count("legs_per_wave", self.legs_per_wave, minimum=2)
        positive("wavelength", self.wavelength)
        real("s0", self.s0)

    @property
    def speed(self) -> float:
        """Forward speed ``v = omega r`` (eq 2.4)."""
        return self.omega * self.radius

    @property
    def phase(self) -> float:
        """Phase shift between adjacent legs, ``2 pi / n`` (eq 2.2)."""
        return 2.0 * math.pi / self.legs_per_wave

    @property
    def wave_speed(self) -> float:
        """Speed ``c`` of the metachronal wave: one wavelength per leg period."""
        return self.wavelength * self.omega / (2.0 * math.pi)

    def target(self, t: ArrayLike) -> NDArray[np.float64]:
        """Moving target ``s*(t) = s0 + v t`` on the path.

        Parameters
        ----------
        t : array_like
            Times.

        Returns
        -------
        ndarray
            Arclength of the target.
        """
        return np.asarray(self.s0 + self.speed * np.asarray(t, dtype=float))

    def leg_tips(self, x: ArrayLike, t: float) -> NDArray[np.float64]:
        """Metachronal profile of the leg tips ``sin(2 pi (x - c t) / k)`` (eq 2.1).

        Parameters
        ----------
        x : array_like
            Positions along the body.
        t : float
            Time.

        Returns
        -------
        ndarray
            Normalised tip heights in ``[-1, 1]``.
        """
        xa = np.asarray(x, dtype=float)
        return np.asarray(np.sin(2 * np.pi * (xa - self.wave_speed * t) / self.wavelength))
