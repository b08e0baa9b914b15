"""The identification problem of chapter 6 as CasADi functions, built once.

For an experiment and a data set this builds, from one symbolic graph:

* the exact discretisation of model C on the measurement grid (matrix
  exponentials by :func:`mbopt.numerics.expm.expm_taylor`, one per
  distinct step and load state), as functions of the unknowns ``theta``;
* the weighted residual ``r(theta)`` by single shooting and its Jacobian
  (used by all methods, and for the Gauss-Newton covariance);
* an Ipopt NLP, by multiple shooting (node states as unknowns, the exact
  one-step maps as equality constraints) or by single shooting.
"""

from __future__ import annotations

import itertools
import logging
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from mbopt.errors import ConfigError
from mbopt.models.sensing import SENSING_PARAMS, SensingModel
from mbopt.identification.data import Measurements
from mbopt.identification.discretize import TimeGrid, simulate_states
from mbopt.numerics.expm import expm_taylor, squarings_for
from mbopt.identification.experiment import Experiment

__all__ = ["SensorProblem"]

log = logging.getLogger(__name__)


@dataclass
class SensorProblem:
    """Residuals and NLP of one experiment and data set.

    Parameters
    ----------
    experiment : Experiment
        The experiment.
    data : Measurements
        The measurements.
    model : SensingModel, optional
        Reuse a model already built for the experiment.

    Attributes
    ----------
    names : tuple of str
        The unknowns, in order.
    lower, upper : ndarray
        Their bounds.
    residual : casadi.Function
        ``(theta, y, scale) -> r``: weighted residuals by single shooting, with the
        measurements ``y`` (w then psi, in data order) and the two weights as
        inputs, so one problem serves every data set on the same sampling grid
        (replicate studies rebuild nothing: :meth:`with_data`).
    jacobian : casadi.Function
        ``(theta, y, scale) -> dr/dtheta``.
    """

    experiment: Experiment
    data: Measurements
    model: SensingModel | None = None
    names: tuple[str, ...] = field(init=False)
    lower: NDArray[np.float64] = field(init=False)
    upper: NDArray[np.float64] = field(init=False)
    residual: ca.Function = field(init=False)
    jacobian: ca.Function = field(init=False)
    _solvers: dict[str, Any] = field(init=False, default_factory=dict)

    def __post_init__(self) -> None:
        ex = self.experiment
        if self.model is None:
            self.model = ex.model()
        m = self.model
        self.names = ex.unknowns
        if self.data.size <= len(self.names):
            raise ConfigError(f"{self.data.size} measurements cannot determine "
                              f"{len(self.names)} unknowns; need more samples than unknowns")
        self.lower = np.array([ex.bounds[k][0] for k in self.names])
        self.upper = np.array([ex.bounds[k][1] for k in self.names])
        self.grid = TimeGrid(self.data.t, ex.t_on, ex.t_off)
        self.u0 = ex.load_vector(m)
        sensors = self.data.sensors
        self.Cw: NDArray[np.float64]
        self.Cp: NDArray[np.float64]
        self.Ce: NDArray[np.float64]
        self.Cw, self.Cp, self.Ce = m.output_matrices(sensors)
        s_idx = np.searchsorted(sensors, self.data.x)
        k_idx = self.grid.index_of(self.data.t)
        self._lin = s_idx + len(sensors) * k_idx  # column-major index into (S x nodes)
        self._set_numeric_data(self.data)
        self._y = ca.MX.sym("y", self.yvec.size)
        self._sc = ca.MX.sym("scale", 2)
        theta = ca.MX.sym("theta", len(self.names))
        self._theta = theta
        self._p = self._full_parameters(theta)
        A, B = m._jac(self._p)  # symbolic in theta
        self._maps = self._step_maps(A, B)
        X = self._shoot()
        r = self._residual_of(X)
        args = [theta, self._y, self._sc]
        self.residual = ca.Function("residual", args, [r], ["theta", "y", "scale"], ["r"])
        self.jacobian = ca.Function("residual_jacobian", args, [ca.jacobian(r, theta)],
                                    ["theta", "y", "scale"], ["J"])

    def _set_numeric_data(self, data: Measurements) -> None:
        ex = self.experiment
        sw = float(np.abs(data.w).max()) if ex.weighting == "scaled" else 1.0
        sp = 1.0
        if data.psi is not None and ex.weighting == "scaled":
            sp = float(np.abs(data.psi).max())
        if not (sw > 0 and sp > 0):
            raise ConfigError("the measurements are identically zero: nothing to fit")
        self.scale = np.array([sw, sp])
        self.yvec = np.concatenate([data.w] + ([] if data.psi is None else [data.psi]))
        self.data = data

    def with_data(self, data: Measurements) -> SensorProblem:
        """The same problem for other measurements on the same times and sensors.

        The CasADi functions and solvers are shared, not rebuilt.

        Parameters
        ----------
        data : Measurements
            New measurements with the same ``t``, ``x`` (and ``psi`` presence).

        Returns
        -------
        SensorProblem
            A new problem object (this one is unchanged).
        """
        import copy

        same = (np.array_equal(data.t, self.data.t) and np.array_equal(data.x, self.data.x)
                and (data.psi is None) == (self.data.psi is None))
        if not same:
            raise ConfigError("with_data needs measurements on the same times and sensors")
        new = copy.copy(self)
        new._set_numeric_data(data)
        return new

    @property
    def pvec(self) -> NDArray[np.float64]:
        """Numeric NLP parameter ``(y, scale)`` of the current data."""
        return np.concatenate([self.yvec, self.scale])

    def r(self, theta: NDArray[np.float64]) -> NDArray[np.float64]:
        """Weighted residuals of the current data.

        Parameters
        ----------
        theta : ndarray
            Unknowns.

        Returns
        -------
        ndarray
            Residual vector.
        """
        return np.asarray(self.residual(theta, self.yvec, self.scale)).ravel()

    def J(self, theta: NDArray[np.float64]) -> NDArray[np.float64]:
        """Jacobian of :meth:`r`.

        Parameters
        ----------
        theta : ndarray
            Unknowns.

        Returns
        -------
        ndarray, shape (m, k)
            ``dr/dtheta``.
        """
        return np.asarray(self.jacobian(theta, self.yvec, self.scale))

    # ------------------------------------------------------------------ building blocks
    def _full_parameters(self, theta: ca.MX) -> ca.MX:
        ex = self.experiment
        fixed = self.model.parameters(**ex.parameter_dict(  # type: ignore[union-attr]
            beta1=1.0, beta2=1.0, beta_mu=1.0))
        entries = []
        for i, name in enumerate(SENSING_PARAMS):
            if name in self.names:
                entries.append(theta[self.names.index(name)])
            else:
                entries.append(fixed[i])
        self._fixed = fixed
        return ca.vertcat(*entries)

    def full_parameters(self, theta: NDArray[np.float64]) -> NDArray[np.float64]:
        """The model's 8 parameters for values of the unknowns.

        Parameters
        ----------
        theta : ndarray
            Unknowns, in the order of :attr:`names`.

        Returns
        -------
        ndarray, shape (8,)
            Parameter vector of :class:`SensingModel`.
        """
        out = self._fixed.copy()
        for i, name in enumerate(self.names):
            out[SENSING_PARAMS.index(name)] = theta[i]
        return out

    def _worst_norm(self) -> float:
        """||A|| over the corners of the bound box (the discretisation must hold there)."""
        worst = 0.0
        for corner in itertools.product(*zip(self.lower, self.upper, strict=True)):
            A, _ = self.model.state_space(self.full_parameters(  # type: ignore[union-attr]
                np.asarray(corner)))
            worst = max(worst, float(np.abs(A).sum(axis=0).max()))
        return worst

    def _step_maps(self, A: ca.MX, B: ca.MX) -> dict[tuple[float, bool], tuple[ca.MX, ca.MX]]:
        nx = self.model.nx  # type: ignore[union-attr]
        a_norm = 2.0 * self._worst_norm()  # margin for interior points of the box
        Bu = ca.mtimes(B, ca.DM(self.u0))
        maps = {}
        # one exponential per step length: the top-left block of the augmented
        # exponential is expm(A h) itself, which is the map while the load is off
        for h in sorted({h for h, _ in self.grid.kinds()}):
            top = ca.horzcat(A * h, Bu * h)
            Z = ca.vertcat(top, ca.MX.zeros(1, nx + 1))
            E = expm_taylor(Z, squarings_for(a_norm * h + 1.0))
            maps[(h, True)] = (E[:nx, :nx], E[:nx, nx])
            maps[(h, False)] = (E[:nx, :nx], ca.MX.zeros(nx, 1))
        return maps

    def _shoot(self) -> list[ca.MX]:
        nx = self.model.nx  # type: ignore[union-attr]
        X = [ca.MX.zeros(nx, 1)]
        for h, on in zip(self.grid.steps, self.grid.on, strict=True):
            Phi, g = self._maps[(float(h), bool(on))]
            X.append(ca.mtimes(Phi, X[-1]) + g)
        return X

    def _residual_of(self, X: list[ca.MX]) -> ca.MX:
        Xm = ca.horzcat(*X)
        nr = self.data.w.size
        Yw = ca.vec(ca.mtimes(ca.DM(self.Cw), Xm))
        res = [(self._y[:nr] - Yw[self._lin.tolist()]) / self._sc[0]]
        if self.data.psi is not None:
            Yp = ca.vec(ca.mtimes(ca.DM(self.Cp), Xm))
            res.append((self._y[nr:] - Yp[self._lin.tolist()]) / self._sc[1])
        return ca.vertcat(*res)

    # ------------------------------------------------------------------ NLP
    def nlp_solver(self, transcription: str) -> tuple[Any, int]:
        """The Ipopt solver of one transcription, built on first use and cached.

        Parameters
        ----------
        transcription : {"multiple_shooting", "single_shooting"}
            How the dynamics enter the NLP.

        Returns
        -------
        solver, n_states : (casadi.Function, int)
            The ``nlpsol`` and the number of state unknowns after ``theta``.
        """
        if transcription in self._solvers:
            return self._solvers[transcription]  # type: ignore[no-any-return]
        th = self._theta
        opts = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes",
                "ipopt.tol": 1e-12, "ipopt.acceptable_tol": 1e-8,
                "ipopt.max_iter": self.experiment.max_iter}
        if transcription == "single_shooting":
            r = self.residual(th, self._y, self._sc)
            nlp = {"x": th, "f": 0.5 * ca.sumsqr(r), "p": ca.vertcat(self._y, self._sc)}
            solver = ca.nlpsol("identify_ss", "ipopt", nlp, opts)  # type: ignore[arg-type]
            out = (solver, 0)
        elif transcription == "multiple_shooting":
            nx = self.model.nx  # type: ignore[union-attr]
            N = len(self.grid.steps)
            S = ca.MX.sym("S", nx, N)
            X = [ca.MX.zeros(nx, 1)] + [S[:, k] for k in range(N)]
            gs = []
            for k, (h, on) in enumerate(zip(self.grid.steps, self.grid.on, strict=True)):
                Phi, g = self._maps[(float(h), bool(on))]
                gs.append(X[k + 1] - (ca.mtimes(Phi, X[k]) + g))
            r = self._residual_of(X)
            nlp = {"x": ca.vertcat(th, ca.vec(S)), "f": 0.5 * ca.sumsqr(r),
                   "g": ca.vertcat(*gs), "p": ca.vertcat(self._y, self._sc)}
            solver = ca.nlpsol("identify_ms", "ipopt", nlp, opts)  # type: ignore[arg-type]
            out = (solver, nx * N)
        else:
            raise ConfigError(f"transcription must be 'multiple_shooting' or "
                              f"'single_shooting', got {transcription!r}")
        self._solvers[transcription] = out
        return out

    def states(self, theta: NDArray[np.float64]) -> NDArray[np.float64]:
        """Node states for given unknowns (numeric, scipy's expm).

        Parameters
        ----------
        theta : ndarray
            Unknowns.

        Returns
        -------
        ndarray, shape (nodes, nx)
            States.
        """
        A, B = self.model.state_space(self.full_parameters(theta))  # type: ignore[union-attr]
        return simulate_states(A, B, self.u0, self.grid)
