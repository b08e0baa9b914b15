"""Named mutants of mbopt's numerical cores, and a runner that tries each one on a copy.

Each mutant is a one-line change to the physics or the numerics: a sign, a transpose or
a dropped term. It is given as ``(file, exact original snippet, replacement,
description)``, plus the fast subset of the test suite that is meant to catch it.
The runner copies the repository to a temporary directory (without ``.git``, virtual
environments and caches). In that copy it applies one mutant at a time, runs the
subset with ``python -m pytest -x -q -p no:cacheprovider --timeout=120`` (a per-test
limit, so a mutant that makes a loop spin fails its test) and restores the file.
Tests that fail before any mutation (other work in progress) are deselected for every
mutant and reported.
``PYTHONPATH`` points to the copy, and a small pytest plugin stops the run unless
``mbopt`` really is imported from the copy. The working tree is never written to.

Usage::

    python -m tests.mutation.mutants            # baseline, then every mutant
    python -m tests.mutation.mutants --list     # names and descriptions
    python -m tests.mutation.mutants --check    # every snippet still matches exactly once
    python -m tests.mutation.mutants --only model_b_christoffel_transpose law_L_sign
    python -m tests.mutation.mutants --json report.json --timeout 300
    python -m tests.mutation.mutants --exclude test_independent_   # score without them

A mutant is *killed* when the subset fails (or times out) and *survives* when it
passes. A survivor needs a new test, or an argument that it is equivalent; see
``docs/developer/mutation.md``. When library code changes so that a snippet no longer
matches, ``--check`` names the stale mutant. Update the entry; do not delete it.

Importing this module has no side effects.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path

__all__ = ["MUTANTS", "Mutant", "Outcome", "check", "main", "run"]

REPO = Path(__file__).resolve().parents[2]

# Test subsets, fastest and most specific first (``-x`` stops at the first failure).
MODEL_A = ("tests/test_independent_model_a.py", "tests/test_model_a.py")
MODEL_B = ("tests/test_independent_model_b.py", "tests/test_floating.py")
LAW = ("tests/test_independent_model_b.py", "tests/test_follow.py")
MODEL_C = ("tests/test_independent_model_c.py", "tests/test_sensing.py")
BEAM = ("tests/test_modes.py", "tests/test_galerkin.py", "tests/test_independent_model_a.py",
        "tests/test_independent_model_c.py", "tests/test_independent_model_b.py")
OCP = ("tests/test_independent_ocp.py", "tests/test_ocp.py")


@dataclass(frozen=True)
class Mutant:
    """One mutation: ``original`` (exactly once in ``file``) becomes ``replacement``."""

    name: str
    file: str
    original: str
    replacement: str
    description: str
    tests: tuple[str, ...]


@dataclass(frozen=True)
class Outcome:
    """Result of one mutant: ``killed``, ``survived`` or ``error`` (with the reason)."""

    name: str
    status: str
    seconds: float
    detail: str


ST = "mbopt/models/shape_tracking.py"
FL = "mbopt/models/floating.py"
SE = "mbopt/models/sensing.py"
PA = "mbopt/control/passivity.py"
PP = "mbopt/control/follow_plant.py"
PG = "mbopt/control/follow_geometry.py"
FP = "mbopt/control/fused_plant.py"
QS = "mbopt/control/quasi_static.py"
GA = "mbopt/beam/galerkin.py"
MO = "mbopt/beam/modes.py"
TR = "mbopt/beam/transfer.py"
CO = "mbopt/ocp/collocation.py"
SH = "mbopt/ocp/shooting.py"

MUTANTS: tuple[Mutant, ...] = (
    # ------------------------------------------------------------------ passivity law
    Mutant("law_Cx_Lambda_gamma_sign", PA,
           "+ Cx @ (dxd + self.Lambda @ g)", "+ Cx @ (dxd - self.Lambda @ g)",
           "eq 5.72: sign of Lambda gamma in the Cx term", LAW),
    Mutant("law_L_sign", PA,
           "+ self.L @ (dg + self.Lambda @ g))", "- self.L @ (dg + self.Lambda @ g))",
           "eq 5.72: sign of the L (gamma' + Lambda gamma) term (unstable loop)", LAW),
    Mutant("law_Mx_Lambda_dgamma_drop", PA,
           "return (Mx @ (ddxd + self.Lambda @ dg)", "return (Mx @ (ddxd)",
           "eq 5.72: Lambda gamma' dropped from the Mx term", LAW),
    Mutant("law_plant_coriolis_sign", PP,
           "ddxi = np.linalg.solve(Mx, F - Cx @ dxi)",
           "ddxi = np.linalg.solve(Mx, F + Cx @ dxi)",
           "eq 5.68: sign of the Coriolis force in the rigid plant", LAW),
    Mutant("law_angle_wrap_drop", PP,
           "g[2] = (g[2] + np.pi) % (2 * np.pi) - np.pi", "g[2] = g[2]",
           "orientation error not taken modulo 2 pi", LAW),
    Mutant("law_desired_deflection_sign", PG,
           "wd = (self.curve.point(s_bar) - P) @ e2\n        f = np.zeros(3 * m.n)",
           "wd = (P - self.curve.point(s_bar)) @ e2\n        f = np.zeros(3 * m.n)",
           "eq 5.63: desired deflection measured the wrong way (body bends away)", LAW),
    Mutant("law_quasi_static_alpha3_drop", PG,
           'return np.asarray(aux["A"] @ (self.alpha3 * f))',
           'return np.asarray(aux["A"] @ f)',
           "eq 5.76: alpha3 dropped from the right-hand side", LAW),
    Mutant("law_target_rate_sign", PG,
           "np.r_[vel, v * (th[2] - th[0]) / (2 * h)]",
           "np.r_[vel, v * (th[0] - th[2]) / (2 * h)]",
           "eq 5.73: sign of the target's angular rate", LAW),
    Mutant("law_track_Cx_sign", PA,
           "return Fk[k] + Mx @ (lam @ dg) + Cx @ (lam @ g) + L @ (dg + lam @ g)",
           "return Fk[k] + Mx @ (lam @ dg) - Cx @ (lam @ g) + L @ (dg + lam @ g)",
           "tracked execution: sign of Cx Lambda gamma in the feedback around the plan",
           LAW),
    # ------------------------------------------------------------------ fused plant (CVODES path)
    Mutant("fused_law_Cx_Lambda_gamma_sign", FP,
           "+ ca.mtimes(Cx, wT * dxd + wF * (lam @ gr))",
           "+ ca.mtimes(Cx, wT * dxd - wF * (lam @ gr))",
           "fused plant, eq 5.72: sign of Lambda gamma in the Cx term", LAW),
    Mutant("fused_law_L_sign", FP,
           "+ wF * (L @ (dgr + lam @ gr)))", "- wF * (L @ (dgr + lam @ gr)))",
           "fused plant, eq 5.72: sign of the L term (unstable loop)", LAW),
    Mutant("fused_law_Mx_Lambda_dgamma_drop", FP,
           "ca.mtimes(Mx, wT * ddxd + wF * (lam @ dgr))", "ca.mtimes(Mx, wT * ddxd)",
           "fused plant, eq 5.72: Lambda gamma' dropped from the Mx term", LAW),
    Mutant("fused_plant_coriolis_sign", FP,
           'ddxi = ca.solve(Mx, F - ca.mtimes(Cx, dxi), "symbolicqr")',
           'ddxi = ca.solve(Mx, F + ca.mtimes(Cx, dxi), "symbolicqr")',
           "fused plant, eq 5.68: sign of the Coriolis force", LAW),
    Mutant("fused_angle_wrap_drop", FP,
           "g = ca.vertcat(g[:2], mod_2pi(g[2] + np.pi) - np.pi)",
           "g = ca.vertcat(g[:2], g[2])",
           "fused plant: orientation error not taken modulo 2 pi", LAW),
    Mutant("fused_desired_deflection_sign", QS,
           "wd.append(ca.dot(curve.function(s)[0] - P, e2))",
           "wd.append(ca.dot(P - curve.function(s)[0], e2))",
           "fused plant, eq 5.63: desired deflection measured the wrong way", LAW),
    Mutant("fused_quasi_static_alpha3_drop", QS,
           'q = ca.mtimes(ca.DM(aux["A"]), self.alpha3 * f)',
           'q = ca.mtimes(ca.DM(aux["A"]), f)',
           "fused plant, eq 5.76: alpha3 dropped from the right-hand side", LAW),
    Mutant("fused_target_rate_sign", QS,
           "ca.vertcat(vel, v * (th2 - t0) / (2 * h))",
           "ca.vertcat(vel, v * (t0 - th2) / (2 * h))",
           "fused plant, eq 5.73: sign of the target's angular rate", LAW),
    Mutant("fused_reference_rate", FP,
           "dxr = (3 * c3 * x + 2 * c2) * x + Xa[3:]",
           "dxr = (3 * c3 * x + c2) * x + Xa[3:]",
           "fused plant: wrong derivative of the cubic Hermite reference of a plan", LAW),
    # ------------------------------------------------------------------ model B
    Mutant("model_b_christoffel_transpose", FL, "C[kk, j] = acc", "C[j, kk] = acc",
           "eq 5.36: Christoffel matrix transposed", MODEL_B),
    Mutant("model_b_christoffel_symbol_sign", FL,
           "- dM[j][i, kk]) * v[i]", "+ dM[j][i, kk]) * v[i]",
           "eq 5.36: sign of -dM_ij/dz_k in the Christoffel symbol", MODEL_B),
    Mutant("model_b_rotary_coupling_sign", FL,
           "chi1 = -p * e1 + e2  # coefficient of X2",
           "chi1 = p * e1 + e2  # coefficient of X2",
           "eq 5.7: sign of the cross-section rotation in the placement", MODEL_B),
    Mutant("model_b_shear_strain_sign", FL,
           "shear = ca.dot(ca.DM(dW[:, k]), qw) - ca.dot(ca.DM(P[:, k]), qp)",
           "shear = ca.dot(ca.DM(dW[:, k]), qw) + ca.dot(ca.DM(P[:, k]), qp)",
           "eq 5.32: shear strain w' + psi instead of w' - psi", MODEL_B),
    Mutant("model_b_body_frame_sign", FL,
           'dvec = d1 * e1 + d2 * e2 if self.frame == "body"',
           'dvec = d1 * e1 - d2 * e2 if self.frame == "body"',
           "body-frame components of d: sign of d2 e2", MODEL_B),
    Mutant("model_b_axial_slope_sign", FL,
           "dU = -ii * np.pi * np.sin(ii * np.pi * xq[None, :])",
           "dU = ii * np.pi * np.sin(ii * np.pi * xq[None, :])",
           "axial strain u' with the wrong sign (enters squared)", MODEL_B),
    Mutant("model_b_rigid_block_coupling_sign", FL,
           "m = ca.mtimes(RJ, a_bar)", "m = -ca.mtimes(RJ, a_bar)",
           "compact rigid blocks: sign of the translation-rotation coupling", MODEL_B),
    Mutant("model_b_rigid_block_rotary_drop", FL,
           'm_th = a2 + self.alpha2 * (ca.bilin(G["P"], qp, qp) + float(w.sum()))',
           'm_th = a2 + self.alpha2 * float(w.sum())',
           "compact rigid blocks: alpha2 psi^2 dropped from the rotational inertia",
           MODEL_B),
    # ------------------------------------------------------------------ model A
    Mutant("model_a_alpha4_K3_sign", ST,
           "+ a4 * (ca.DM(m.K3) @ b)", "- a4 * (ca.DM(m.K3) @ b)",
           "eq 4.8: sign of the leg couple alpha4 K3", MODEL_A),
    Mutant("model_a_Kc_sign", ST,
           "+ ca.DM(m.Kc) @ b)", "- ca.DM(m.Kc) @ b)",
           "eq 4.8: sign of Kc b in the deflection equation", MODEL_A),
    Mutant("model_a_shear_stiffness_drop", ST,
           "- a1a2 * b - (ap / ws) * bd) / inertia_psi",
           "- (ap / ws) * bd) / inertia_psi",
           "eq 4.8: alpha1 alpha2 M2 b dropped from the rotation equation", MODEL_A),
    Mutant("model_a_damping_w_sign", ST,
           "- a3 * a - (aw / ws) * ad)", "- a3 * a + (aw / ws) * ad)",
           "eq 4.8: sign of the deflection damping", MODEL_A),
    Mutant("model_a_psi_inertia_drop", ST,
           'inertia_psi = self.alpha1 if self.variant == "consistent" else 1.0',
           "inertia_psi = 1.0",
           "eq 4.8: alpha1 dropped from the rotary inertia of the consistent variant",
           MODEL_A),
    Mutant("model_a_psi_load_sign", ST,
           "(-a4 * Fp - ca.DM(m.K2) @ b", "(a4 * Fp - ca.DM(m.K2) @ b",
           "eq 4.8: sign of the curvature load alpha4 F_psi", MODEL_A),
    # ------------------------------------------------------------------ model C
    Mutant("model_c_psi_damping_drop", SE,
           "- (ap / ws) * bd) / self.alpha1", ") / self.alpha1",
           "eq 6.17b: rotation damping dropped", MODEL_C),
    Mutant("model_c_alpha3_coupling_sign", SE,
           "+ a3 * kew * c)", "- a3 * kew * c)",
           "eq 6.17a: sign of the leg force from the interface", MODEL_C),
    Mutant("model_c_alpha4_coupling_sign", SE,
           "+ a4 * kpe * c)", "- a4 * kpe * c)",
           "eq 6.17b: sign of the leg couple from the interface slope", MODEL_C),
    Mutant("model_c_Kc_sign", SE,
           "+ a1a2 * (ca.DM(m.Kc.T) @ a)", "- a1a2 * (ca.DM(m.Kc.T) @ a)",
           "eq 6.17b: sign of alpha1 alpha2 Kc^T a", MODEL_C),
    Mutant("model_c_substrate_drive_sign", SE,
           "ca.dot(kew, b1 * a + bm * ad)", "ca.dot(kew, b1 * a - bm * ad)",
           "eq 6.17c: sign of the viscous drive beta_mu a'", MODEL_C),
    Mutant("model_c_depth_inverse", SE,
           "float(wq @ (eb**2 / dq))", "float(wq @ (eb**2 * dq))",
           "eq 6.16b: K3 = int eta_bar^2 d instead of / d", MODEL_C),
    Mutant("model_c_interface_slope_sign", SE,
           "deb = 2.0 * xq - 1.0", "deb = 1.0 - 2.0 * xq",
           "eq 6.16c: sign of eta_bar' in K_psi_eta", MODEL_C),
    # ------------------------------------------------------------------ Galerkin matrices
    Mutant("galerkin_Kc_sign", GA,
           '"Kc": inner(dW, P)', '"Kc": -inner(dW, P)',
           "eq 4.7: Kc = -int w' psi^T (both equations)", (*MODEL_A, *MODEL_C)),
    Mutant("galerkin_K3_transpose", GA,
           '"K3": inner(P, dP)', '"K3": inner(dP, P)',
           "eq 4.7: K3 transposed", (*MODEL_A, "tests/test_galerkin.py")),
    Mutant("galerkin_K2_wrong_field", GA,
           '"K2": inner(dP, dP)', '"K2": inner(P, P)',
           "eq 4.7: K2 from psi instead of psi'", (*MODEL_A, "tests/test_galerkin.py")),
    Mutant("galerkin_rotation_basis_index", GA,
           "if not (basis.is_rigid[i] and basis.symmetric[i])]",
           "if not basis.is_rigid[i]]",
           "rigid rotation dropped from the rotation basis", (*MODEL_A, *MODEL_C)),
    # ------------------------------------------------------------------ modes
    Mutant("modes_spring_sign", TR,
           "A[..., 3, 0] = -s * (om2 - alpha3)", "A[..., 3, 0] = -s * (om2 + alpha3)",
           "eq 5.51b: springs lower instead of raise the spectrum", BEAM),
    Mutant("modes_rotary_inertia_drop", TR,
           "A[..., 2, 1] = -alpha1 * om2", "A[..., 2, 1] = -om2",
           "eq 3.11: alpha1 dropped from the rotary inertia", BEAM),
    Mutant("modes_slope_sign", MO,
           "out[..., 1] = y[..., 1] + y[..., 3] / (self.alpha1 * self.alpha2)",
           "out[..., 1] = y[..., 1] - y[..., 3] / (self.alpha1 * self.alpha2)",
           "W' = Psi - Q / (alpha1 alpha2): wrong slope of every mode", BEAM),
    Mutant("modes_sign_convention_drop", MO,
           "scale[i] = sgn / s", "scale[i] = 1.0 / s",
           "mode signs left to the null-vector solver", BEAM),
    Mutant("modes_expm_truncation", TR,
           "for k in range(16, 0, -1):", "for k in range(4, 0, -1):",
           "transfer matrix: Taylor degree 4 instead of 16", BEAM),
    # ------------------------------------------------------------------ transcriptions
    Mutant("collocation_end_weights", CO, "D[j] = p(1.0)", "D[j] = p(0.0)",
           "continuity uses the polynomial's start instead of its end", OCP),
    Mutant("collocation_quadrature_weights", CO,
           "B[j] = np.polyint(p)(1.0)", "B[j] = np.polyint(p)(0.5)",
           "quadrature over half the interval", OCP),
    Mutant("collocation_time_points", CO,
           "tj = t0 + tau[j - 1] * h", "tj = t0 + tau[j - 1]",
           "collocation times not scaled by the interval length", OCP),
    Mutant("collocation_derivative_matrix", CO,
           "C[j, r] = dp(pts[r])", "C[j, r] = dp(pts[j])",
           "derivative matrix evaluated at the wrong points", OCP),
    Mutant("rk4_third_stage", SH,
           "k3, l3 = rhs(x + 0.5 * dt * k2, t + 0.5 * dt)",
           "k3, l3 = rhs(x + 0.5 * dt * k1, t + 0.5 * dt)",
           "RK4 third stage from k1 (loses order)", OCP),
    Mutant("rk4_stage_time", SH, "t = t0 + j * dt", "t = t0",
           "every substep evaluated at the interval start", OCP),
    Mutant("rk4_quadrature_stage", SH,
           "q = q + dt / 6 * (l1 + 2 * l2 + 2 * l3 + l4)",
           "q = q + dt / 6 * (l1 + 2 * l2 + 2 * l2 + l4)",
           "running-cost quadrature uses stage 2 twice", OCP),
    # ------------------------------------------------------------------ reconstruction
    Mutant("reconstruct_load_sign", "mbopt/reconstruct/static.py",
           "return np.column_stack([model.loads(pr, [0.0])[0] for pr in basis.profiles()])",
           "return -np.column_stack([model.loads(pr, [0.0])[0] for pr in basis.profiles()])",
           "the basis functions' loads on the modes with the wrong sign",
           ("tests/test_reconstruct.py",)),
    Mutant("reconstruct_foh_swap", "mbopt/reconstruct/moving.py",
           "X[:, k * m:(k + 1) * m] += G0u", "X[:, k * m:(k + 1) * m] += G1u",
           "first-order hold: the interval's start and end weights swapped",
           ("tests/test_reconstruct.py",)),
    Mutant("reconstruct_band_quantile", "mbopt/reconstruct/problem.py",
           "scipy.stats.norm.ppf(0.5 + 0.5 * level)", "scipy.stats.norm.ppf(level)",
           "credible band: one-sided instead of two-sided quantile",
           ("tests/test_reconstruct.py",)),
    # ------------------------------------------------------------------ MPC of model A
    Mutant("mpc_cost_rotation_shape", "mbopt/mpc/cost.py",
           "Rp[:, nw:nq] = st[ip, :, 2].T", "Rp[:, nw:nq] = st[ip, :, 3].T",
           "field cost: psi_x in place of psi in the rotation error norm",
           ("tests/test_mpc_model_a.py",)),
    Mutant("mpc_point_force_shape", "mbopt/mpc/actuators.py",
           "Fw[:, j] = st[:, 0, 0]", "Fw[:, j] = st[:, 0, 1]",
           "point force: projected on W_i' instead of W_i(x_j)",
           ("tests/test_mpc_model_a.py",)),
    Mutant("condensed_gamma_power", "mbopt/mpc/condensed.py",
           "* nu] = AkB[k - j]", "* nu] = AkB[j]",
           "condensed prediction: A^j B in place of A^(k-j) B",
           ("tests/test_mpc_condensed.py",)),
    Mutant("condensed_terminal_weight", "mbopt/mpc/condensed.py",
           "Wk = P if k == N - 1 else Q", "Wk = Q",
           "condensed cost: the terminal weight replaced by the stage weight",
           ("tests/test_mpc_condensed.py",)),
    Mutant("condensed_output_offset_sign", "mbopt/mpc/condensed.py",
           "self._uba[r:r + nE] = self._uba0[r:r + nE] - off",
           "self._uba[r:r + nE] = self._uba0[r:r + nE] + off",
           "condensed output rows: the free response enters the upper bound with the "
           "wrong sign", ("tests/test_mpc_condensed.py",)),
    Mutant("condensed_kkt_multiplier_sign", "mbopt/mpc/condensed.py",
           "r = grad + lx + ", "r = grad - lx + ",
           "KKT check: CasADi's bound multipliers with the wrong sign",
           ("tests/test_mpc_condensed.py",)),
    Mutant("box_qp_lower_rule_sign", "mbopt/mpc/box_qp.py",
           "L2 = (mu + c * (lo - x) > 0)", "L2 = (mu - c * (lo - x) > 0)",
           "primal-dual active set: the lower-bound violation enters with the wrong sign",
           ("tests/test_mpc_condensed.py",)),
    # ------------------------------------------------------------------ experiment design
    Mutant("fisher_noise_power", "mbopt/identification/fisher.py",
           "F += J.T @ J / sig[c] ** 2", "F += J.T @ J / sig[c]",
           "Fisher information divided by sigma instead of sigma^2",
           ("tests/test_fisher.py",)),
    # ------------------------------------------------------------------ online estimation
    Mutant("online_input_sign", "mbopt/estimation/online.py",
           "xk = Phi @ xk + Gam @ U[:, k]", "xk = Phi @ xk - Gam @ U[:, k]",
           "window model: the load enters with the wrong sign",
           ("tests/test_online_estimation.py",)),
    # ------------------------------------------------------------------ exact LTI intervals
    Mutant("van_loan_doubling_drop", "mbopt/numerics/lti.py",
           "        W = W + E.T @ W @ E\n        E = E @ E\n    W = 0.5 * (W + W.T) * qs",
           "        W = W + E.T @ W\n        E = E @ E\n    W = 0.5 * (W + W.T) * qs",
           "Van Loan Gramian: the doubling step misses its right factor e^{Fh}",
           ("tests/test_lti.py",)),
    # ------------------------------------------------------------------ co-design certificate
    Mutant("certificate_lyapunov_rhs_sign", "mbopt/jobs/codesign/nlp.py",
           "rhs = np.array([-1.0 if i == j else 0.0 for i, j in idx])",
           "rhs = np.array([1.0 if i == j else 0.0 for i, j in idx])",
           "certificate: P solves A'P + PA = +I (negative definite for a stable A)",
           ("tests/test_codesign.py",)),
    Mutant("certificate_ldl_elimination_sign", "mbopt/jobs/codesign/nlp.py",
           "M[i][j] = M[i][j] - f * M[kk][j]", "M[i][j] = M[i][j] + f * M[kk][j]",
           "certificate: the LDL pivots eliminate with the wrong sign (not Sylvester's test)",
           ("tests/test_codesign.py", "tests/test_codesign_extensions.py")),
    # ------------------------------------------------------------------ design margin
    Mutant("paired_margin_product_sign", "mbopt/design/margin.py",
           "g += [0.5 * (sa + sb).real, -(sa * sb).real / q]",
           "g += [0.5 * (sa + sb).real, (sa * sb).real / q]",
           "paired margin: the pair's product constraint with the wrong sign",
           ("tests/test_design_margin.py",)),
    Mutant("paired_margin_sum_shift", "mbopt/design/margin.py",
           "sa, sb = lam[a] + m, lam[b] + m\n            g +=",
           "sa, sb = lam[a] - m, lam[b] - m\n            g +=",
           "paired margin: eigenvalues shifted by -m instead of +m",
           ("tests/test_design_margin.py",)),
    Mutant("paired_margin_no_tracking", "mbopt/design/margin.py",
           "        order = match(lam, reference)\n        return lam[order], dlam[order]",
           "        order = np.arange(lam.size)\n        return lam[order], dlam[order]",
           "paired margin: entries not matched between evaluations (numpy's order)",
           ("tests/test_design_margin.py",)),
)

_IGNORE = shutil.ignore_patterns(".git", ".venv", "venv", ".tox", "__pycache__", "*.pyc",
                                 "*.egg-info", ".pytest_cache", ".mypy_cache",
                                 ".ruff_cache", "site", "build", "dist")

_GUARD = '''"""pytest plugin: stop unless mbopt is imported from the mutation copy."""
import os
from pathlib import Path

import pytest


def pytest_configure(config):
    import mbopt

    root = Path(os.environ["MBOPT_MUTATION_ROOT"]).resolve()
    where = Path(mbopt.__file__).resolve()
    if root not in where.parents:
        raise pytest.UsageError(f"mbopt imported from {where}, not from the copy {root}")
'''


def check(source: Path = REPO) -> list[str]:
    """Problems with the list: unknown files, or snippets that do not match exactly once.

    Parameters
    ----------
    source : Path
        Repository root to check against.

    Returns
    -------
    list of str
        One message per problem (empty when the list is usable).
    """
    problems = []
    names = [m.name for m in MUTANTS]
    if len(set(names)) != len(names):
        problems.append("duplicate mutant names")
    for m in MUTANTS:
        path = source / m.file
        if not path.is_file():
            problems.append(f"{m.name}: no file {m.file}")
            continue
        k = path.read_text().count(m.original)
        if k != 1:
            problems.append(f"{m.name}: snippet found {k} times in {m.file}")
        if m.original == m.replacement:
            problems.append(f"{m.name}: replacement equals the original")
        for t in m.tests:
            if not (source / t).is_file():
                problems.append(f"{m.name}: no test file {t}")
    return problems


def _copy(source: Path, dest: Path) -> Path:
    source, dest = source.resolve(), dest.resolve()
    if dest == source or source in dest.parents:
        raise RuntimeError(f"refusing to copy {source} into itself ({dest})")
    shutil.copytree(source, dest, ignore=_IGNORE)
    return dest


def _pytest(copy: Path, guard: Path, tests: tuple[str, ...], timeout: float, *,
            stop: bool = True, deselect: tuple[str, ...] = (), per_test: float = 120.0
            ) -> tuple[int | None, str, float]:
    """Run the tests in the copy. Returns (return code or None on timeout, output, s)."""
    env = dict(os.environ)
    env.update(PYTHONPATH=os.pathsep.join([str(copy), str(guard)]),
               MBOPT_MUTATION_ROOT=str(copy), PYTHONDONTWRITEBYTECODE="1",
               MPLBACKEND="Agg")
    cmd = [sys.executable, "-m", "pytest", *(["-x"] if stop else []), "-q", "-p",
           "no:cacheprovider", "-p", "mbopt_mutation_guard", f"--timeout={per_test:g}",
           *tests]
    for node in deselect:
        cmd += ["--deselect", node]
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, cwd=copy, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, start_new_session=True)
    try:
        out, _ = proc.communicate(timeout=timeout)
        rc: int | None = proc.returncode
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)  # the run's own process group only
        out, _ = proc.communicate()
        rc = None
    return rc, out, time.perf_counter() - t0


def _failures(out: str) -> list[str]:
    """Node ids of the ``FAILED`` / ``ERROR`` lines of pytest's short summary."""
    return [line.split(" ", 1)[1].split(" - ")[0] for line in out.splitlines()
            if line.startswith(("FAILED ", "ERROR "))]


def _first_failure(out: str) -> str:
    for node in _failures(out):
        return node
    lines = [s for s in out.splitlines() if s.strip()]
    return lines[-1] if lines else ""


def _verify_import(copy: Path, guard: Path) -> None:
    """The copy's mbopt is the one Python imports (outside pytest as well)."""
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(copy), str(guard)]),
               PYTHONDONTWRITEBYTECODE="1")
    where = subprocess.run([sys.executable, "-c", "import mbopt; print(mbopt.__file__)"],
                           cwd=copy, env=env, capture_output=True, text=True, check=True)
    path = Path(where.stdout.strip()).resolve()
    if copy.resolve() not in path.parents:
        raise RuntimeError(f"mbopt is imported from {path}, not from the copy {copy}")


def run(mutants: tuple[Mutant, ...] = MUTANTS, *, source: Path = REPO,
        timeout: float = 300.0, per_test: float = 120.0, keep: bool = False, log=print
        ) -> tuple[list[Outcome], tuple[str, ...]]:
    """Apply each mutant in a copy of ``source`` and run its tests.

    Parameters
    ----------
    mutants : tuple of Mutant
        Which mutants.
    source : Path
        Repository to copy (never written to).
    timeout : float
        Seconds per mutant; a run that takes longer counts as killed.
    per_test : float
        pytest-timeout's limit for each test (``--timeout``), so a mutant that makes a
        loop spin fails its test instead of using up the mutant's time.
    keep : bool
        Keep the temporary copy (its path is logged).
    log : callable
        Progress output.

    Returns
    -------
    outcomes : list of Outcome
        One per mutant, in order.
    deselected : tuple of str
        Tests that failed before any mutation and were left out.
    """
    problems = check(source)
    bad = {p.split(":")[0] for p in problems}
    tmp = Path(tempfile.mkdtemp(prefix="mbopt-mutation-"))
    try:
        copy = _copy(source, tmp / "repo")
        guard = tmp / "plugin"
        guard.mkdir()
        (guard / "mbopt_mutation_guard.py").write_text(_GUARD)
        _verify_import(copy, guard)
        log(f"copy: {copy}")
        union = tuple(dict.fromkeys(t for m in mutants for t in m.tests
                                    if (copy / t).is_file()))
        # Baseline. Tests that already fail on the unmutated copy (other work in
        # progress) are deselected for every mutant and reported; anything else that
        # keeps the baseline from passing stops the run.
        rc, out, sec = _pytest(copy, guard, union, timeout * 4, stop=False,
                               per_test=per_test)
        deselect = tuple(n for n in _failures(out) if "::" in n) if rc == 1 else ()
        if deselect:
            log(f"failing before any mutation, deselected: {', '.join(deselect)}")
            rc, out, sec = _pytest(copy, guard, union, timeout * 4, deselect=deselect,
                                   per_test=per_test)
        if rc != 0:
            raise RuntimeError(f"baseline fails (return code {rc}); fix it first:\n"
                               + "\n".join(out.splitlines()[-30:]))
        log(f"baseline: {len(union)} test files pass ({sec:.1f} s)")
        outcomes = []
        for m in mutants:
            if m.name in bad:
                outcomes.append(Outcome(m.name, "error", 0.0,
                                        next(p for p in problems if p.startswith(m.name))))
                log(f"  error     {m.name}: {outcomes[-1].detail}")
                continue
            path = copy / m.file
            text = path.read_text()
            path.write_text(text.replace(m.original, m.replacement, 1))
            try:
                if m.replacement not in path.read_text():
                    raise RuntimeError(f"{m.name}: the mutation was not written")
                rc, out, sec = _pytest(copy, guard, m.tests, timeout, deselect=deselect,
                                       per_test=per_test)
            finally:
                path.write_text(text)
            if rc is None:
                o = Outcome(m.name, "killed", sec, f"timeout after {timeout:g} s")
            elif rc == 1 or rc == 2:  # test failures, or collection/import errors
                o = Outcome(m.name, "killed", sec, _first_failure(out))
            elif rc == 0:
                o = Outcome(m.name, "survived", sec, "")
            else:  # usage error (e.g. the guard), internal error, nothing collected
                o = Outcome(m.name, "error", sec, f"pytest exit {rc}: {_first_failure(out)}")
            outcomes.append(o)
            log(f"  {o.status:9s} {m.name} ({sec:.1f} s) {o.detail}")
        return outcomes, deselect
    finally:
        if keep:
            log(f"kept {tmp}")
        else:
            shutil.rmtree(tmp, ignore_errors=True)


def main(argv: list[str] | None = None) -> int:
    """Command line (see the module docstring)."""
    ap = argparse.ArgumentParser(prog="python -m tests.mutation.mutants",
                                 description=__doc__.splitlines()[0])
    ap.add_argument("--list", action="store_true", help="list the mutants and exit")
    ap.add_argument("--check", action="store_true",
                    help="check that every snippet matches exactly once, and exit")
    ap.add_argument("--only", nargs="+", metavar="NAME", help="run only these mutants")
    ap.add_argument("--timeout", type=float, default=300.0, help="seconds per mutant")
    ap.add_argument("--test-timeout", type=float, default=120.0,
                    help="seconds per test (pytest-timeout), default 120")
    ap.add_argument("--keep", action="store_true", help="keep the temporary copy")
    ap.add_argument("--json", metavar="FILE", help="write the outcomes as JSON")
    ap.add_argument("--exclude", nargs="+", default=[], metavar="TEXT",
                    help="leave out test files whose path contains TEXT (for example "
                         "test_independent_, to score the suite without those files)")
    args = ap.parse_args(argv)
    if args.list:
        for m in MUTANTS:
            print(f"{m.name:36s} {m.file:32s} {m.description}")
        return 0
    problems = check()
    if args.check:
        print("\n".join(problems) or f"all {len(MUTANTS)} mutants match")
        return 1 if problems else 0
    chosen = MUTANTS
    if args.only:
        unknown = set(args.only) - {m.name for m in MUTANTS}
        if unknown:
            ap.error(f"unknown mutant(s): {', '.join(sorted(unknown))}")
        chosen = tuple(m for m in MUTANTS if m.name in args.only)
    if args.exclude:
        chosen = tuple(replace(m, tests=tuple(t for t in m.tests
                                              if not any(x in t for x in args.exclude)))
                       for m in chosen)
        empty = [m.name for m in chosen if not m.tests]
        if empty:
            ap.error(f"--exclude leaves no tests for: {', '.join(empty)}")
    outcomes, deselected = run(chosen, timeout=args.timeout, per_test=args.test_timeout,
                               keep=args.keep)
    killed = sum(o.status == "killed" for o in outcomes)
    survived = [o.name for o in outcomes if o.status == "survived"]
    errors = [o.name for o in outcomes if o.status == "error"]
    scored = killed + len(survived)
    rate = killed / scored if scored else float("nan")
    print(f"killed {killed} / {scored} ({100 * rate:.0f} %); survived: "
          f"{', '.join(survived) or 'none'}; errors: {', '.join(errors) or 'none'}")
    if args.json:
        Path(args.json).write_text(json.dumps(
            {"killed": killed, "scored": scored, "rate": rate,
             "deselected": list(deselected), "outcomes": [asdict(o) for o in outcomes]},
            indent=2) + "\n")
    return 0 if not survived and not errors else 1


if __name__ == "__main__":
    sys.exit(main())
