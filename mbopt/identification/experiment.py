"""A sensing experiment (chapter 6); every field has the thesis default.

The experiment file (read by :func:`mbopt.jobs.identify.scenario.load_experiment`)::

    [beam]
    alpha1 = 0.1
    alpha2 = 1000.0
    modes = 2
    basis = "elastic"            # or "with_rigid"
    [coupling]
    alpha3 = 10.0
    alpha4 = 10.0
    [damping]
    alpha_w = 10.0
    alpha_psi = 10.0
    omega_star = "fundamental"   # omega_1 of the free-free beam without springs, or a number
    [substrate]
    depth = 1.0                  # or an expression in x, e.g. "1 + 0.5*x"
    [input]
    kind = "boundary_force"      # Q0 = Q1 = -amplitude; or "distributed_torque":
                                 # p_c = -amplitude (1 - 2 H(x - 1/2))
    amplitude = 1.0
    t_on = 0.0
    t_off = 20.0
    [identify]
    bounds = { beta1 = [0.01, 10.0], beta2 = [0.01, 10.0], beta_mu = [0.01, 100.0] }
    unknowns = ["beta1", "beta2", "beta_mu"]   # may add "alpha3", "alpha4"
    initial = { }                # start values (default: geometric mean of the bounds)
    multistart = 8               # extra starts: scrambled Sobol points in the log-space of
                                 # the bounds (seeded; 0 = the initial point only)
    screen = 64                  # rank the initial point and 64 Sobol points by their
                                 # objective, solve from the best until two solves reach
                                 # the best minimum (at most 1 + multistart solves);
                                 # 0 = solve from every start of the multistart
    weighting = "scaled"         # each quantity divided by its max |measurement|; "none"
    transcription = "single_shooting"          # or "multiple_shooting"
    profile = false              # also compute profile-likelihood intervals
    max_iter = 500               # iteration limit of each start's solve (Ipopt, Nelder-Mead
                                 # or least-squares iterations alike)
    level = 0.95                 # confidence level of the intervals
    interval = "log"             # Gauss-Newton intervals of the positive unknowns in
                                 # log theta (positive, asymmetric); "linear": theta +- q se
    estimate_initial_state = false   # the initial modal state as unknowns too
    [measurement]                # the planned sampling (written by mbopt design-experiment;
    sensors = [0.0, 1.0]         # mbopt simulate-sensor samples it unless told otherwise)
    with_psi = true
    rate = 1.0
    t_end = 100.0
    noise = 0.04

Real data (:mod:`mbopt.jobs.identify.scenario` reads these tables too)::

    [physical]                   # SI properties: alpha1, alpha2 (and alpha3, ... where
    E = 2.0e6                    # given) follow from them (mbopt.identification.units)
    G = 0.7e6
    shear_factor = 0.833
    rho = 1100.0
    area = 1.0e-4
    inertia = 8.3e-10
    length = 0.1
    leg_stiffness = 2.0e4        # kappa_w [N/m^2] -> alpha3
    [data]
    units = "SI"                 # or "model"; SI: t [s], x [m], w [m], psi [rad], loads [N]
    layout = "auto"              # "long" (t,x,w,psi) or "wide" (t, w@X, psi@X, ...)
    time = "t"                   # the wide layout's time column
    columns = { laser1 = "w@0.05" }    # other column names of sensors
    ignore = ["temperature"]
    time_origin = 0.0
    [input]                      # or several [[input]] tables (their loads add up)
    kind = "point_force"         # also boundary_force, distributed_torque, point_torque,
    position = 0.05              #   distributed_force (distribution = "1 + x")
    signal = "series"            # "step" (t_on, t_off), "series" or "expression"
    column = "F"                 # the load's column in the data file, or
    file = "load.csv"            #   a CSV file of its own (columns t and `column`)
    interpolation = "linear"     # or "zoh" (zero-order hold)
    expression = "sin(2*t)"      # signal = "expression": a function of t
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mbopt._validate import choice, count, nonnegative, positive, real
from mbopt.errors import ConfigError
from mbopt.identification.csv_layouts import DataLayout
from mbopt.identification.inputs import Load
from mbopt.identification.units import PhysicalProperties

__all__ = ["DEFAULT_BOUNDS", "ESTIMABLE", "Experiment"]

ESTIMABLE = ("beta1", "beta2", "beta_mu", "alpha3", "alpha4")
DEFAULT_BOUNDS = {"beta1": (0.01, 10.0), "beta2": (0.01, 10.0), "beta_mu": (0.01, 100.0),
                  "alpha3": (0.01, 1000.0), "alpha4": (0.0, 1000.0)}


@dataclass(frozen=True)
class Experiment:
    """A validated sensing experiment.

    Parameters
    ----------
    alpha1, alpha2 : float
        Beam groups.
    modes : int
        Elastic modes.
    basis : str
        ``"elastic"`` or ``"with_rigid"``.
    alpha3, alpha4 : float
        Leg stiffnesses.
    alpha_w, alpha_psi : float
        Damping factors.
    omega_star : float or None
        Damping frequency; ``None`` means ``omega_1`` of the free beam.
    depth : float or str
        Substrate depth, a number or an expression in ``x``.
    input_kind : str
        ``"boundary_force"`` or ``"distributed_torque"``.
    amplitude, t_on, t_off : float
        Load amplitude and the interval it acts on.
    bounds : dict
        ``name -> (lo, hi)`` for the unknowns.
    unknowns : tuple of str
        Parameters to estimate.
    initial : dict
        Start values.
    multistart : int
        Number of extra starts after the initial one: the first points of a scrambled
        Sobol sequence in the log-space of the bounds
        (:func:`mbopt.identification.multistart.start_points`).  The default 8 is twice
        the number that found the best fit on every one of 120 synthetic data sets
        (docs/theory/model-c.md).  With a screen, the most local solves.
    screen : int
        Number of Sobol points (after the initial point) whose objective ranks the
        starts (:func:`mbopt.identification.multistart.screen_points`): the local
        solves start from the best ranked, in order, and stop when two of them reach
        the best minimum found, or after ``1 + multistart`` solves.  0: solve from
        every start of the multistart (the exhaustive search).  Ignored when
        ``multistart`` is 0 (one solve, from the initial point).
    weighting : str
        ``"scaled"`` or ``"none"``.
    transcription : str
        ``"single_shooting"`` (default: faster to build and to solve, and as robust
        from far starts; docs/theory/model-c.md) or ``"multiple_shooting"``.
    profile : bool
        Whether to compute profile-likelihood intervals.
    max_iter : int
        Iteration limit of the solver.
    name : str
        Label.
    loads : tuple of Load
        The loads (:mod:`mbopt.identification.inputs`); empty: the single step load of
        ``input_kind, amplitude, t_on, t_off``.
    physical : PhysicalProperties or None
        The beam's properties in SI units (for SI data and physical estimates).
    data_layout : DataLayout
        How to read the data file.
    estimate_initial_state : bool
        Estimate the initial modal state too (otherwise the beam starts at rest).
    level : float
        Confidence level of the intervals, in (0, 1).
    measurement : dict
        The planned sampling of the ``[measurement]`` table (``sensors``, ``with_psi``,
        ``rate``, ``t_end``, ``noise``; any subset), empty if the file has none.
    interval : {"log", "linear"}
        How the Gauss-Newton intervals are formed: ``"log"`` (default) forms those of
        the unknowns with a positive lower bound in ``log theta``,
        ``theta exp(+- q se / theta)`` (positive, asymmetric), the others as
        ``theta +- q se``; ``"linear"``: all as ``theta +- q se``.
    """

    alpha1: float = 0.1
    alpha2: float = 1000.0
    modes: int = 2
    basis: str = "elastic"
    alpha3: float = 10.0
    alpha4: float = 10.0
    alpha_w: float = 10.0
    alpha_psi: float = 10.0
    omega_star: float | None = None
    depth: float | str = 1.0
    input_kind: str = "boundary_force"
    amplitude: float = 1.0
    t_on: float = 0.0
    t_off: float = 20.0
    bounds: dict[str, tuple[float, float]] = field(
        default_factory=lambda: {k: DEFAULT_BOUNDS[k] for k in ("beta1", "beta2", "beta_mu")})
    unknowns: tuple[str, ...] = ("beta1", "beta2", "beta_mu")
    initial: dict[str, float] = field(default_factory=dict)
    multistart: int = 8
    screen: int = 64
    weighting: str = "scaled"
    transcription: str = "single_shooting"
    profile: bool = False
    max_iter: int = 500
    name: str = "experiment"
    loads: tuple[Load, ...] = ()
    physical: PhysicalProperties | None = None
    data_layout: DataLayout = field(default_factory=DataLayout)
    estimate_initial_state: bool = False
    level: float = 0.95
    measurement: dict[str, Any] = field(default_factory=dict)
    interval: str = "log"

    def __post_init__(self) -> None:
        positive("beam.alpha1", self.alpha1)
        positive("beam.alpha2", self.alpha2)
        count("beam.modes", self.modes, minimum=1, maximum=20)
        choice("beam.basis", self.basis, ("elastic", "with_rigid"))
        for name in ("alpha3", "alpha4", "alpha_w", "alpha_psi"):
            nonnegative(name, getattr(self, name))
        if self.omega_star is not None:
            positive("damping.omega_star", self.omega_star)
        if isinstance(self.depth, str):
            from mbopt.profiles.profile import parse_expression

            parse_expression(self.depth)
        else:
            positive("substrate.depth", self.depth)
        choice("input.kind", self.input_kind, ("boundary_force", "distributed_torque"))
        real("input.amplitude", self.amplitude)
        nonnegative("input.t_on", self.t_on)
        real("input.t_off", self.t_off)
        if not self.t_off > self.t_on:
            raise ConfigError(f"input.t_off must be > t_on = {self.t_on}, got {self.t_off}")
        unknowns = tuple(self.unknowns)
        if not unknowns or len(set(unknowns)) != len(unknowns):
            raise ConfigError(f"identify.unknowns must be distinct names, got {list(unknowns)}")
        for u in unknowns:
            choice("identify.unknowns entry", u, ESTIMABLE)
        object.__setattr__(self, "unknowns", unknowns)
        bounds: dict[str, tuple[float, float]] = {}
        for k, v in self.bounds.items():
            choice("identify.bounds key", k, ESTIMABLE)
            if not isinstance(v, (list, tuple)) or len(v) != 2:
                raise ConfigError(f"identify.bounds.{k} must be [lo, hi], got {v!r}")
            lo, hi = real(f"bounds.{k}[0]", v[0]), real(f"bounds.{k}[1]", v[1])
            if not hi > lo:
                raise ConfigError(f"identify.bounds.{k} is inverted or empty: [{lo}, {hi}]")
            if k in ("beta1", "beta2", "beta_mu") and lo <= 0:
                raise ConfigError(f"identify.bounds.{k} lower bound must be > 0, got {lo}")
            bounds[k] = (lo, hi)
        for u in unknowns:
            bounds.setdefault(u, DEFAULT_BOUNDS[u])
        object.__setattr__(self, "bounds", bounds)
        init: dict[str, float] = {}
        for k, v0 in self.initial.items():
            if k not in unknowns:
                raise ConfigError(f"identify.initial.{k}: not an unknown ({list(unknowns)})")
            val = real(f"identify.initial.{k}", v0)
            lo, hi = bounds[k]
            if not lo <= val <= hi:
                raise ConfigError(f"identify.initial.{k} = {val} is outside its bounds "
                                  f"[{lo}, {hi}]")
            init[k] = val
        object.__setattr__(self, "initial", init)
        count("identify.multistart", self.multistart, minimum=0, maximum=100)
        count("identify.screen", self.screen, minimum=0, maximum=4096)
        choice("identify.weighting", self.weighting, ("scaled", "none"))
        choice("identify.transcription", self.transcription,
               ("multiple_shooting", "single_shooting"))
        count("identify.max_iter", self.max_iter, minimum=1, maximum=100000)
        if not isinstance(self.profile, bool):
            raise ConfigError(f"identify.profile must be true or false, got {self.profile!r}")
        if not isinstance(self.estimate_initial_state, bool):
            raise ConfigError("identify.estimate_initial_state must be true or false, got "
                              f"{self.estimate_initial_state!r}")
        lv = real("identify.level", self.level)
        if not 0.0 < lv < 1.0:
            raise ConfigError(f"identify.level must be in (0, 1), got {lv:g}")
        choice("identify.interval", self.interval, ("log", "linear"))
        object.__setattr__(self, "loads", tuple(self.loads))
        for ld in self.loads:
            if not isinstance(ld, Load):
                raise ConfigError(f"loads must be Load objects, got {type(ld).__name__}")
        if self.data_layout.units == "SI" and self.physical is None:
            raise ConfigError("[data] units = 'SI' needs the beam's [physical] properties")

    # ------------------------------------------------------------------ derived
    def model(self):  # type: ignore[no-untyped-def]
        """Build the :class:`mbopt.models.sensing.SensingModel` of this experiment.

        Returns
        -------
        SensingModel
            The model (cached per experiment by the caller if needed).
        """
        from mbopt.models.sensing import SensingModel

        depth: Any = self.depth
        if isinstance(depth, str):
            from mbopt.profiles.profile import Profile

            prof = Profile(depth, name="depth")

            def depth(x: np.ndarray, _p: Any = prof) -> np.ndarray:
                return _p.eta(x, 0.0)

        return SensingModel(alpha1=self.alpha1, alpha2=self.alpha2, n=self.modes,
                            basis=self.basis, depth=depth)  # type: ignore[arg-type]

    def load_vector(self, model: Any) -> np.ndarray:
        """Projected load ``u0`` applied while the input is on.

        Parameters
        ----------
        model : SensingModel
            The model of this experiment.

        Returns
        -------
        ndarray
            ``(F_w, F_psi)``.
        """
        A = self.amplitude
        if self.input_kind == "boundary_force":
            return np.asarray(model.boundary_load(Q0=-A, Q1=-A))
        return np.asarray(model.distributed_load(
            p_c=lambda x: -A * (1.0 - 2.0 * (x > 0.5))))

    def load_specs(self) -> tuple[Load, ...]:
        """The loads: :attr:`loads`, or the single step of the ``[input]`` keys.

        Returns
        -------
        tuple of Load
            At least one load.
        """
        if self.loads:
            return self.loads
        return (Load(kind=self.input_kind, amplitude=self.amplitude, signal="step",
                     t_on=self.t_on, t_off=self.t_off),)

    def parameter_dict(self, **betas: float) -> dict[str, float | None]:
        """All model parameters, with the given ``beta``s (or unknowns) filled in.

        Parameters
        ----------
        **betas : float
            Values for ``beta1, beta2, beta_mu`` (and ``alpha3, alpha4`` to override).

        Returns
        -------
        dict
            Keyword arguments for :meth:`SensingModel.parameters`.
        """
        d: dict[str, float | None] = {"alpha3": self.alpha3, "alpha4": self.alpha4,
                                      "alpha_w": self.alpha_w, "alpha_psi": self.alpha_psi,
                                      "omega_star": self.omega_star}
        d.update(betas)
        return d

    def start(self) -> dict[str, float]:
        """Start values: ``initial`` where given, else the geometric mean of the bounds.

        Returns
        -------
        dict
            ``name -> value`` for the unknowns.
        """
        out = {}
        for k in self.unknowns:
            lo, hi = self.bounds[k]
            out[k] = self.initial.get(k, math.sqrt(max(lo, 1e-3) * hi))
        return out
