"""A continuous-time optimal control problem, independent of how it is transcribed.

The problem declares the dynamics, the running cost and the constraints; a
transcription (:class:`mbopt.ocp.shooting.MultipleShooting`,
:class:`mbopt.ocp.collocation.Collocation`) turns it into an NLP and a solver backend
(:func:`mbopt.ocp.ipopt.solve_ocp`) solves it, in the spirit of rockit::

    minimise   int_{t_0}^{t_N} l(x, u, t) dt
    subject to x' = f(x, u, t),  x(t_0) = x0,
               u piecewise constant on the mesh, u_lo <= u <= u_hi,
               |u_{k+1} - u_k| <= rate (t_{k+2} - t_k) / 2,
               int_{t_0}^{t_N} c(x, u, t) dt <= c_max.

With design variables ``d`` (:class:`mbopt.ocp.design.DesignVariables`, optimised,
constant in time, with their own cost ``J_d(d)`` added to the objective) or
parameters ``w`` (:class:`mbopt.ocp.parameters.Parameters`, fixed but changeable
between solves), the functions take a fourth input ``p = (d, w)``: ``f(x, u, t, p)``,
``l(x, u, t, p)``, ``c(x, u, t, p)``. Functions of ``(x, u, t)`` alone stay valid.

The dynamics and the running cost are two functions, or one function
``(x, u, t) -> (x', l)`` when they share work (the head-force OCP computes the closest
points of the body once for both); the transcriptions evaluate
:meth:`OptimalControlProblem.integrand` once per node either way.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike, NDArray

from mbopt._validate import bound_vector, float_array
from mbopt.errors import ConfigError
from mbopt.ocp.design import DesignVariables
from mbopt.ocp.parameters import Parameters

__all__ = ["OptimalControlProblem", "geometric_mesh"]


def _check_function(name: str, f: ca.Function, sizes: tuple[int, ...],
                    out: int | None) -> None:
    if not isinstance(f, ca.Function):
        raise ConfigError(f"{name} must be a casadi.Function, got {type(f).__name__}")
    if f.n_in() == 4 and len(sizes) == 4 and sizes[3] == 0:
        raise ConfigError(f"{name} takes a fourth input p but the problem declares no "
                          "design variables or parameters")
    if f.n_in() not in (3, len(sizes)):
        raise ConfigError(f"{name} must take {len(sizes)} inputs "
                          f"({'x, u, t, p' if len(sizes) == 4 else 'x, u, t'}) or 3 "
                          f"(x, u, t), got {f.n_in()}")
    sizes = sizes[:f.n_in()]
    for i, s in enumerate(sizes):
        if f.size_in(i) != (s, 1):
            raise ConfigError(f"{name} input {f.name_in(i)!r} must be {s}x1, "
                              f"got {f.size_in(i)}")
    if out is not None and f.size_out(0) != (out, 1):
        raise ConfigError(f"{name} output must be {out}x1, got {f.size_out(0)}")


@dataclass(frozen=True)
class OptimalControlProblem:
    """Dynamics, cost and constraints of an OCP with piecewise-constant controls.

    Parameters
    ----------
    dynamics : casadi.Function
        ``(x, u, t) -> x'``, or ``(x, u, t) -> (x', l)`` with the running cost as a
        second output (then ``running_cost`` is ``None``): one evaluation per node
        serves both, so what they share is computed once.
    running_cost : casadi.Function or None
        ``(x, u, t) -> l`` (scalar); ``None`` when ``dynamics`` returns it.
    mesh : array_like
        Increasing times ``t_0 < ... < t_N``; the controls are constant between them.
    x0 : array_like
        Initial state.
    u_lower, u_upper : array_like, optional
        Control bounds (default unbounded).
    u_rate : array_like, optional
        Largest ``|du/dt|`` between neighbouring intervals (default unbounded; 0 holds
        the control constant).
    integrals : casadi.Function, optional
        ``(x, u, t) -> c`` whose integrals are bounded above by ``integral_upper``.
    integral_upper : array_like, optional
        Upper bounds of the integrals.
    x_lower, x_upper : array_like, optional
        State bounds at the mesh points after ``t_0`` (default unbounded).
    xf_lower, xf_upper : array_like, optional
        Bounds on the final state (default: the state bounds).
    design : DesignVariables, optional
        Constant-in-time decision variables, the first entries of ``p``.
    parameters : Parameters, optional
        Fixed values, the last entries of ``p``, changeable between solves without
        rebuilding the NLP.
    name : str
        Label used in solver messages.

    Examples
    --------
    >>> import casadi as ca
    >>> x, u, t = ca.SX.sym("x"), ca.SX.sym("u"), ca.SX.sym("t")
    >>> f = ca.Function("f", [x, u, t], [u])
    >>> l = ca.Function("l", [x, u, t], [(x - 1) ** 2 + u**2])
    >>> ocp = OptimalControlProblem(dynamics=f, running_cost=l, mesh=[0, 1, 2], x0=[0])
    >>> ocp.nx, ocp.nu, ocp.intervals
    (1, 1, 2)

    The same problem with the cost as a second output of the dynamics:

    >>> fl = ca.Function("fl", [x, u, t], [u, (x - 1) ** 2 + u**2])
    >>> OptimalControlProblem(dynamics=fl, running_cost=None, mesh=[0, 1, 2], x0=[0]).shared
    True
    """

    dynamics: ca.Function
    running_cost: ca.Function | None
    mesh: Any
    x0: Any
    u_lower: Any = None
    u_upper: Any = None
    u_rate: Any = None
    integrals: ca.Function | None = None
    integral_upper: Any = None
    x_lower: Any = None
    x_upper: Any = None
    xf_lower: Any = None
    xf_upper: Any = None
    design: DesignVariables | None = None
    parameters: Parameters | None = None
    name: str = "ocp"
    nx: int = field(init=False)
    nu: int = field(init=False)

    def __post_init__(self) -> None:
        f = self.dynamics
        if not isinstance(f, ca.Function) or f.n_in() not in (3, 4) or \
                f.n_out() not in (1, 2):
            raise ConfigError("dynamics must be a casadi.Function (x, u, t[, p]) -> x' or "
                              "(x, u, t[, p]) -> (x', l)")
        if self.design is not None and not isinstance(self.design, DesignVariables):
            raise ConfigError("design must be a DesignVariables")
        if self.parameters is not None and not isinstance(self.parameters, Parameters):
            raise ConfigError("parameters must be a Parameters")
        dc = self.design.cost if self.design is not None else None
        if dc is not None and dc.n_in() == 2 and dc.size_in(1) != (self.n_parameters, 1):
            raise ConfigError(f"the design cost's second input (the parameters) must be "
                              f"{self.n_parameters}x1, got {dc.size_in(1)}")
        nx, nu = f.size1_in(0), f.size1_in(1)
        object.__setattr__(self, "nx", nx)
        object.__setattr__(self, "nu", nu)
        sizes = (nx, nu, 1, self.n_p)
        _check_function("dynamics", f, sizes, nx)
        if f.n_out() == 2:
            if self.running_cost is not None:
                raise ConfigError("running_cost must be None when dynamics returns "
                                  "(x', l)")
            if f.size_out(1) != (1, 1):
                raise ConfigError(f"dynamics output {f.name_out(1)!r} (the running cost) "
                                  f"must be 1x1, got {f.size_out(1)}")
        elif self.running_cost is None:
            raise ConfigError("running_cost is required unless dynamics returns (x', l)")
        else:
            _check_function("running_cost", self.running_cost, sizes, 1)
        mesh = float_array("mesh", self.mesh).ravel()
        if mesh.size < 2 or not np.all(np.isfinite(mesh)) or np.any(np.diff(mesh) <= 0):
            raise ConfigError("mesh must be at least 2 finite, strictly increasing times")
        object.__setattr__(self, "mesh", mesh)
        x0 = float_array("x0", self.x0).ravel()
        if x0.shape != (nx,) or not np.all(np.isfinite(x0)):
            raise ConfigError(f"x0 must be {nx} finite numbers, got {x0.tolist()}")
        object.__setattr__(self, "x0", x0)
        lo = bound_vector("u_lower", self.u_lower, nu, -np.inf)
        hi = bound_vector("u_upper", self.u_upper, nu, np.inf)
        if np.any(lo > hi):
            raise ConfigError(f"u_lower must not exceed u_upper: {lo.tolist()} > {hi.tolist()}")
        object.__setattr__(self, "u_lower", lo)
        object.__setattr__(self, "u_upper", hi)
        rate = bound_vector("u_rate", self.u_rate, nu, np.inf)
        if np.any(rate < 0):
            raise ConfigError(f"u_rate must be >= 0 (0 holds the control constant), got "
                              f"{rate.tolist()}")
        object.__setattr__(self, "u_rate", rate)
        xlo = bound_vector("x_lower", self.x_lower, nx, -np.inf)
        xhi = bound_vector("x_upper", self.x_upper, nx, np.inf)
        flo = xlo if self.xf_lower is None else bound_vector("xf_lower", self.xf_lower, nx, 0.0)
        fhi = xhi if self.xf_upper is None else bound_vector("xf_upper", self.xf_upper, nx, 0.0)
        for lo_name, lo_x, hi_x in (("x", xlo, xhi), ("xf", flo, fhi)):
            if np.any(lo_x > hi_x):
                raise ConfigError(f"{lo_name}_lower must not exceed {lo_name}_upper: "
                                  f"{lo_x.tolist()} > {hi_x.tolist()}")
        for nm, val in (("x_lower", xlo), ("x_upper", xhi), ("xf_lower", flo),
                        ("xf_upper", fhi)):
            object.__setattr__(self, nm, val)
        if self.integrals is None:
            if self.integral_upper is not None:
                raise ConfigError("integral_upper given without integrals")
            object.__setattr__(self, "integral_upper", np.zeros(0))
        else:
            _check_function("integrals", self.integrals, sizes, None)
            m = self.integrals.size1_out(0)
            object.__setattr__(self, "integral_upper",
                               bound_vector("integral_upper", self.integral_upper, m, np.inf))

    @property
    def intervals(self) -> int:
        """Number of control intervals."""
        return int(self.mesh.size - 1)

    @property
    def n_integrals(self) -> int:
        """Number of bounded integrals."""
        return int(self.integral_upper.size)

    @property
    def n_design(self) -> int:
        """Number of design variables."""
        return 0 if self.design is None else self.design.size

    @property
    def n_parameters(self) -> int:
        """Number of parameters."""
        return 0 if self.parameters is None else self.parameters.size

    @property
    def n_p(self) -> int:
        """Size of the functions' fourth input ``p = (design, parameters)``."""
        return self.n_design + self.n_parameters

    @property
    def shared(self) -> bool:
        """Whether ``dynamics`` returns the running cost too (``(x, u, t) -> (x', l)``)."""
        return bool(self.dynamics.n_out() == 2)

    def _integrand_expr(self) -> tuple[list[ca.MX], ca.MX, ca.MX]:
        """Symbols ``(x, u, t[, p])``, ``x'`` and the quadratures ``(l, c)``, from one
        call of the dynamics (and of the running cost when it is separate)."""
        x = ca.MX.sym("x", self.nx)
        u = ca.MX.sym("u", self.nu)
        t = ca.MX.sym("t")
        sym = [x, u, t] + ([ca.MX.sym("p", self.n_p)] if self.n_p else [])

        def call(fun: ca.Function) -> list[ca.MX]:
            return list(fun.call(sym[:fun.n_in()]))

        out = call(self.dynamics)
        l_ = out[1] if self.running_cost is None else call(self.running_cost)[0]
        c = call(self.integrals)[0] if self.integrals is not None else ca.MX(0, 1)
        return sym, out[0], ca.vertcat(l_, c)

    def _names(self) -> list[str]:
        return ["x", "u", "t", "p"][:4 if self.n_p else 3]

    def integrand(self) -> ca.Function:
        """``(x, u, t[, p]) -> (x', q)``: the dynamics and the quadratures ``q = (l, c)``.

        The input ``p`` (design variables, then parameters) is there only when the
        problem declares some.

        Transcriptions evaluate this once per collocation point or Runge-Kutta stage,
        so with the shared form of the dynamics the work common to ``x'`` and ``l``
        is done once per node.

        Returns
        -------
        casadi.Function
            Right-hand side and the running cost stacked on the bounded integrands.
        """
        sym, xdot, q = self._integrand_expr()
        return ca.Function("integrand", sym, [xdot, q], self._names(), ["xdot", "q"])

    def quadrature_integrand(self) -> ca.Function:
        """``(x, u, t[, p]) -> (l, c)``: the running cost stacked on the bounded integrands.

        Returns
        -------
        casadi.Function
            One function for both quadratures, so transcriptions integrate them together.
        """
        sym, _, q = self._integrand_expr()
        return ca.Function("quadrature_integrand", sym, [q], self._names(), ["q"])

    def with_mesh(self, mesh: ArrayLike) -> OptimalControlProblem:
        """The same problem on another mesh.

        Parameters
        ----------
        mesh : array_like
            New interval boundaries.

        Returns
        -------
        OptimalControlProblem
            A new problem (this one is unchanged).
        """
        return OptimalControlProblem(
            dynamics=self.dynamics, running_cost=self.running_cost, mesh=mesh, x0=self.x0,
            u_lower=self.u_lower, u_upper=self.u_upper, u_rate=self.u_rate,
            integrals=self.integrals,
            integral_upper=self.integral_upper if self.integrals is not None else None,
            x_lower=self.x_lower, x_upper=self.x_upper, xf_lower=self.xf_lower,
            xf_upper=self.xf_upper, design=self.design, parameters=self.parameters,
            name=self.name)


#: Largest number of control intervals a mesh may have.
MAX_INTERVALS = 20_000


def geometric_mesh(t_end: float, *, dt_max: float, dt_min: float | None = None,
                   growth: float = 1.15) -> NDArray[np.float64]:
    """A mesh refined at ``t = 0``: steps grow geometrically from ``dt_min`` to ``dt_max``.

    Parameters
    ----------
    t_end : float
        Horizon.
    dt_max : float
        Largest step (the uniform part).
    dt_min : float, optional
        First step (default ``dt_max``: a uniform mesh).
    growth : float
        Ratio of consecutive steps in the refined part (> 1).

    Returns
    -------
    ndarray
        ``0 = t_0 < ... < t_N = t_end``.

    Examples
    --------
    >>> geometric_mesh(1.0, dt_max=0.25).tolist()
    [0.0, 0.25, 0.5, 0.75, 1.0]
    """
    from mbopt._validate import positive

    positive("t_end", t_end)
    positive("dt_max", dt_max)
    dt0 = dt_max if dt_min is None else min(positive("dt_min", dt_min), dt_max)
    if not growth > 1.0:
        raise ConfigError(f"growth must be > 1, got {growth}")
    # the refined part has at most log(dt_max/dt0)/log(growth) + 1 steps: count first
    n_geo = int(np.ceil(np.log(dt_max / dt0) / np.log(growth))) if dt0 < dt_max else 0
    n_est = n_geo + int(np.ceil(t_end / dt_max))
    if n_est > MAX_INTERVALS:
        raise ConfigError(f"the mesh would have about {n_est} intervals (t_end={t_end:g}, "
                          f"dt_max={dt_max:g}, dt_min={dt0:g}, growth={growth:g}); at most "
                          f"{MAX_INTERVALS} are accepted")
    geo = dt0 * growth ** np.arange(n_geo)
    geo = geo[(geo < dt_max) & (np.cumsum(geo) < t_end)]
    steps = geo.tolist()
    rest = t_end - float(np.sum(steps))
    n = max(1, int(np.ceil(rest / dt_max - 1e-9)))
    t = np.r_[0.0, np.cumsum(steps)]
    return np.r_[t, t[-1] + rest * np.arange(1, n + 1) / n]
