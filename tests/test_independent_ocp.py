"""The transcriptions' interval maps against closed-form solutions.

The OCP tests solve whole problems, and the double integrator and the pendulum they use
are autonomous. So they cannot see a wrong collocation time, a stage of RK4 that has
lost its order, or a running-cost quadrature of lower order. Here one interval of each
transcription is evaluated directly on ODEs whose solutions are known in closed form.

* **Collocation** (Radau and Legendre, degree 3) is exact on polynomials of the
  collocation degree. For ``x' = 3 t^2 + u`` the solution ``x = t^3 + u t + const``
  is one of them, so every defect vanishes at the exact collocation states and the end
  value is exact. The interpolatory quadrature is exact for ``t^4`` (Radau: degree
  ``2d - 2``) and ``t^5`` (Legendre: ``2d - 1``). Only rounding remains: 1e-12.
* **RK4** on ``x' = -x + cos t + u`` has the solution
  ``x = (x0 - u - (cos t0 + sin t0)/2) e^-(t - t0) + u + (cos t + sin t)/2``. When the
  number of substeps doubles, the errors of the state and of the quadrature
  ``int x dt`` must fall by ``2^4 = 16``. The asymptotic regime is reached at
  ``dt = h/8``: measured ratios 16.4-16.8. Bounds: [12, 20].
"""

import casadi as ca
import numpy as np
import pytest

from mbopt.ocp import Collocation, MultipleShooting, OptimalControlProblem


def _problem(rhs, cost):
    x, u, t = ca.SX.sym("x"), ca.SX.sym("u"), ca.SX.sym("t")
    return OptimalControlProblem(dynamics=ca.Function("f", [x, u, t], [rhs(x, u, t)]),
                                 running_cost=ca.Function("l", [x, u, t], [cost(x, u, t)]),
                                 mesh=[0.0, 1.0], x0=[0.0])


@pytest.mark.parametrize("scheme, power", [("radau", 4), ("legendre", 5)])
def test_collocation_interval_is_exact_on_its_polynomials(scheme, power):
    """``x' = 3 t^2 + u`` on ``[t0, t0 + h] = [0.3, 0.8]``: zero defects and the exact end
    value at the exact collocation states; ``int t^power dt`` exact (1e-12)."""
    col = Collocation(degree=3, scheme=scheme)
    fun = col.interval(_problem(lambda x, u, t: 3 * t**2 + u, lambda x, u, t: t**power))
    t0, h, u, c = 0.3, 0.5, 0.7, -0.2

    def exact(t):
        return t**3 + u * t + c

    tc = t0 + h * np.asarray(col.points)
    defects, x_end, q = (np.asarray(a).ravel() for a in fun(exact(t0), exact(tc)[None, :], u,
                                                             t0, h))
    np.testing.assert_allclose(defects, 0.0, atol=1e-12)
    assert x_end[0] == pytest.approx(exact(t0 + h), abs=1e-12)
    t1 = t0 + h
    assert q[0] == pytest.approx((t1 ** (power + 1) - t0 ** (power + 1)) / (power + 1),
                                 abs=1e-12)


def _rk4_errors(substeps):
    t0, h, x0, u = 0.4, 1.0, 0.3, 0.25
    ms = MultipleShooting(substeps=substeps)
    fun = ms.interval(_problem(lambda x, u, t: -x + ca.cos(t) + u, lambda x, u, t: x))
    xf, q = (float(np.asarray(a).ravel()[0]) for a in fun(x0, u, t0, h))
    A = x0 - u - (np.cos(t0) + np.sin(t0)) / 2
    t1 = t0 + h
    x_exact = A * np.exp(-h) + u + (np.cos(t1) + np.sin(t1)) / 2
    q_exact = (A * (1 - np.exp(-h)) + u * h
               + (np.sin(t1) - np.cos(t1) - np.sin(t0) + np.cos(t0)) / 2)
    return abs(xf - x_exact), abs(q - q_exact)


def test_rk4_interval_is_fourth_order_in_state_and_quadrature():
    """State and running-cost errors of one interval fall by 16 per halving of the substep
    (bounds [12, 20]), for a time-dependent, state-dependent right-hand side and cost."""
    errs = np.array([_rk4_errors(m) for m in (8, 16, 32)])
    ratios = errs[:-1] / errs[1:]
    assert np.all((ratios > 12) & (ratios < 20)), ratios
