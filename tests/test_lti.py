"""Exact LTI discretisation (mbopt.numerics.lti) against independent methods."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
import scipy.integrate as si
import scipy.linalg as sla
from scipy.signal import cont2discrete

from mbopt.errors import ConfigError
from mbopt.numerics.lti import (
    foh_step,
    foh_step_mx,
    interval_cost,
    interval_cost_mx,
    step_norm_bound,
    van_loan,
    van_loan_mx,
    zoh_step,
    zoh_step_mx,
)


@pytest.fixture(scope="module")
def system() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A damped oscillator pair with one fast mode (stiff), two inputs, and a weight with
    cross terms."""
    rng = np.random.default_rng(3)
    A = np.array([[0.0, 1.0, 0.0, 0.0], [-4.0, -0.3, 0.5, 0.0],
                  [0.0, 0.0, 0.0, 1.0], [0.2, 0.0, -400.0, -40.0]])
    B = rng.standard_normal((4, 2))
    L = rng.standard_normal((6, 6))
    W = L @ L.T / 6.0
    return A, B, W


def _mx_eval(fun: ca.Function, *args: object) -> list[np.ndarray]:
    return [np.asarray(v) for v in fun(*args)]


def test_steps_match_cont2discrete(system) -> None:
    """Zero- and first-order hold against scipy.signal.cont2discrete (Pade expm of its own
    augmented matrices; its FOH uses the state x - G1 u, so B_d = G0 + Phi G1)."""
    A, B, _ = system
    C, D = np.eye(4), np.zeros((4, 2))
    for dt in (0.01, 0.3):
        Phi, Gam = zoh_step(A, B, dt)
        Ad, Bd, *_ = cont2discrete((A, B, C, D), dt, method="zoh")
        np.testing.assert_allclose(Phi, Ad, rtol=0, atol=1e-12)
        np.testing.assert_allclose(Gam, Bd, rtol=0, atol=1e-12)
        Phi, G0, G1 = foh_step(A, B, dt)
        Ad, Bd, _, Dd, _ = cont2discrete((A, B, C, D), dt, method="foh")
        np.testing.assert_allclose(Phi, Ad, rtol=0, atol=1e-12)
        np.testing.assert_allclose(G0 + Phi @ G1, Bd, rtol=0, atol=1e-12)
        np.testing.assert_allclose(G1, Dd, rtol=0, atol=1e-12)


def test_symbolic_steps_match_numeric(system) -> None:
    """The CasADi Taylor exponentials equal scipy's to rounding, with the parameter
    entering A symbolically."""
    A, B, _ = system
    k = ca.MX.sym("k")
    Am = ca.MX(ca.DM(A))
    Am[3, 2] = -k
    Bm = ca.MX(ca.DM(B))
    dt = 0.3
    norm = step_norm_bound(A, B, dt)
    fz = ca.Function("z", [k], list(zoh_step_mx(Am, Bm, dt, norm=norm)))
    ff = ca.Function("f", [k], list(foh_step_mx(Am, Bm, dt, norm=norm)))
    for got, ref in zip(_mx_eval(fz, 400.0) + _mx_eval(ff, 400.0),
                        [*zoh_step(A, B, dt), *foh_step(A, B, dt)], strict=True):
        np.testing.assert_allclose(got, ref, rtol=0, atol=1e-12 * max(1.0, np.abs(ref).max()))


def test_van_loan_matches_quadrature(system) -> None:
    """The Gramian against adaptive quadrature of expm(F' t) Q expm(F t)."""
    A, _, W = system
    Q = W[:4, :4]
    for h in (0.05, 2.0):
        E, G = van_loan(A, Q, h)
        ref, _ = si.quad_vec(lambda t: sla.expm(A.T * t) @ Q @ sla.expm(A * t), 0.0, h,
                             epsabs=1e-14, epsrel=1e-12)
        np.testing.assert_allclose(E, sla.expm(A * h), rtol=0, atol=1e-12)
        np.testing.assert_allclose(G, ref, rtol=0, atol=1e-10 * np.abs(ref).max())
        np.testing.assert_array_equal(G, G.T)
        qn = float(np.abs(Q).sum(axis=0).max())
        Fm, Qm = ca.MX.sym("F", 4, 4), ca.MX.sym("Q", 4, 4)
        f = ca.Function("vl", [Fm, Qm], list(van_loan_mx(
            Fm, Qm / qn, h, norm=float(np.abs(A).sum(axis=0).max()) + 1.0)))
        Es, Gs = _mx_eval(f, A, Q)
        np.testing.assert_allclose(Es, E, rtol=0, atol=1e-12)
        np.testing.assert_allclose(Gs * qn, G, rtol=0, atol=1e-12 * np.abs(G).max())


@pytest.mark.parametrize("hold", ["zoh", "foh"])
def test_interval_cost_matches_simulation(system, hold: str) -> None:
    """``v' W v`` and ``G v`` against an ODE solution (Radau, tight tolerances) and adaptive
    quadrature of the running cost along it."""
    A, B, W = system
    h = 0.7
    rng = np.random.default_rng(0)
    x0, u0, u1 = rng.standard_normal(4), rng.standard_normal(2), rng.standard_normal(2)

    def u(t: float) -> np.ndarray:
        return u0 if hold == "zoh" else u0 + (u1 - u0) * t / h

    sol = si.solve_ivp(lambda t, x: A @ x + B @ u(t), (0.0, h), x0, method="Radau",
                       rtol=1e-12, atol=1e-14, dense_output=True)

    def running(t: float) -> float:
        z = np.r_[sol.sol(t), u(t)]
        return float(z @ W @ z)

    ref, _ = si.quad(running, 0.0, h, epsabs=1e-13, epsrel=1e-11, limit=200)
    G, Wv = interval_cost(A, B, W, h, hold=hold)  # type: ignore[arg-type]
    v = np.r_[x0, u0] if hold == "zoh" else np.r_[x0, u0, u1]
    assert v @ Wv @ v == pytest.approx(ref, rel=1e-8)
    np.testing.assert_allclose(G @ v, sol.y[:, -1], rtol=0, atol=1e-8)
    Am, Bm, Wm = ca.MX.sym("A", 4, 4), ca.MX.sym("B", 4, 2), ca.MX.sym("W", 6, 6)
    norm = float(np.abs(A).sum(axis=0).max() + np.abs(B).sum(axis=0).max()
                 + np.abs(W).sum(axis=0).max()) + 2.0 / h
    f = ca.Function("c", [Am, Bm, Wm], list(interval_cost_mx(
        Am, Bm, Wm, h, hold=hold, norm=norm)))  # type: ignore[arg-type]
    Gs, Ws = _mx_eval(f, A, B, W)
    np.testing.assert_allclose(Gs, G, rtol=0, atol=1e-11)
    np.testing.assert_allclose(Ws, Wv, rtol=0, atol=1e-10 * np.abs(Wv).max())


def test_invalid_arguments() -> None:
    with pytest.raises(ConfigError, match="hold"):
        interval_cost(np.eye(2), np.ones((2, 1)), np.eye(3), 1.0, hold="rk")  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="square"):
        van_loan(np.eye(2), np.eye(3), 1.0)
    with pytest.raises(ConfigError, match="h must"):
        van_loan(np.eye(2), np.eye(2), 0.0)
