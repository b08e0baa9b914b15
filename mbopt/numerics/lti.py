"""Exact discretisation of linear time-invariant systems over one interval.

For ``x' = A x + B u(t)`` and one interval of length ``h``, every exact map here is
read off one matrix exponential of an augmented matrix (:func:`augmented`):

* zero-order hold (``u`` held): ``x+ = Phi x + Gamma u`` with
  ``[Phi Gamma; 0 I] = expm([A h, B h; 0 0])`` (:func:`zoh_step`);
* first-order hold (``u`` linear between samples): ``x+ = Phi x + G0 u_k + G1 u_{k+1}``
  from ``expm([A h, B h, 0; 0 0 I; 0 0 0])`` (:func:`foh_step`);
* quadratic costs over the interval (Van Loan's method):
  ``W = int_0^h expm(F' t) Q expm(F t) dt`` for an augmented ``F``
  (:func:`van_loan`), and with it the exact cost of a quadratic running cost of
  ``(x, u)`` under either hold (:func:`interval_cost`).

Each has a numeric variant (NumPy, ``scipy.linalg.expm``) and a symbolic one (suffix
``_mx``, CasADi ``MX`` with the scaling-and-squaring Taylor exponential of
:func:`mbopt.numerics.expm.expm_taylor`), so a solver differentiating through the
exact discretisation gets exact derivatives with respect to whatever enters ``A``,
``B`` or ``Q``. The symbolic variants take ``norm``, an upper bound of the 1-norm of
the augmented matrix over every value it takes (it fixes the number of squarings);
:func:`step_norm_bound` gives the usual one.
"""

from __future__ import annotations

from typing import Any, Literal

import casadi as ca
import numpy as np
import scipy.linalg as sla
from numpy.typing import ArrayLike, NDArray

from mbopt.errors import ConfigError
from mbopt.numerics.expm import TAYLOR_DEGREE, expm_taylor, squarings_for

__all__ = ["augmented", "augmented_step", "foh_rollout", "foh_step", "foh_step_mx", "interval_cost",
           "interval_cost_mx", "simulate_foh", "step_norm_bound", "van_loan", "van_loan_mx",
           "zoh_step", "zoh_step_mx"]

Hold = Literal["zoh", "foh"]


def augmented(A: Any, Bs: Any, *, linear: bool) -> Any:
    """``[A, B S, 0; 0, 0, I; 0, 0, 0]`` (``linear``) or ``[A, B S; 0, 0]``.

    The state ``(x, s, s')`` of an input that is linear in time on a step (or
    ``(x, s)`` of a held one) evolves with this matrix, so one exponential maps a whole
    step exactly. With ``A h`` and ``B h`` in place of ``A`` and ``B``, the last block
    holds the increment of the input over the step instead of its slope.

    Parameters
    ----------
    A : ndarray or casadi.MX
        State matrix.
    Bs : ndarray or casadi.MX, shape (nx, nc)
        Input matrix (times the input shapes, if any).
    linear : bool
        Whether the slopes are states too.

    Returns
    -------
    ndarray or casadi.MX
        The augmented matrix (numeric if ``A`` is).
    """
    nx, nc = int(A.shape[0]), int(Bs.shape[1])
    n = nx + nc * (2 if linear else 1)
    if isinstance(A, np.ndarray):
        Z = np.zeros((n, n))
        Z[:nx, :nx] = A
        Z[:nx, nx:nx + nc] = Bs
        if linear:
            Z[nx:nx + nc, nx + nc:] = np.eye(nc)
        return Z
    top = [A, Bs] + ([ca.MX.zeros(nx, nc)] if linear else [])
    rows = [ca.horzcat(*top)]
    if linear:
        rows.append(ca.horzcat(ca.MX.zeros(nc, nx + nc), ca.MX.eye(nc)))
    rows.append(ca.MX.zeros(nc, n))
    return ca.vertcat(*rows)


def augmented_step(A: NDArray[np.float64], Bs: NDArray[np.float64], h: float, *,
                   linear: bool) -> NDArray[np.float64]:
    """The exact map of one step of length ``h``: ``x+ = M (x, s[, s'])``.

    Parameters
    ----------
    A : ndarray
        State matrix.
    Bs : ndarray, shape (nx, nc)
        Input matrix times the input shapes.
    h : float
        Step length.
    linear : bool
        Whether the input is ``s + s' t`` on the step (else held at ``s``).

    Returns
    -------
    ndarray, shape (nx, nx + nc) or (nx, nx + 2 nc)
        The first ``nx`` rows of ``expm(augmented(A, Bs) h)``.
    """
    nx = A.shape[0]
    return np.asarray(sla.expm(augmented(A, Bs, linear=linear) * h)[:nx])


def step_norm_bound(A: NDArray[np.float64], B: NDArray[np.float64], dt: float) -> float:
    """``(2 ||A||_1 + ||B||_1) dt + 1``: a bound of the first-order-hold matrix's norm.

    Evaluate ``A`` and ``B`` at the worst case of the parameters (the largest gains);
    the factor 2 and the 1 leave room for the other values the matrices take.

    Parameters
    ----------
    A, B : ndarray
        System matrices at the worst case.
    dt : float
        Step length.

    Returns
    -------
    float
        The ``norm`` argument of :func:`foh_step_mx` or :func:`zoh_step_mx`.
    """
    return (2.0 * float(np.abs(A).sum(axis=0).max())
            + float(np.abs(B).sum(axis=0).max())) * dt + 1.0


def zoh_step(A: NDArray[np.float64], B: NDArray[np.float64], dt: float
             ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Exact zero-order-hold step matrices.

    Parameters
    ----------
    A, B : ndarray
        System matrices, shapes ``(nx, nx)`` and ``(nx, nu)``.
    dt : float
        Step length.

    Returns
    -------
    Phi, Gamma : ndarray
        ``x+ = Phi x + Gamma u``.
    """
    nx = A.shape[0]
    E = sla.expm(augmented(np.asarray(A) * dt, np.asarray(B) * dt, linear=False))
    return E[:nx, :nx], E[:nx, nx:]


def zoh_step_mx(A: ca.MX, B: ca.MX, dt: float, *, norm: float,
                degree: int = TAYLOR_DEGREE) -> tuple[ca.MX, ca.MX]:
    """Symbolic :func:`zoh_step`.

    Parameters
    ----------
    A, B : casadi.MX
        System matrices.
    dt : float
        Step length.
    norm : float
        Upper bound of ``||[A dt, B dt; 0, 0]||_1`` over every value it takes.
    degree : int
        Taylor degree of the exponential.

    Returns
    -------
    Phi, Gamma : casadi.MX
        ``x+ = Phi x + Gamma u``.
    """
    nx = int(A.shape[0])
    E = expm_taylor(augmented(A * dt, B * dt, linear=False), squarings_for(norm), degree)
    return E[:nx, :nx], E[:nx, nx:]


def foh_step(A: NDArray[np.float64], B: NDArray[np.float64],
             dt: float) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Exact first-order-hold step matrices.

    Parameters
    ----------
    A, B : ndarray
        System matrices, shapes ``(nx, nx)`` and ``(nx, nu)``.
    dt : float
        Step length.

    Returns
    -------
    Phi, G0, G1 : ndarray
        ``x+ = Phi x + G0 u_k + G1 u_{k+1}``.
    """
    nx, nu = B.shape
    E = sla.expm(augmented(np.asarray(A) * dt, np.asarray(B) * dt, linear=True))
    return E[:nx, :nx], E[:nx, nx:nx + nu] - E[:nx, nx + nu:], E[:nx, nx + nu:]


def foh_step_mx(A: ca.MX, B: ca.MX, dt: float, *, norm: float,
                degree: int = TAYLOR_DEGREE) -> tuple[ca.MX, ca.MX, ca.MX]:
    """Symbolic :func:`foh_step`.

    Parameters
    ----------
    A, B : casadi.MX
        System matrices.
    dt : float
        Step length.
    norm : float
        Upper bound of ``||[A dt, B dt, 0; 0, 0, I; 0, 0, 0]||_1`` over every value it
        takes (e.g. :func:`step_norm_bound` at the worst case).
    degree : int
        Taylor degree of the exponential.

    Returns
    -------
    Phi, G0, G1 : casadi.MX
        ``x+ = Phi x + G0 u_k + G1 u_{k+1}``.
    """
    nx, nu = int(A.shape[0]), int(B.shape[1])
    E = expm_taylor(augmented(A * dt, B * dt, linear=True), squarings_for(norm), degree)
    G1 = E[:nx, nx:nx + nu]
    G2 = E[:nx, nx + nu:]
    return E[:nx, :nx], G1 - G2, G2


def foh_rollout(Phi: Any, G0: Any, G1: Any, x0: Any, U: Any) -> list[Any]:
    """States after each first-order-hold step from ``x0`` with input samples ``U``.

    Parameters
    ----------
    Phi, G0, G1 : casadi.MX or casadi.DM
        Step matrices (:func:`foh_step_mx`).
    x0 : casadi.MX or casadi.DM
        Initial state.
    U : casadi.MX or casadi.DM, shape (nu, m + 1)
        Input samples at the ``m + 1`` nodes.

    Returns
    -------
    list
        The ``m + 1`` node states, ``x0`` first.
    """
    xs = [x0]
    for j in range(int(U.shape[1]) - 1):
        xs.append(ca.mtimes(Phi, xs[-1]) + ca.mtimes(G0, U[:, j])
                  + ca.mtimes(G1, U[:, j + 1]))
    return xs


def _van_loan_block(F: Any, Q: Any, n: int, zeros: Any) -> Any:
    """``[-F', Q; 0, F]`` (NumPy or CasADi)."""
    if isinstance(F, np.ndarray):
        return np.block([[-F.T, Q], [np.zeros((n, n)), F]])
    return ca.vertcat(ca.horzcat(-F.T, Q), ca.horzcat(zeros, F))


def van_loan(F: ArrayLike, Q: ArrayLike, h: float
             ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``expm(F h)`` and the Gramian ``W = int_0^h expm(F' t) Q expm(F t) dt``.

    Van Loan's method: ``expm([-F', Q; 0, F] tau) = [., expm(-F' tau) W(tau); 0,
    expm(F tau)]``, on a sub-step ``tau = h / 2^s`` short enough that the block matrix
    has norm at most 1/2 (so the exponential of the unstable ``-F'`` block loses
    nothing), then ``s`` doublings ``W(2 tau) = W(tau) + expm(F tau)' W(tau)
    expm(F tau)``.

    Parameters
    ----------
    F : array_like, shape (n, n)
        Generator (e.g. an :func:`augmented` matrix).
    Q : array_like, shape (n, n)
        Symmetric weight.
    h : float
        Interval length (> 0).

    Returns
    -------
    E, W : ndarray
        ``expm(F h)`` and the symmetric Gramian.
    """
    Fa, Qa = np.asarray(F, dtype=float), np.asarray(Q, dtype=float)
    n = Fa.shape[0]
    if Fa.shape != (n, n) or Qa.shape != (n, n):
        raise ConfigError(f"F and Q must be square of one size, got {Fa.shape} and "
                          f"{Qa.shape}")
    if not (np.isfinite(h) and h > 0):
        raise ConfigError(f"h must be finite and > 0, got {h!r}")
    q = float(np.abs(Qa).sum(axis=0).max())
    qs = 1.0 if q == 0.0 else q  # W is linear in Q: exponentiate Q / ||Q||
    M = _van_loan_block(Fa, Qa / qs, n, None)
    s = squarings_for(float(np.abs(M).sum(axis=0).max()) * h)
    C = sla.expm(M * (h / 2.0**s))
    E, W = C[n:, n:], C[n:, n:].T @ C[:n, n:]
    for _ in range(s):
        W = W + E.T @ W @ E
        E = E @ E
    W = 0.5 * (W + W.T) * qs
    return E, W


def van_loan_mx(F: ca.MX, Q: ca.MX, h: float, *, norm: float,
                degree: int = TAYLOR_DEGREE) -> tuple[ca.MX, ca.MX]:
    """Symbolic :func:`van_loan`.

    Parameters
    ----------
    F, Q : casadi.MX
        Generator and symmetric weight, both ``(n, n)``.
    h : float
        Interval length.
    norm : float
        Upper bound of ``||[-F', Q; 0, F]||_1`` over every value it takes (scale
        ``Q`` to unit size and the result back: ``W`` is linear in ``Q``).
    degree : int
        Taylor degree of the exponential.

    Returns
    -------
    E, W : casadi.MX
        ``expm(F h)`` and the Gramian.
    """
    n = int(F.shape[0])
    s = squarings_for(norm * h)
    C = expm_taylor(_van_loan_block(F, Q, n, ca.MX.zeros(n, n)) * (h / 2.0**s), 0, degree)
    E = C[n:, n:]
    W = ca.mtimes(E.T, C[:n, n:])
    for _ in range(s):
        W = W + ca.mtimes(ca.mtimes(E.T, W), E)
        E = ca.mtimes(E, E)
    return E, 0.5 * (W + W.T)


def _cost_generator(A: Any, B: Any, weight: Any, h: float, hold: Hold
                    ) -> tuple[Any, Any, Any]:
    """Augmented generator, its weight, and the map from ``v`` to the augmented state."""
    if hold not in ("zoh", "foh"):
        raise ConfigError(f"hold must be 'zoh' or 'foh', got {hold!r}")
    nx, nu = int(A.shape[0]), int(B.shape[1])
    linear = hold == "foh"
    F = augmented(A, B, linear=linear)
    n = nx + nu * (2 if linear else 1)
    numeric = isinstance(A, np.ndarray)
    # the running cost weighs (x, u) = the first nx + nu entries of the augmented state
    S = np.zeros((nx + nu, n))
    S[:, :nx + nu] = np.eye(nx + nu)
    Qz = S.T @ weight @ S if numeric else ca.mtimes(ca.mtimes(ca.DM(S).T, weight), ca.DM(S))
    # v = (x_k, u_k[, u_{k+1}]) -> (x, u, u') with u' = (u_{k+1} - u_k) / h
    T = np.eye(n)
    if linear:
        T[nx + nu:, nx:nx + nu] = -np.eye(nu) / h
        T[nx + nu:, nx + nu:] = np.eye(nu) / h
    return F, Qz, T


def interval_cost(A: ArrayLike, B: ArrayLike, weight: ArrayLike, h: float, *,
                  hold: Hold = "zoh") -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Exact cost ``int_0^h [x; u]' weight [x; u] dt`` of one interval, as a quadratic form.

    With ``v = (x_k, u_k)`` (``"zoh"``: ``u`` held) or ``v = (x_k, u_k, u_{k+1})``
    (``"foh"``: ``u`` linear from ``u_k`` to ``u_{k+1}``), the cost is ``v' W v`` and
    the state at the end of the interval is ``G v``.

    Parameters
    ----------
    A, B : array_like
        System matrices, shapes ``(nx, nx)`` and ``(nx, nu)``.
    weight : array_like, shape (nx + nu, nx + nu)
        Symmetric weight of ``(x, u)`` (cross terms allowed).
    h : float
        Interval length.
    hold : {"zoh", "foh"}
        How the input varies over the interval.

    Returns
    -------
    G, W : ndarray
        ``x(h) = G v`` and ``cost = v' W v``.
    """
    Aa, Ba, Wa = (np.asarray(v, dtype=float) for v in (A, B, weight))
    nx, nu = Ba.shape
    if Aa.shape != (nx, nx) or Wa.shape != (nx + nu, nx + nu):
        raise ConfigError(f"A must be ({nx}, {nx}) and weight ({nx + nu}, {nx + nu}), got "
                          f"{Aa.shape} and {Wa.shape}")
    F, Qz, T = _cost_generator(Aa, Ba, Wa, h, hold)
    E, W = van_loan(F, Qz, h)
    return E[:nx] @ T, T.T @ W @ T


def interval_cost_mx(A: ca.MX, B: ca.MX, weight: ca.MX, h: float, *, hold: Hold = "zoh",
                     norm: float, degree: int = TAYLOR_DEGREE) -> tuple[ca.MX, ca.MX]:
    """Symbolic :func:`interval_cost`.

    Parameters
    ----------
    A, B : casadi.MX
        System matrices.
    weight : casadi.MX or casadi.DM, shape (nx + nu, nx + nu)
        Symmetric weight of ``(x, u)``.
    h : float
        Interval length.
    hold : {"zoh", "foh"}
        How the input varies over the interval.
    norm : float
        Upper bound of ``||[-F', Q; 0, F]||_1`` with ``F`` the :func:`augmented`
        matrix and ``Q`` the weight (see :func:`van_loan_mx`).
    degree : int
        Taylor degree of the exponential.

    Returns
    -------
    G, W : casadi.MX
        ``x(h) = G v`` and ``cost = v' W v``.
    """
    nx = int(A.shape[0])
    F, Qz, T = _cost_generator(A, B, ca.MX(weight), h, hold)
    E, W = van_loan_mx(F, Qz, h, norm=norm, degree=degree)
    Td = ca.DM(T)
    return ca.mtimes(E[:nx, :], Td), ca.mtimes(ca.mtimes(Td.T, W), Td)


def simulate_foh(A: NDArray[np.float64], B: NDArray[np.float64], t: ArrayLike,
                 U: ArrayLike, x0: ArrayLike | None = None) -> NDArray[np.float64]:
    """States on a time grid for inputs sampled on the same grid (linear in between).

    Parameters
    ----------
    A, B : ndarray
        System matrices.
    t : array_like, shape (N,)
        Strictly increasing times.
    U : array_like, shape (N, nu)
        Input samples.
    x0 : array_like, optional
        Initial state (default zero).

    Returns
    -------
    ndarray, shape (N, nx)
        States; exact for piecewise-linear inputs.
    """
    ta = np.asarray(t, dtype=float).ravel()
    Ua = np.asarray(U, dtype=float)
    nx = A.shape[0]
    if ta.size < 2 or not np.all(np.isfinite(ta)) or np.any(np.diff(ta) <= 0):
        raise ConfigError("t must hold at least two finite, strictly increasing times")
    if Ua.shape != (ta.size, B.shape[1]) or not np.all(np.isfinite(Ua)):
        raise ConfigError(f"inputs must be finite with shape ({ta.size}, {B.shape[1]}), got "
                          f"{Ua.shape}")
    X = np.empty((ta.size, nx))
    X[0] = 0.0 if x0 is None else np.asarray(x0, dtype=float)
    dts = np.round(np.diff(ta), 12)
    steps = {float(dt): foh_step(A, B, float(dt)) for dt in np.unique(dts)}
    if len(steps) == 1:  # uniform grid: input terms of all steps in two products
        Phi, G0, G1 = next(iter(steps.values()))
        drive = Ua[:-1] @ G0.T + Ua[1:] @ G1.T
        PhiT = Phi.T
        for k in range(ta.size - 1):
            X[k + 1] = X[k] @ PhiT + drive[k]
    else:
        for k in range(ta.size - 1):
            Phi, G0, G1 = steps[float(dts[k])]
            X[k + 1] = Phi @ X[k] + G0 @ Ua[k] + G1 @ Ua[k + 1]
    return X
