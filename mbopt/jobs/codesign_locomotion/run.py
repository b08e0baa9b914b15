"""The model-B co-design job (``mbopt codesign problems/design/locomotion.toml``): the
head-force and the gain co-designs of :mod:`mbopt.jobs.codesign_locomotion.problems`
solved, with the thesis's stiffnesses, a scan of ``alpha3`` and an independent
re-simulation of each design as evidence.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.integrate import simpson

from mbopt.control.optimal import passivity_guess
from mbopt.control.passivity import PathFollowing
from mbopt.errors import ConfigError
from mbopt.jobs.codesign_locomotion.problems import (
    GAIN_NAMES,
    closed_loop_problem,
    head_force_problem,
    stiffness_price,
    with_leg_stiffness,
)
from mbopt.jobs.codesign_locomotion.resume import ARRAYS, StageLog
from mbopt.jobs.report import STATUSES, ShortRepr
from mbopt.ocp._watch import stage
from mbopt.ocp.collocation import Collocation
from mbopt.ocp.ipopt import Ipopt, OcpSolver
from mbopt.ocp.problem import geometric_mesh
from mbopt.ocp.result import OcpResult

__all__ = ["LocomotionCodesignResult", "run_codesign_locomotion"]

log = logging.getLogger(__name__)


def _scan_values(bounds: tuple[float, float], k: int) -> NDArray[np.float64]:
    """``k`` log-spaced stiffnesses over the box (ends included)."""
    return np.geomspace(bounds[0], bounds[1], k) if k > 1 else np.array([bounds[0]])[:k]


def _price_value(kind: str, price: float, alpha3: float) -> float:
    """``J_s(alpha3)`` as a number."""
    if price == 0.0:
        return 0.0
    return float(price * alpha3 if kind == "linear" else price / alpha3)


def _own_basis(follow: PathFollowing, alpha3: float) -> PathFollowing:
    """The scenario with the model's modal basis rebuilt at ``alpha3`` too (what a
    ``problems/locomotion`` file with ``legs.alpha3 = alpha3`` runs)."""
    from mbopt.models.floating import FloatingFrameModel

    m = follow.model
    model = FloatingFrameModel(alpha1=m.alpha1, alpha2=m.alpha2, alpha3=float(alpha3), n=m.n,
                               delta=m.delta, frame=m.frame)
    return PathFollowing(model=model, curve=follow.curve, speed=follow.speed,
                         alpha3=float(alpha3), Lambda=follow.Lambda, L=follow.L,
                         s0=follow.s0, nodes=follow.nodes, variant=follow.variant)


@dataclass(frozen=True, repr=False)
class LocomotionCodesignResult(ShortRepr):
    """Outcome of :func:`run_codesign_locomotion`.

    Parameters
    ----------
    name : str
        Problem label.
    t_end : float
        Horizon.
    head_force : dict or None
        The head-force co-design (``alpha3`` with the force trajectory): design, cost
        split, thesis stiffnesses, scan, re-simulation check.
    gains : dict or None
        The gain co-design (``alpha3, Lambda, L``): the same, plus the front.
    status : str
        ``"ok"``.
    wall_s : float
        Wall time of the whole job.
    """

    name: str
    t_end: float
    head_force: dict[str, Any] | None
    gains: dict[str, Any] | None
    status: str = "ok"
    wall_s: float = 0.0

    def __post_init__(self) -> None:
        if self.head_force is None and self.gains is None:
            raise ConfigError("a co-design result needs the head_force or the gains stage")
        if self.status not in STATUSES:
            raise ConfigError(f"status must be one of {STATUSES}, got {self.status!r}")

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary (the ``mbopt codesign`` JSON for a model-B file).

        Returns
        -------
        dict
            ``model, scenario, t_end, design, tracking_cost, effort_cost,
            stiffness_cost, cost, thesis_designs, status, solver_status, iterations,
            wall_s`` of the gain co-design (of the head-force one if the gains are
            disabled), and both stages in full under ``"gains"`` and
            ``"head_force"``.
        """
        main = self.gains if self.gains is not None else self.head_force
        if main is None:
            raise ConfigError("the result holds neither stage")
        keys = ("design", "tracking_cost", "effort_cost", "stiffness_cost", "cost",
                "thesis_designs", "solver_status", "iterations")
        return {"model": "B", "scenario": self.name, "t_end": self.t_end,
                "stage": "gains" if self.gains is not None else "head_force",
                **{k: main[k] for k in keys}, "status": self.status,
                "wall_s": self.wall_s, "gains": self.gains, "head_force": self.head_force}

    def tables(self) -> dict[str, dict[str, NDArray[Any]]]:
        """Each stage's scan of ``alpha3``, thesis designs and front (``--out``).

        Returns
        -------
        dict
            Per stage present (``head_force``, ``gains``): ``<stage>_scan``
            (``alpha3, cost``), ``<stage>_thesis`` (the thesis's designs and their
            costs) and, for the gains, ``gains_front`` (one row per effort weight).
        """
        from mbopt.io.tables import records_table

        out: dict[str, dict[str, NDArray[Any]]] = {}
        for part, d in (("head_force", self.head_force), ("gains", self.gains)):
            for key, name in (("scan", "scan"), ("thesis_designs", "thesis"),
                              ("front", "front")):
                if d is not None and d.get(key):
                    out[f"{part}_{name}"] = records_table(d[key])
        return out


def _head_force_stage(problem: Any, fl: PathFollowing, mesh: NDArray[np.float64],
                      base: Any, t_all: NDArray[np.float64], guess: tuple[Any, Any],
                      method: Collocation, solver: Ipopt, ck: StageLog) -> dict[str, Any]:
    """Head forces with ``alpha3`` designed; fixed-stiffness solves for the thesis's
    values and the scan (one NLP with ``alpha3`` a parameter); the tracked execution of
    the optimum on the plant; each solved part kept in ``ck``."""
    sc, s = problem.scenario, problem.settings
    hf, dz = s["head_force"], s["design"]
    opt = sc.optimal
    bound = np.asarray(opt["force_bound"], dtype=float) if opt.get("force_bound") \
        is not None else np.abs(base.force).max(axis=0)
    bound = np.broadcast_to(bound, (3,)).copy()
    rate = None if opt.get("force_rate") is None else \
        np.broadcast_to(np.asarray(opt["force_rate"], dtype=float), (3,)).copy()
    budget = (1.0 - float(opt.get("effort_margin", 1e-3))) * base.effort \
        if hf["budget"] == "passivity" else np.inf
    box = tuple(dz["alpha3_bounds"])
    kind, c = dz["stiffness_cost"], dz["stiffness_price"]
    common = {"mesh": mesh, "xi0": sc.xi0, "force_bound": bound, "force_rate": rate,
              "budget": budget, "weight_orientation": hf["weight_orientation"],
              "weight_effort": hf["weight_effort"]}
    rho, w_th = hf["weight_effort"], hf["weight_orientation"]

    def split(r: OcpResult, a3: float) -> dict[str, Any]:
        eff, track, orient = (float(v) for v in r.integrals)
        js = _price_value(kind, c, a3)
        return {"design": {"alpha3": a3}, "tracking_cost": track,
                "orientation_cost": w_th * orient, "effort_cost": rho * eff,
                "effort": eff, "stiffness_cost": js,
                "cost": track + w_th * orient + rho * eff + js,
                "solver_status": r.status, "iterations": r.iterations}

    built: list[OcpSolver] = []  # the fixed-stiffness NLP, built when first needed

    def fixed(a: float) -> dict[str, Any]:
        if not built:
            built.append(OcpSolver(head_force_problem(fl, alpha3_bounds=None, **common),
                                   method, solver))
        return split(built[0].solve(guess, parameter_values={"alpha3": a,
                                                             "weight_effort": rho}), a)

    thesis = [ck.part(f"head_force/thesis/{i}", partial(fixed, float(a)))
              for i, a in enumerate(dz["thesis_alpha3"])]
    scan = [ck.part(f"head_force/scan/{i}", partial(fixed, float(a)))
            for i, a in enumerate(_scan_values(box, s["evidence"]["scan_points"]))]

    def design() -> dict[str, Any]:
        a_ref = float(np.clip(fl.alpha3, *box))
        ocp = head_force_problem(fl, alpha3_bounds=box, alpha3_guess=a_ref,
                                 price=stiffness_price(kind, c, 1), **common)
        r = OcpSolver(ocp, method, solver).solve((*guess, [a_ref]))
        d = split(r, float(r.design["alpha3"]))
        d.update(nlp_cost=r.cost, wall_s=r.wall_s, _arrays={"t": r.t, "x": r.x, "u": r.u})
        return d

    out = ck.part("head_force/design", design)
    plan = out.pop(ARRAYS)
    a3 = float(out["design"]["alpha3"])
    out.update(thesis_designs=thesis,
               scan=[{"alpha3": p["design"]["alpha3"], "cost": p["cost"]} for p in scan],
               effort_budget=float(budget) if np.isfinite(budget) else None,
               force_bound=bound.tolist())

    def resimulation() -> dict[str, Any]:
        # independent check: execute the plan on the plant (mbopt follow's default
        # execution: feedforward plus the passivity law around the plan), score it
        run = with_leg_stiffness(fl, a3).track(plan["t"], plan["x"], plan["u"],
                                               xi0=sc.xi0, t_eval=t_all)
        orient = float(simpson(run.orientation_error**2, x=run.t))  # samples
        sim_cost = (run.integrated_head_error + w_th * orient + rho * run.effort
                    + out["stiffness_cost"])
        return {"tracking_cost": run.integrated_head_error,
                "effort_cost": rho * run.effort, "cost": sim_cost,
                "relative_difference": abs(sim_cost - out["cost"]) / out["cost"]}

    out["resimulation"] = ck.part("head_force/resimulation", resimulation)
    return out


def _gains_stage(problem: Any, fl: PathFollowing, mesh: NDArray[np.float64],
                 t_all: NDArray[np.float64], guess: tuple[Any, Any], method: Collocation,
                 solver: Ipopt, ck: StageLog) -> dict[str, Any]:
    """``(alpha3, Lambda, L)`` designed on the closed loop; the thesis's designs, the
    scan of ``alpha3`` at the optimal gains and the re-simulation are simulated; each
    solved part kept in ``ck`` (a front point hands its solution on as the next one's
    warm start)."""
    sc, s = problem.scenario, problem.settings
    dz, rho = s["design"], s["gains"]["weight_effort"]
    kind, c = dz["stiffness_cost"], dz["stiffness_price"]
    box = np.array([dz["alpha3_bounds"]] + [dz["Lambda_bounds"]] * 3 + [dz["L_bounds"]] * 3)

    def simulated(f: PathFollowing, weight: float) -> dict[str, Any]:
        run = f.simulate(problem.t_end, xi0=sc.xi0, t_eval=t_all)
        js = _price_value(kind, c, f.alpha3)
        return {"design": {"alpha3": f.alpha3, "Lambda": np.diag(f.Lambda).tolist(),
                           "L": np.diag(f.L).tolist()},
                "tracking_cost": run.integrated_head_error, "effort_cost": weight * run.effort,
                "effort": run.effort, "stiffness_cost": js,
                "cost": run.integrated_head_error + weight * run.effort + js}

    def thesis_design(a: float) -> dict[str, Any]:
        d = simulated(with_leg_stiffness(fl, a), rho)
        own = simulated(_own_basis(fl, a), rho)
        d["own_basis"] = {k: own[k] for k in ("tracking_cost", "effort_cost", "cost")}
        return d

    thesis = [ck.part(f"gains/thesis/{i}", partial(thesis_design, float(a)))
              for i, a in enumerate(dz["thesis_alpha3"])]
    start = np.clip(np.r_[fl.alpha3, np.diag(fl.Lambda), np.diag(fl.L)], box[:, 0], box[:, 1])
    built: list[OcpSolver] = []  # the closed-loop NLP, built when first needed

    def nlp() -> OcpSolver:
        if not built:
            ocp = closed_loop_problem(fl, mesh=mesh, xi0=sc.xi0, weight_effort=rho,
                                      bounds=box, guess=start,
                                      price=stiffness_price(kind, c, len(GAIN_NAMES)))
            built.append(OcpSolver(ocp, method, solver))
        return built[0]

    def split(res: OcpResult, weight: float) -> dict[str, Any]:
        v = np.array([res.design[k] for k in GAIN_NAMES])
        eff, track = (float(x) for x in res.integrals)
        js = _price_value(kind, c, float(v[0]))
        # the next solve's warm start: what an OcpResult guess hands on
        warm = {"x": res.x, "u": res.u, "design": np.array(list(res.design.values()))}
        return {"design": {"alpha3": float(v[0]), "Lambda": v[1:4].tolist(),
                           "L": v[4:7].tolist()},
                "tracking_cost": track, "effort_cost": weight * eff, "effort": eff,
                "stiffness_cost": js, "cost": track + weight * eff + js,
                "nlp_cost": res.cost, "solver_status": res.status,
                "iterations": res.iterations, "wall_s": res.wall_s, ARRAYS: warm}

    out = ck.part("gains/design", lambda: split(
        nlp().solve((*guess, start), parameter_values={"weight_effort": rho}), rho))
    warm = out.pop(ARRAYS)
    g = out["design"]
    v = np.r_[g["alpha3"], g["Lambda"], g["L"]]

    def resimulation() -> dict[str, Any]:
        sim = simulated(with_leg_stiffness(fl, v[0], Lambda=v[1:4], L=v[4:7]), rho)
        return {**{k: sim[k] for k in ("tracking_cost", "effort_cost", "cost")},
                "relative_difference": abs(sim["cost"] - out["cost"]) / out["cost"]}

    out["resimulation"] = ck.part("gains/resimulation", resimulation)
    out["thesis_designs"] = thesis

    def scan_point(a: float) -> dict[str, Any]:
        f = with_leg_stiffness(fl, a, Lambda=v[1:4], L=v[4:7])
        return {"alpha3": a, "cost": simulated(f, rho)["cost"]}

    points = _scan_values(tuple(dz["alpha3_bounds"]), s["evidence"]["scan_points"])
    out["scan"] = [ck.part(f"gains/scan/{i}", partial(scan_point, float(a)))
                   for i, a in enumerate(points)]
    front = []
    for i, w in enumerate(s["evidence"]["front_weights"]):
        def point(w: float = float(w), warm: dict[str, Any] = warm) -> dict[str, Any]:
            p = split(nlp().solve((warm["x"], warm["u"], warm["design"]),
                                  parameter_values={"weight_effort": w}), w)
            return {"weight_effort": w, "design": p["design"],
                    "tracking_cost": p["tracking_cost"], "effort": p["effort"],
                    "solver_status": p["solver_status"], ARRAYS: p[ARRAYS]}

        p = ck.part(f"gains/front/{i}", point)
        warm = p.pop(ARRAYS)
        front.append(p)
    out["front"] = front
    return out


def run_codesign_locomotion(problem: Any, *, progress: Any = None,
                            checkpoint: str | Path | None = None
                            ) -> LocomotionCodesignResult:
    """Run the model-B co-design of a
    :class:`~mbopt.jobs.codesign_locomotion.scenario.LocomotionCodesign` problem.

    Parameters
    ----------
    problem : LocomotionCodesign
        The problem
        (:func:`~mbopt.jobs.codesign_locomotion.scenario.load_codesign_locomotion`).
    progress : callable, optional
        Called with the fraction of the stages done.
    checkpoint : str or Path, optional
        Keep each solved part (thesis design, scan point, co-design NLP,
        re-simulation, front point) in this log
        (:mod:`mbopt.jobs.codesign_locomotion.resume`); a rerun of the same validated
        problem with the same log loads the parts it holds instead of solving them
        (a warning ``resumed stage ... from PATH`` says so) and returns the same
        result. ``mbopt codesign --out DIR`` keeps it in
        ``DIR/codesign-checkpoint.jsonl``.

    Returns
    -------
    LocomotionCodesignResult
        Designs, costs, the thesis's stiffnesses, scans, front and checks.

    Raises
    ------
    SolverError
        If Ipopt (status in the error) or an integrator fails.
    ConfigError
        If the checkpoint cannot be created or another run holds it.
    """
    t0 = time.perf_counter()
    sc, s = problem.scenario, problem.settings
    fl, T, cd = sc.controller, problem.t_end, s["codesign"]
    mesh = geometric_mesh(T, dt_max=cd["dt_max"], dt_min=cd["dt_min"], growth=cd["growth"])
    t_all = np.union1d(np.linspace(0.0, T, 201), mesh)
    method = Collocation(degree=cd["degree"])
    solver = Ipopt(max_iter=cd["max_iter"])
    base = fl.simulate(T, xi0=sc.xi0, t_eval=t_all)
    X, U = passivity_guess(base, mesh)
    if progress is not None:
        progress(0.05)
    head = gains = None
    ck = StageLog(checkpoint, problem)
    try:
        if s["head_force"]["enabled"]:
            with stage("head-force and stiffness"):
                head = _head_force_stage(problem, fl, mesh, base, t_all, (X, U), method,
                                         solver, ck)
            ck.report("head_force")
            log.info("head-force co-design: alpha3 = %.4g", head["design"]["alpha3"])
        if progress is not None:
            progress(0.5)
        if s["gains"]["enabled"]:
            with stage("path-following gains"):
                gains = _gains_stage(problem, fl, mesh, t_all,
                                     (X, np.zeros((len(mesh) - 1, 1))), method, solver, ck)
            ck.report("gains")
            log.info("gain co-design: %s", gains["design"])
    finally:  # an interruption keeps the parts solved so far
        ck.close()
    if progress is not None:
        progress(1.0)
    return LocomotionCodesignResult(name=problem.name, t_end=T, head_force=head,
                                    gains=gains, wall_s=time.perf_counter() - t0)
