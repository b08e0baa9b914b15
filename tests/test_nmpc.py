"""Nonlinear MPC and real-time iteration of model A (mbopt.mpc.nmpc, mbopt.mpc.rti)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from mbopt.errors import ConfigError
from mbopt.models.shape_tracking import ShapeTrackingModel
from mbopt.mpc.nmpc import HorizonNlp, NmpcProblem, NonlinearMpc
from mbopt.mpc.rti import OutputFeedback, RealTimeIteration, simulate_closed_loop

ALPHA = {"alpha1": 0.1, "alpha2": 1000.0}


@pytest.fixture(scope="module")
def nlp() -> HorizonNlp:
    # small horizon so that the module runs in seconds: 4 intervals of pi/5, 2
    # collocation sub-intervals each, two modes (8 states)
    return HorizonNlp(NmpcProblem(model=ShapeTrackingModel(**ALPHA, n=2), horizon=4,
                                   substeps=2))


def test_problem_validation() -> None:
    m = ShapeTrackingModel(**ALPHA, n=1)
    with pytest.raises(ConfigError, match="substeps must be even"):
        NmpcProblem(model=m, substeps=3)
    with pytest.raises(ConfigError, match="lo < hi"):
        NmpcProblem(model=m, alpha3_bounds=(5.0, 5.0))
    with pytest.raises(ConfigError, match="alpha_nominal"):
        NmpcProblem(model=m, alpha_nominal=(500.0, 1.0))


def test_collocation_prediction_matches_exact_discretisation(nlp: HorizonNlp) -> None:
    ctl = NonlinearMpc(nlp)
    pb = nlp.problem
    x0 = np.zeros(pb.model.nx)
    sol, status, _, _ = ctl.solve(x0, 1.0)
    assert status == "Solve_Succeeded"
    S, A = nlp.split(sol["x"])
    # second method: the exact (matrix-exponential) discretisation with 16 sub-steps
    exact = pb.interval(substeps=16)
    x = x0
    M = 16
    for k in range(pb.horizon):
        t0 = 1.0 + k * pb.h
        U = pb.model.loads(pb.profile, t0 + pb.h / M * np.arange(M + 1)).T
        x = np.asarray(exact(x, A[k], U)[0]).ravel()
        # Radau IIA (order 5 at the sub-interval ends, L-stable): measured 1e-4 of the
        # state scale; the load is interpolated linearly by the exact method (error
        # ~ h^2/8 |u''| ~ 1e-3 relative), so 5e-3 of the scale is the bound
        assert np.max(np.abs((S[k] - x) / nlp.x_scale)) < 5e-3


def test_rti_iterated_converges_to_nmpc(nlp: HorizonNlp) -> None:
    x0 = np.zeros(nlp.nx)
    ctl = NonlinearMpc(nlp, tol=1e-12)
    sol, status, _, _ = ctl.solve(x0, 1.0)
    assert status == "Solve_Succeeded"
    a_ref = nlp.split(sol["x"])[1][0]
    for qp in ("osqp", "qpoases"):
        rti = RealTimeIteration(nlp, qp=qp, tol=1e-10)
        z, st, _, _, k = rti.solve(x0, 1.0, iterations=60)
        assert z is not None, st
        assert k < 60  # the step fell below tol: a fixed point, hence a KKT point
        # Ipopt relaxes its bounds by 1e-8 (relative, bound_relax_factor) and the
        # first control sits at a rate bound: 1e-8 x span 99 ~ 1e-6, so 1e-5
        np.testing.assert_allclose(nlp.split(z)[1][0], a_ref, atol=1e-5)


def test_closed_loop_rti_close_to_nmpc(nlp: HorizonNlp) -> None:
    steps = 10
    res_n = simulate_closed_loop(NonlinearMpc(nlp), steps=steps)
    res_r = simulate_closed_loop(RealTimeIteration(nlp), steps=steps)
    assert res_n.status == "ok" and res_r.status == "ok"
    loss = res_r.cost / res_n.cost - 1.0
    print(f"RTI loss {loss:.3e}, NMPC cost {res_n.cost:.4f}, time ratio "
          f"{np.median(res_r.solve_s) / np.median(res_n.solve_s):.3f}")
    # the RTI starts from a converged solution and tracks a slowly moving optimum
    # (the profile's period is 20 samples); measured loss 9e-4 here, 3e-3 and 1.1e-2
    # for the benchmark's longer horizons (docs/nmpc.md): a loss below 5 % means it
    # follows the NMPC, not just stays stable; it cannot beat a converged NMPC by more
    # than the solver tolerances either
    assert -1e-3 < loss < 0.05
    # warm start: later Ipopt steps need fewer iterations than the cold first one
    assert np.median(res_n.iterations[1:]) < res_n.iterations[0]
    d = res_r.to_dict()
    json.dumps(d)
    assert d["status"] == "ok" and d["steps"] == steps


def test_output_feedback_with_larger_plant(nlp: HorizonNlp) -> None:
    plant = ShapeTrackingModel(**ALPHA, n=3)
    steps = 8
    fb = OutputFeedback(noise_std=1e-4)
    res_s = simulate_closed_loop(NonlinearMpc(nlp), steps=steps, plant=plant)
    res_o = simulate_closed_loop(NonlinearMpc(nlp), steps=steps, plant=plant, feedback=fb)
    assert res_o.status == "ok"
    # the estimate follows the plant's leading modes (relative to the state scale):
    # noise 1e-4 on ~0.01 outputs and an unmodelled third mode, measured ~1e-2
    idx = np.r_[0:2, 3:5, 6:8, 9:11]
    err = np.abs(res_o.estimates[2:] - res_o.states[2:-1, idx]) / nlp.x_scale
    assert np.max(err) < 0.2
    assert res_o.cost == pytest.approx(res_s.cost, rel=0.05)


def test_failed_step_applies_shifted_plan(nlp: HorizonNlp, monkeypatch: pytest.MonkeyPatch
                                          ) -> None:
    ctl = NonlinearMpc(nlp)
    first = ctl.step(np.zeros(nlp.nx), 0.0)
    assert first.status == "ok"
    real = ctl.solve

    def failing(*args: object, **kwargs: object) -> tuple[dict, str, int, float]:
        sol, _, it, wall = real(*args, **kwargs)  # type: ignore[arg-type]
        return sol, "Maximum_Iterations_Exceeded", it, wall

    monkeypatch.setattr(ctl, "solve", failing)
    second = ctl.step(np.zeros(nlp.nx), nlp.problem.h)
    assert second.status == "failed"
    assert second.solver_status == "Maximum_Iterations_Exceeded"
    # the previous plan shifted by one interval; the gains are exact copies
    np.testing.assert_allclose(second.alpha, first.plan[1], rtol=1e-12)


def test_bench_nmpc_quick() -> None:
    from studies.benchmarks import bench_nmpc

    rows = bench_nmpc.main(["--quick"])
    assert set(rows) == {"nmpc", "rti-osqp", "rti-qpoases"}
    for d in rows.values():
        assert d["n_failed"] == 0 and d["median_s"] > 0
    # OSQP and qpOASES solve the same QPs: the same closed loop up to the QP
    # tolerances (OSQP eps 1e-7, polished), hence the same cost to 1e-4
    assert rows["rti-osqp"]["cost"] == pytest.approx(rows["rti-qpoases"]["cost"], rel=1e-4)
