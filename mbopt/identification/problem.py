"""The identification problem of chapter 6 as CasADi functions, built once.

For an experiment and a data set this builds, from one symbolic graph:

* the exact discretisation of model C on the measurement grid (matrix
  exponentials by :class:`mbopt.numerics.step_exponentials.StepExponentials`, one
  per group of nearly equal step lengths), as functions of the unknowns ``theta``;
* the weighted residual ``r(theta)`` by single shooting and its Jacobian
  (used by all methods, and for the Gauss-Newton covariance);
* an Ipopt NLP, by multiple shooting (node states as unknowns, the exact
  one-step maps as equality constraints) or by single shooting.

The loads (:mod:`mbopt.identification.inputs`) are steps, measured series or time
expressions, each piecewise constant or linear between nodes, carried as extra states
of the augmented matrix (:func:`mbopt.numerics.lti.augmented`).  With
``estimate_initial_state`` the initial modal state ``x0`` follows the parameters in
``theta`` (unknowns ``x0.a1, ..., x0.c, ...``); otherwise the beam starts at rest.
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
from mbopt.identification.data import Measurements
from mbopt.identification.discretize import simulate_loaded
from mbopt.identification.experiment import Experiment
from mbopt.identification.grid import BaseGrid, TimeGrid
from mbopt.identification.inputs import Loading
from mbopt.identification.nlp import build_nlp_solver
from mbopt.models.sensing import SENSING_PARAMS, SensingModel
from mbopt.numerics.lti import augmented
from mbopt.numerics.step_exponentials import StepExponentials

__all__ = ["SensorProblem"]

log = logging.getLogger(__name__)


def _state_labels(model: SensingModel) -> list[str]:
    """Names of the state's entries ``(a, b, c, a', b')``."""
    nw, npsi = model.nw, model.npsi
    return ([f"a{i + 1}" for i in range(nw)] + [f"b{i + 1}" for i in range(npsi)] + ["c"]
            + [f"da{i + 1}" for i in range(nw)] + [f"db{i + 1}" for i in range(npsi)])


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
        The unknowns, in order: the experiment's parameters, then (with
        ``estimate_initial_state``) the initial state's entries.
    n_params : int
        Number of parameters among :attr:`names` (the rest is the initial state).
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
    _objectives: dict[int, Any] = field(init=False, default_factory=dict)

    def __post_init__(self) -> None:
        ex = self.experiment
        if self.model is None:
            self.model = ex.model()
        m = self.model
        self.n_params = len(ex.unknowns)
        self.state_names = tuple(f"x0.{n}" for n in _state_labels(m)) \
            if ex.estimate_initial_state else ()
        self.names = ex.unknowns + self.state_names
        if self.data.size <= len(self.names):
            raise ConfigError(f"{self.data.size} measurements cannot determine "
                              f"{len(self.names)} unknowns; need more samples than unknowns")
        ns = len(self.state_names)
        self.lower = np.r_[[ex.bounds[k][0] for k in ex.unknowns], np.full(ns, -np.inf)]
        self.upper = np.r_[[ex.bounds[k][1] for k in ex.unknowns], np.full(ns, np.inf)]
        self.loading = Loading(ex.load_specs(), m, self.data.series)
        t_max = float(self.data.t.max())
        times = np.union1d(self.data.t, self.loading.sample_times(t_max))
        switches = self.loading.switches()
        self.grid = TimeGrid(times, ex.t_on, ex.t_off, switches=switches)
        self._grid_load = self.loading.segments(self.grid.nodes)
        self._grid_shapes = self.loading.shapes.copy()
        self.u0 = ex.load_vector(m)
        self._fixed = m.parameters(**ex.parameter_dict(beta1=1.0, beta2=1.0, beta_mu=1.0))
        # a first norm bound (signals normalised on the exact grid) for the radius
        self._z_norm = 2.0 * self._worst_norm()  # margin for interior points of the box
        self.base = BaseGrid(times, ex.t_on, ex.t_off, radius=0.5 / self._z_norm,
                             switches=switches)
        self._sigma, self._rho = self.loading.segments(self.base.nodes)
        self._z_norm = max(self._z_norm, 2.0 * self._worst_norm())
        sensors = self.data.sensors
        self.Cw: NDArray[np.float64]
        self.Cp: NDArray[np.float64]
        self.Ce: NDArray[np.float64]
        self.Cw, self.Cp, self.Ce = m.output_matrices(sensors)
        # outputs only at the measurement times among the nodes' times
        self._out = np.searchsorted(self.base.times, np.unique(np.round(self.data.t, 12)))
        s_idx = np.searchsorted(sensors, self.data.x)
        t_idx = np.searchsorted(self.base.times[self._out], np.round(self.data.t, 12))
        self._lin = s_idx + len(sensors) * t_idx  # column-major into (S x distinct times)
        self._set_numeric_data(self.data)
        self._y = ca.MX.sym("y", self.yvec.size)
        self._sc = ca.MX.sym("scale", 2)
        theta = ca.MX.sym("theta", len(self.names))
        self._theta = theta
        self._p = self._full_parameters(theta)
        self._x0 = theta[self.n_params:] if ns else ca.MX.zeros(m.nx, 1)
        A, B = m.jacobian_function(self._p)  # symbolic in theta
        self._maps = self._step_maps(A, B)
        X = self._shoot()
        r = self._residual_of(X)
        args = [theta, self._y, self._sc]
        self.residual = ca.Function("residual", args, [r], ["theta", "y", "scale"], ["r"])
        self.jacobian = ca.Function("residual_jacobian", args, [ca.jacobian(r, theta)],
                                    ["theta", "y", "scale"], ["J"])

    def _set_numeric_data(self, data: Measurements) -> None:
        ex = self.experiment
        wm, pm = data.w_measured, data.psi_measured
        w = data.w[wm]
        psi = data.psi[pm] if data.psi is not None else np.zeros(0)
        sw = float(np.abs(w).max(initial=0.0)) if ex.weighting == "scaled" else 1.0
        sp = 1.0
        if psi.size and ex.weighting == "scaled":
            sp = float(np.abs(psi).max())
        if not w.size:
            sw = 1.0
        if not (sw > 0 and sp > 0):
            raise ConfigError("the measurements are identically zero: nothing to fit")
        self.scale = np.array([sw, sp])
        self.yvec = np.concatenate([w, psi])
        self.n_w = int(w.size)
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
                and (data.psi is None) == (self.data.psi is None)
                and np.array_equal(data.w_measured, self.data.w_measured)
                and np.array_equal(data.psi_measured, self.data.psi_measured))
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

    def objectives(self, thetas: NDArray[np.float64]) -> NDArray[np.float64]:
        """The objective ``R = 1/2 ||r||^2`` of the current data at many points at once.

        One CasADi function ``theta -> R`` (no derivatives), built from
        :attr:`residual` on first use and mapped over the points (cached by their
        number), so a screen of many points costs a few residual evaluations' time.

        Parameters
        ----------
        thetas : ndarray, shape (n, k)
            The points, one per row.

        Returns
        -------
        ndarray, shape (n,)
            ``R`` at each (NaN where the simulation is not finite).
        """
        pts = np.asarray(thetas, dtype=float)
        n = pts.shape[0]
        if n not in self._objectives:
            th = ca.MX.sym("theta", len(self.names))
            y, sc = ca.MX.sym("y", self.yvec.size), ca.MX.sym("scale", 2)
            f = 0.5 * ca.sumsqr(self.residual(th, y, sc))
            self._objectives[n] = ca.Function("objective", [th, y, sc], [f]).map(n)
        out = np.asarray(self._objectives[n](pts.T, self.yvec, self.scale)).ravel()
        return np.where(np.isfinite(out), out, np.nan)

    # ------------------------------------------------------------------ building blocks
    def _full_parameters(self, theta: ca.MX) -> ca.MX:
        entries = []
        for i, name in enumerate(SENSING_PARAMS):
            if name in self.names:
                entries.append(theta[self.names.index(name)])
            else:
                entries.append(self._fixed[i])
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
        for i, name in enumerate(self.names[:self.n_params]):
            out[SENSING_PARAMS.index(name)] = theta[i]
        return out

    def _worst_norm(self) -> float:
        """``||[A, B S; 0, 0, I]||_1`` over the corners of the bound box (the exponentials
        must hold there)."""
        worst = 1.0 if self.loading.linear else 0.0
        lo, hi = self.lower[:self.n_params], self.upper[:self.n_params]
        for corner in itertools.product(*zip(lo, hi, strict=True)):
            A, B = self.model.state_space(self.full_parameters(  # type: ignore[union-attr]
                np.asarray(corner)))
            worst = max(worst, float(np.abs(A).sum(axis=0).max()),
                        float(np.abs(B @ self.loading.shapes).sum(axis=0).max()))
        return worst

    def _step_maps(self, A: ca.MX, B: ca.MX) -> StepExponentials:
        # one exponential per step length of the nodes, or per group of nearly equal
        # ones: applied to the augmented state (x, s) with the load's signal s on the
        # step (1 or 0 for a step load), and its slope s' for linear signals
        Bs = ca.mtimes(B, ca.DM(self.loading.shapes))
        Z = augmented(A, Bs, linear=self.loading.linear)
        maps = StepExponentials(Z, self.base.steps.tolist(), self._z_norm)
        self.n_exponentials = len(maps.groups)
        return maps

    def _aug_rows(self, k: Any) -> NDArray[np.float64]:
        """Augmented input rows ``(s, s')`` of intervals ``k`` (columns)."""
        rows = [self._sigma[k].T]
        if self.loading.linear:
            rows.append(self._rho[k].T)
        return np.vstack(rows)

    def _shoot(self) -> ca.MX:
        """Node states by single shooting, as an ``nx x nodes`` matrix."""
        nx = self.model.nx  # type: ignore[union-attr]
        X = [self._x0]
        for k, h in enumerate(self.base.steps):
            aug = ca.vertcat(X[-1], ca.DM(self._aug_rows([k])))
            X.append(self._maps.advance(aug, [float(h)])[:nx])
        return ca.horzcat(*X)

    def _defects(self, Xm: ca.MX) -> ca.MX:
        """Multiple-shooting defects ``x_{k+1} - Phi_k x_k - g_k`` of node states ``Xm``.

        All steps are advanced by one call (:meth:`StepExponentials.advance`), so the
        graph, and the build time, grow with the number of distinct exponentials, not
        with the samples.
        """
        nx = self.model.nx  # type: ignore[union-attr]
        inputs = ca.DM(self._aug_rows(np.arange(len(self.base.steps))))
        aug = ca.vertcat(Xm[:, :-1], inputs)
        nxt = self._maps.advance(aug, [float(h) for h in self.base.steps])
        return ca.vec(Xm[:, 1:] - nxt[:nx, :])

    def _outputs(self, C: NDArray[np.float64], Xm: ca.MX) -> ca.MX:
        """Outputs ``C x`` at the distinct measurement times (``rows x times``), from the
        node states ``Xm``: a time off its node is reached by the exact shift of
        :class:`BaseGrid`, applied to the output rows."""
        b = self.base
        node_of, offset = b.node_of[self._out], b.offset[self._out]
        X0 = Xm[:, node_of.tolist()]
        if not np.any(offset != 0):
            return ca.mtimes(ca.DM(C), X0)
        val, slope = self.loading.node_values(self._sigma, self._rho, b.nodes, node_of, offset)
        rows = [val.T] + ([slope.T] if self.loading.linear else [])
        aug = ca.vertcat(X0, ca.DM(np.vstack(rows)))
        return self._maps.shifted_outputs(C, aug, offset)

    def _residual_of(self, Xm: ca.MX) -> ca.MX:
        nr = self.n_w
        S = len(self.data.sensors)
        with_psi = bool(self.data.psi_measured.any())
        Y = self._outputs(np.vstack([self.Cw, self.Cp]) if with_psi else self.Cw, Xm)
        lin_w = self._lin[self.data.w_measured].tolist()
        res = []
        if nr:
            res.append((self._y[:nr] - ca.vec(Y[:S, :])[lin_w]) / self._sc[0])
        if with_psi:
            lin_p = self._lin[self.data.psi_measured].tolist()
            res.append((self._y[nr:] - ca.vec(Y[S:, :])[lin_p]) / self._sc[1])
        return ca.vertcat(*res)

    # ------------------------------------------------------------------ NLP
    @property
    def log_mask(self) -> NDArray[np.bool_]:
        """Unknowns that the NLP carries as ``log(theta)`` (those with a lower bound > 0)."""
        return np.asarray(self.lower > 0)

    def to_nlp(self, theta: NDArray[np.float64]) -> NDArray[np.float64]:
        """NLP variables ``u`` of unknowns ``theta`` (``log`` where :attr:`log_mask`).

        Parameters
        ----------
        theta : ndarray
            Unknowns inside their bounds.

        Returns
        -------
        ndarray
            ``u``.
        """
        th = np.asarray(theta, dtype=float)
        return np.where(self.log_mask, np.log(np.where(self.log_mask, th, 1.0)), th)

    def from_nlp(self, u: NDArray[np.float64]) -> NDArray[np.float64]:
        """Unknowns of NLP variables ``u``, clipped to the bounds (``exp(log(b))`` can
        miss ``b`` by a rounding error).

        Parameters
        ----------
        u : ndarray
            NLP variables.

        Returns
        -------
        ndarray
            ``theta``.
        """
        ua = np.asarray(u, dtype=float)
        th = np.where(self.log_mask, np.exp(np.where(self.log_mask, ua, 0.0)), ua)
        return np.clip(th, self.lower, self.upper)

    def nlp_solver(self, transcription: str) -> tuple[Any, int]:
        """The Ipopt solver of one transcription, built on first use and cached.

        The NLP's variables are ``u`` (:meth:`to_nlp`: ``log(theta)`` for unknowns with
        a positive lower bound, ``theta`` itself otherwise), then, for multiple
        shooting, the node states.  The logarithm makes the box of several decades
        uniform for the optimiser: from a space-filling design of starts, several
        times more of them reach the best minimum than with ``theta`` itself (the
        basins of the minima on the faces of the box shrink).

        Parameters
        ----------
        transcription : {"multiple_shooting", "single_shooting"}
            How the dynamics enter the NLP.

        Returns
        -------
        solver, n_states : (casadi.Function, int)
            The ``nlpsol`` and the number of state unknowns after ``u``.
        """
        if transcription in self._solvers:
            return self._solvers[transcription]  # type: ignore[no-any-return]
        out = build_nlp_solver(self, transcription)
        self._solvers[transcription] = out
        return out

    def states(self, theta: NDArray[np.float64]) -> NDArray[np.float64]:
        """States at every node of :attr:`grid` (0, the load switches and every
        measurement time) for given unknowns (numeric, scipy's expm).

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
        sigma, rho = self._grid_load
        return simulate_loaded(A, B, self._grid_shapes, sigma,
                               rho if self.loading.linear else None, self.grid.nodes,
                               self.initial_state(theta))

    def base_states(self, theta: NDArray[np.float64]) -> NDArray[np.float64]:
        """States at the nodes of :attr:`base` (those of the NLP; numeric, scipy's expm).

        Parameters
        ----------
        theta : ndarray
            Unknowns.

        Returns
        -------
        ndarray, shape (base nodes, nx)
            States.
        """
        A, B = self.model.state_space(self.full_parameters(theta))  # type: ignore[union-attr]
        return simulate_loaded(A, B, self.loading.shapes, self._sigma,
                               self._rho if self.loading.linear else None, self.base.nodes,
                               self.initial_state(theta))

    def initial_state(self, theta: NDArray[np.float64]) -> NDArray[np.float64]:
        """The initial state of unknowns ``theta`` (zero unless it is estimated).

        Parameters
        ----------
        theta : ndarray
            Unknowns (or the parameters alone: then the state is zero).

        Returns
        -------
        ndarray, shape (nx,)
            ``x0``.
        """
        th = np.asarray(theta, dtype=float).ravel()
        nx = self.model.nx  # type: ignore[union-attr]
        if self.state_names and th.size == len(self.names):
            return th[self.n_params:].copy()
        return np.zeros(nx)
