"""Which QP formulation of the linear MPC, solved by which solver (``[mpc] formulation``
and ``[mpc] solver``).

The MPC's QP has two formulations (:mod:`mbopt.mpc.qp`): ``"sparse"`` keeps the
predicted states as variables, ``"condensed"`` eliminates them
(:mod:`mbopt.mpc.condensed`). Each takes its own solvers (:data:`SOLVERS`):

- sparse: ``osqp`` (OSQP's own interface, warm-started), ``casadi-osqp`` (OSQP through
  ``casadi.conic``), ``qpoases``, ``daqp``, ``proxqp`` (through ``casadi.conic``);
- condensed: ``daqp``, ``qpoases`` (dense active set, KKT-checked) and ``pdas`` (the
  warm-started box-constrained active set of :mod:`mbopt.mpc.box_qp`, input bounds
  only).

``"auto"`` (the default of both keys) picks the fastest combination the scaling
benchmark measured (``docs/reports/mpc_scaling.csv``, ``docs/mpc.md``, "Step time
against the horizon and the mode count"), :func:`choose_qp`:

- the sparse QP on ``osqp`` for long horizons (``N > 100``) on small models (fewer
  than 20 states): at ``N = 200`` with two modes (10 states) ``osqp`` takes 31 ms a
  step against 223 ms for ``condensed-pdas``, while with eight modes (34 states)
  ``condensed-pdas`` stays faster (68 ms against 395 ms);
- otherwise the condensed QP: on ``pdas`` when the only constraints are input bounds
  (0.3 to 1.0 ms a step at ``N <= 20``, 10 to 200 times the sparse QP on OSQP), on
  ``daqp`` when there are rate or output bounds (the active-set solvers solve every
  step of ``problems/mpc/deflection_bound.toml``; OSQP fails 91 of 200).

A solver named with ``formulation = "auto"`` gets the condensed formulation when it
has one (the dense active-set solvers are slow on the sparse QP: 84 ms against 0.9 ms
for DAQP at ``n = 2``), the sparse one otherwise.

Examples
--------
>>> choose_qp("auto", "auto", horizon=20, states=10, box_only=True)
('condensed', 'pdas')
>>> choose_qp("auto", "auto", horizon=200, states=10, box_only=True)
('sparse', 'osqp')
>>> choose_qp("auto", "qpoases", horizon=20, states=10, box_only=False)
('condensed', 'qpoases')
>>> backend_name("sparse", "qpoases")
'casadi-qpoases'
"""

from __future__ import annotations

from mbopt.errors import ConfigError

__all__ = ["FORMULATIONS", "LONG_HORIZON", "SMALL_MODEL_STATES", "SOLVERS", "all_solvers",
           "backend_name", "check_qp", "choose_qp", "parse_backend_name"]

#: ``[mpc] formulation`` values.
FORMULATIONS: tuple[str, ...] = ("auto", "sparse", "condensed")

#: The solvers of each formulation.
SOLVERS: dict[str, tuple[str, ...]] = {
    "sparse": ("osqp", "casadi-osqp", "qpoases", "daqp", "proxqp"),
    "condensed": ("daqp", "qpoases", "pdas"),
}

#: Horizons above this go to the sparse QP on OSQP under ``"auto"`` (small models).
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
              box_only: bool) -> tuple[str, str]:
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

    Returns
    -------
    tuple of str
        ``(formulation, solver)``, neither ``"auto"``.

    Raises
    ------
    ConfigError
        From :func:`check_qp`.
    """
    check_qp(formulation, solver)
    if formulation == "auto":
        if solver != "auto":
            formulation = "condensed" if solver in SOLVERS["condensed"] else "sparse"
        elif horizon > LONG_HORIZON and states < SMALL_MODEL_STATES:
            formulation = "sparse"
        else:
            formulation = "condensed"
    if solver == "auto":
        solver = "osqp" if formulation == "sparse" else ("pdas" if box_only else "daqp")
    return formulation, solver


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
    return solver if solver in ("osqp", "casadi-osqp") else f"casadi-{solver}"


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
