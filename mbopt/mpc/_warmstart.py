"""Warm-start bookkeeping of the receding-horizon controllers of model A.

:class:`mbopt.mpc.nmpc.NonlinearMpc` and :class:`mbopt.mpc.rti.RealTimeIteration`
keep the same state between steps: the gains applied on the previous interval (the
start of the rate limit and a parameter of the next NLP), the previous solution of the
horizon NLP (shifted by one interval to start the next step) and, for Ipopt, its
multipliers. A successful step stores its solution and applies the first interval of
its plan (clipped to the bounds); a failed step applies the previous plan shifted (or
the previous gains held, when there is none) and keeps that shifted plan as the next
starting point. :class:`WarmStart` holds that state and those rules, once.
"""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray


class HorizonNlpLike(Protocol):
    """What the warm start needs of :class:`mbopt.mpc.nmpc.HorizonNlp` (typing only, so
    this module does not import the NLP module that imports it)."""

    N: int
    problem: Any

    def shift(self, z: NDArray[np.float64], lam_g: NDArray[np.float64] | None = None,
              lam_x: NDArray[np.float64] | None = None
              ) -> tuple[NDArray[np.float64], NDArray[np.float64] | None,
                         NDArray[np.float64] | None]:
        """Shift a solution by one interval."""

    def split(self, z: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """States and gains of a variable vector."""


__all__ = ["HorizonNlpLike", "WarmStart"]


class WarmStart:
    """Previous gains, previous solution and multipliers of a horizon NLP.

    Parameters
    ----------
    nlp : HorizonNlp
        The NLP whose solutions are kept (its :meth:`~HorizonNlp.shift` and
        :meth:`~HorizonNlp.split`, and its problem's bounds and nominal gains).

    Attributes
    ----------
    alpha_prev : ndarray, shape (2,)
        Gains applied on the previous interval.
    z, lam_g, lam_x : ndarray or None
        Previous solution and its multipliers (``None``: none kept).
    """

    def __init__(self, nlp: HorizonNlpLike) -> None:
        self.nlp = nlp
        self.alpha_prev: NDArray[np.float64] = np.zeros(2)
        self.z: NDArray[np.float64] | None = None
        self.lam_g: NDArray[np.float64] | None = None
        self.lam_x: NDArray[np.float64] | None = None
        self.reset()

    def reset(self, alpha: ArrayLike | None = None) -> None:
        """Forget the solution; ``alpha`` is the control applied before the first step.

        Parameters
        ----------
        alpha : array_like, optional
            Default the problem's ``alpha_nominal``.
        """
        nominal = self.nlp.problem.alpha_nominal
        self.alpha_prev = np.asarray(nominal if alpha is None else alpha, dtype=float).copy()
        self.z = self.lam_g = self.lam_x = None

    @property
    def first(self) -> bool:
        """Whether no solution is kept (the next step starts cold)."""
        return self.z is None

    def shifted(self) -> tuple[NDArray[np.float64] | None, NDArray[np.float64] | None,
                               NDArray[np.float64] | None]:
        """The kept solution and multipliers shifted by one interval.

        Returns
        -------
        z0, lam_g, lam_x : ndarray or None
            Shifted copies (``None`` for what is not kept).
        """
        if self.z is None:
            return None, None, None
        return self.nlp.shift(self.z, self.lam_g, self.lam_x)

    def accept(self, z: NDArray[np.float64], lam_g: NDArray[np.float64] | None = None,
               lam_x: NDArray[np.float64] | None = None) -> NDArray[np.float64]:
        """Keep a step's solution; return its plan of gains, clipped to the bounds.

        Parameters
        ----------
        z : ndarray
            The solution.
        lam_g, lam_x : ndarray, optional
            Its multipliers (``None``: not kept).

        Returns
        -------
        ndarray, shape (N, 2)
            The planned gains.
        """
        self.z, self.lam_g, self.lam_x = z, lam_g, lam_x
        pb = self.nlp.problem
        return np.clip(self.nlp.split(z)[1], pb.lower, pb.upper)

    def reject(self, z0: NDArray[np.float64] | None) -> NDArray[np.float64]:
        """A failed step: keep its starting point, forget the multipliers.

        Parameters
        ----------
        z0 : ndarray or None
            The step's starting point (the previous solution shifted), if any.

        Returns
        -------
        ndarray, shape (N, 2)
            The plan to apply: that of ``z0``, or the previous gains held.
        """
        self.z, self.lam_g, self.lam_x = z0, None, None
        if z0 is None:
            return np.tile(self.alpha_prev, (self.nlp.N, 1))
        return self.nlp.split(z0)[1]

    def advance(self, plan: NDArray[np.float64]) -> NDArray[np.float64]:
        """Apply the first interval of a plan: it becomes the previous gains.

        Parameters
        ----------
        plan : ndarray, shape (N, 2)
            Planned gains.

        Returns
        -------
        ndarray, shape (2,)
            The applied gains (a copy).
        """
        self.alpha_prev = plan[0].copy()
        return plan[0].copy()
