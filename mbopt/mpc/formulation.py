"""Which QP formulation of the linear MPC, solved by which solver (``[mpc] formulation``
and ``[mpc] solver``).

The MPC's QP has two formulations (:mod:`mbopt.mpc.qp`): ``"sparse"`` keeps the
predicted states as variables, ``"condensed"`` eliminates them
(:mod:`mbopt.mpc.condensed`). Each takes its own solvers (:data:`SOLVERS`):

- sparse: ``osqp`` (OSQP's own interface, warm-started), ``casadi-osqp`` (OSQP through
  ``casadi.conic``), ``qpoases``, ``daqp``, ``proxqp`` (through ``casadi.conic``),
  ``riccati`` (input bounds only: the warm-started active set of
  :mod:`mbopt.mpc.riccati` on a Riccati recursion, linear in ``N``);
- condensed: ``daqp``, ``qpoases`` (dense active set, KKT-checked) and ``pdas`` (the
  warm-started box-constrained active set of :mod:`mbopt.mpc.box_qp`, input bounds
  only).

``"auto"`` (the default of both keys) picks the fastest combination the benchmarks
measured (``studies/benchmarks/bench_mpc_horizon.py``, ``docs/mpc.md``, "Step time
against the horizon"), :func:`choose_qp`, and states why (:func:`choose_qp_reason`):

- input bounds only: ``condensed-pdas`` while the condensed QP is small
  (``N nu <= STRUCTURED_INPUTS_SMALL`` = 600 on models with fewer than 20 states,
  ``N nu <= STRUCTURED_INPUTS`` = 1500 on larger ones), else ``riccati``, whose step
  grows linearly in ``N`` while the condensed QP's grows as ``N^2`` to ``N^3``.
  Measured with one BLAS thread (median ms per step, ``docs/reports/mpc_horizon.csv``):
  with two modes (10 states) ``condensed-pdas`` 2.2 against 2.5 for ``riccati`` at
  ``N = 200`` and 17.5 against 8.1 at ``N = 500``; with eight modes (34 states) 8.5
  against 30.5 at ``N = 200`` and 68 against 75 at ``N = 500``;
- rate or output bounds: the sparse QP on ``osqp`` for long horizons (``N > 100``) on
  small models (fewer than 20 states), otherwise the condensed QP on ``daqp`` (the
  active-set solvers solve every step of ``problems/mpc/deflection_bound.toml``; OSQP
  fails 91 of 200).

A solver named with ``formulation = "auto"`` gets the condensed formulation when it
has one (the dense active-set solvers are slow on the sparse QP: 84 ms against 0.9 ms
for DAQP at ``n = 2``), the sparse one otherwise.

Examples
--------
>>> choose_qp("auto", "auto", horizon=20, states=10, box_only=True)
('condensed', 'pdas')
>>> choose_qp("auto", "auto", horizon=500, states=10, box_only=True)
('sparse', 'riccati')
>>> choose_qp("auto", "auto", horizon=200, states=10, box_only=False)
('sparse', 'osqp')
>>> choose_qp("auto", "qpoases", horizon=20, states=10, box_only=False)
('condensed', 'qpoases')
>>> backend_name("sparse", "qpoases")
'casadi-qpoases'
"""

from __future__ import annotations

from mbopt.errors import ConfigError

__all__ = ["FORMULATIONS", "LONG_HORIZON", "SMALL_MODEL_STATES", "SOLVERS",
           "STRUCTURED_INPUTS", "STRUCTURED_INPUTS_SMALL", "all_solvers", "backend_name",
           "check_qp", "choose_qp", "choose_qp_reason", "parse_backend_name"]

#: ``[mpc] formulation`` values.
FORMULATIONS: tuple[str, ...] = ("auto", "sparse", "condensed")

#: The solvers of each formulation.
SOLVERS: dict[str, tuple[str, ...]] = {
    "sparse": ("osqp", "casadi-osqp", "qpoases", "daqp", "proxqp", "riccati"),
    "condensed": ("daqp", "qpoases", "pdas"),
}

#: Under ``"auto"`` with input bounds only, ``N nu`` above this goes to ``riccati``
#: (``condensed-pdas`` at or below it; the crossing measured in ``docs/mpc.md``), on
#: models with at least :data:`SMALL_MODEL_STATES` states.
STRUCTURED_INPUTS = 1500

#: The same on models with fewer states (the Riccati stage is cheaper relative to the
#: condensed QP there).
STRUCTURED_INPUTS_SMALL = 600

#: Horizons above this go to the sparse QP on OSQP under ``"auto"`` (small models, rate
#: or output bounds).
LONG_HORIZON = 100

#: Models with fewer states than this count as small for :data:`LONG_HORIZON`.
SMALL_MODEL_STATES = 20


def all_solvers() -> tuple[str, ...]:
    """Every ``[mpc] solver`` value, ``"auto"`` first.

    Returns
    -------
    tuple of str
        ``"auto"`` and the solvers of :data:`SOLVERS`, each once.
    """
    out = ["auto"]
    for names in SOLVERS.values():
        out += [s for s in names if s not in out]
    return tuple(out)


def _which() -> str:
    return "; ".join(f"{f}: {', '.join(s)}" for f, s in SOLVERS.items())


def check_qp(formulation: str, solver: str) -> None:
    """Refuse a formulation and a solver that do not go together.

    Parameters
    ----------
    formulation : str
        One of :data:`FORMULATIONS`.
    solver : str
        One of :func:`all_solvers`.

    Raises
    ------
    ConfigError
        Stating which solver works with which formulation.
    """
    if formulation not in FORMULATIONS:
        raise ConfigError(f"mpc.formulation must be one of {', '.join(FORMULATIONS)}, got "
                          f"{formulation!r}")
    if solver not in all_solvers():
        raise ConfigError(f"mpc.solver must be auto or a solver of its formulation "
                          f"({_which()}), got {solver!r}")
    if formulation in SOLVERS and solver != "auto" and solver not in SOLVERS[formulation]:
        raise ConfigError(f"mpc.solver {solver!r} does not solve the {formulation} QP "
                          f"(solvers per formulation: {_which()}); got formulation = "
                          f"{formulation!r}, solver = {solver!r}")


def choose_qp(formulation: str, solver: str, *, horizon: int, states: int,
              box_only: bool, inputs: int = 3) -> tuple[str, str]:
    """Resolve ``"auto"`` (the rule of the module docstring).

    Parameters
    ----------
    formulation, solver : str
        The scenario's keys (``"auto"`` or a name).
    horizon : int
        ``N``.
    states : int
        States of the prediction model (``nz``, exosystem included).
    box_only : bool
        Whether the only constraints are input bounds (no rate, no output bounds).
    inputs : int
        Inputs ``nu`` (the benchmark's three by default).

    Returns
    -------
    tuple of str
        ``(formulation, solver)``, neither ``"auto"``.

    Raises
    ------
    ConfigError
        From :func:`check_qp`.
    """
    form, solv, _ = choose_qp_reason(formulation, solver, horizon=horizon, states=states,
                                     box_only=box_only, inputs=inputs)
    return form, solv


def choose_qp_reason(formulation: str, solver: str, *, horizon: int, states: int,
                     box_only: bool, inputs: int = 3) -> tuple[str, str, str]:
    """:func:`choose_qp` with the reason of the choice (the result's ``backend_reason``).

    Parameters
    ----------
    formulation, solver : str
        The scenario's keys (``"auto"`` or a name).
    horizon : int
        ``N``.
    states : int
        States of the prediction model.
    box_only : bool
        Whether the only constraints are input bounds.
    inputs : int
        Inputs ``nu``.

    Returns
    -------
    tuple of str
        ``(formulation, solver, reason)``.

    Raises
    ------
    ConfigError
        From :func:`check_qp`, or for ``riccati`` with rate or output bounds.

    Examples
    --------
    >>> choose_qp_reason("auto", "auto", horizon=500, states=10, box_only=True)[2]
    'auto: input bounds only, N nu = 1500, 10 states: N nu > 600: riccati (step linear in N)'
    """
    check_qp(formulation, solver)
    if solver == "riccati" and not box_only:
        raise ConfigError("solver 'riccati' solves QPs with input bounds only (expected no "
                          "rate bound and no output bounds); use solver = \"auto\"")
    N, nnu = int(horizon), int(horizon) * int(inputs)
    small = int(states) < SMALL_MODEL_STATES
    cap = STRUCTURED_INPUTS_SMALL if small else STRUCTURED_INPUTS
    size = f"N nu = {nnu}, {states} states"
    if formulation != "auto" and solver != "auto":
        return formulation, solver, "named in the scenario"
    if formulation == "auto" and solver != "auto":
        form = "condensed" if solver in SOLVERS["condensed"] else "sparse"
        return form, solver, f"solver {solver!r} named; {form} is its formulation"
    if box_only and formulation == "auto":
        if nnu <= cap:
            return ("condensed", "pdas", f"auto: input bounds only, {size}: N nu <= "
                    f"{cap}: condensed-pdas (small dense QP)")
        return ("sparse", "riccati", f"auto: input bounds only, {size}: N nu > {cap}: "
                f"riccati (step linear in N)")
    if formulation == "auto":
        if N > LONG_HORIZON and states < SMALL_MODEL_STATES:
            formulation, why = "sparse", (f"N = {N} > {LONG_HORIZON} and {states} < "
                                          f"{SMALL_MODEL_STATES} states")
        else:
            formulation, why = "condensed", (f"N = {N} <= {LONG_HORIZON} or {states} >= "
                                             f"{SMALL_MODEL_STATES} states")
    else:
        why = f"formulation {formulation!r} named"
    if formulation == "sparse":
        if box_only:
            return "sparse", "riccati", f"auto: {why}, input bounds only: riccati"
        return "sparse", "osqp", f"auto: {why}: sparse QP on osqp"
    if box_only:
        return "condensed", "pdas", f"auto: {why}, input bounds only: condensed-pdas"
    return "condensed", "daqp", f"auto: {why}, rate or output bounds: condensed-daqp"


def backend_name(formulation: str, solver: str) -> str:
    """The label of a combination (the ``backend`` of a result).

    Parameters
    ----------
    formulation, solver : str
        A valid combination (neither ``"auto"``).

    Returns
    -------
    str
        ``"osqp"`` and ``"casadi-osqp"`` as they are, ``"casadi-<solver>"`` for the
        other sparse solvers, ``"condensed-<solver>"``.
    """
    check_qp(formulation, solver)
    if formulation == "condensed":
        return f"condensed-{solver}"
    return solver if solver in ("osqp", "casadi-osqp", "riccati") else f"casadi-{solver}"


def parse_backend_name(name: str) -> tuple[str, str]:
    """The combination of a label of :func:`backend_name`.

    Parameters
    ----------
    name : str
        For example ``"condensed-pdas"`` or ``"osqp"``.

    Returns
    -------
    tuple of str
        ``(formulation, solver)``.

    Raises
    ------
    ConfigError
        For a name that is not a label.
    """
    for f, names in SOLVERS.items():
        for s in names:
            if backend_name(f, s) == name:
                return f, s
    labels = [backend_name(f, s) for f, names in SOLVERS.items() for s in names]
    raise ConfigError(f"backend must be one of {', '.join(labels)}, got {name!r}")
