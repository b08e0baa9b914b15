"""Numbers of docs/reproduction.md for Tables 5.1, 5.2, 6.1 and Figs 4.7, 5.5-5.12, 6.2(b),
6.3, 6.6-6.13, asserted against the thesis's printed digits.

Tolerance rule: a thesis number printed with last-digit unit ``u`` is reproduced when
mbopt's value is within ``u / 2`` of it (it rounds to the printed digits). Where the
thesis's digits are truncated instead, the test says so and checks ``[p, p + u)`` in
magnitude. Numbers that only mbopt reports (the thesis's figures are not in the text)
are asserted to the digits docs/reproduction.md prints, with the same half-unit rule.
"""

import json
import math
from pathlib import Path

import numpy as np
import pytest

from studies import ch5_checks, ch5_tables, ch6_figures, ch6_tables, mode_shapes


def rounds_to(value: float, printed: float, unit: float) -> bool:
    """``value`` is within half a unit of the last printed digit of ``printed``."""
    return abs(value - printed) <= unit / 2 * (1 + 1e-9)


def truncates_to(value: float, printed: float, unit: float) -> bool:
    """``|printed| <= |value| < |printed| + unit`` with the same sign (truncated digits)."""
    return math.copysign(1, value) == math.copysign(1, printed) and \
        abs(printed) <= abs(value) < abs(printed) + unit


# ---------------------------------------------------------------- chapter 5 tables
def test_table_5_1_groups_and_derived_frequencies(tmp_path):
    """Table 5.1 (alpha1 = 10, alpha1 alpha2 = 1e-2, alpha3 = 0.5) is mbopt's beam
    alpha1 = 0.1, alpha2 = 1000; the text's omega_Delta = 0.707, omega_gamma = 0.674,
    omega_lambda = 0.707 (three decimals: half unit 5e-4)."""
    res = ch5_tables.main([str(tmp_path)])
    t = res["table_5_1"]
    assert t["mbopt"]["alpha1"] == pytest.approx(0.1, rel=1e-15)
    assert t["mbopt"]["alpha2"] == pytest.approx(1000.0, rel=1e-12)
    assert t["mbopt"]["alpha1alpha2"] == pytest.approx(100.0, rel=1e-12)
    for key, printed in ch5_tables.TEXT_5_1.items():
        assert rounds_to(t[key], printed, 1e-3), key
    # reported in the docs: 0.67420, 0.707102, 0.707107
    assert rounds_to(t["omega_gamma"], 0.67420, 1e-5)
    assert rounds_to(t["omega_delta"], 0.707102, 1e-6)
    assert rounds_to(t["omega_lambda"], 0.707107, 1e-6)
    assert json.loads((tmp_path / "ch5_tables.json").read_text())["table_5_1"] == t


def test_table_5_2_all_seven_entries():
    """Table 5.2: n = 1, 2, 3, 5, 6, 7 round to the printed digits (half unit of the
    last digit); n = 4 (11.81 for 11.8152) is truncated. The closed form printed as
    eq 5.61 does not give the table."""
    t = ch5_tables.table_5_2()
    units = (1e-3, 1e-3, 1e-3, 1e-2, 1e-2, 1e-2, 1e-2)
    for i, (v, p, u) in enumerate(zip(t["omega"], t["thesis"], units, strict=True)):
        if i == 3:
            assert truncates_to(v, p, u) and not rounds_to(v, p, u)
        else:
            assert rounds_to(v, p, u), (i + 1, v, p)
    # the new entries, as reported: 18.6815, 22.0208
    assert rounds_to(t["omega"][5], 18.6815, 1e-4)
    assert rounds_to(t["omega"][6], 22.0208, 1e-4)
    assert rounds_to(t["rigid"][0], 0.70290, 1e-5)
    assert rounds_to(t["rigid"][1], 0.70711, 1e-5)
    # eq 5.61 as printed: 1.628, 4.155, 7.364, 10.762, ...
    for v, p in zip(t["eq_5_61"][:4], (1.628, 4.155, 7.364, 10.762), strict=True):
        assert rounds_to(v, p, 1e-3)
    assert abs(t["eq_5_61"][0] - 2.184) > 0.5


# ---------------------------------------------------------------- Figs 4.7, 6.3
@pytest.fixture(scope="module")
def modes(tmp_path_factory):
    d = tmp_path_factory.mktemp("modes")
    res = mode_shapes.main([str(d)])
    assert (d / "mode_shapes.json").exists()
    png = d / "fig_4_7_6_3_modes.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size < 150_000
    return res


def test_mode_normalisations_against_printed_projections(modes):
    """Only W1(1/2) = 1 gives the printed F_w (chapter 4: -6.01e-3, truncated from
    -6.0169e-3; chapter 6: -3.16233, rounded); the captions' max |W| = 1 gives -3.81e-3
    and -2. The largest-interior-extremum rule also gives F_psi,2 = 0.55 (rounded)."""
    mid, mx, inner = modes["midpoint"], modes["max"], modes["interior"]
    assert truncates_to(mid["Fw_ch4"][0], -6.01e-3, 1e-5)
    assert rounds_to(mid["Fw_ch6"][0], -3.16233, 1e-5)
    assert truncates_to(inner["Fw_ch4"][0], -6.01e-3, 1e-5)
    assert rounds_to(inner["Fw_ch6"][0], -3.16233, 1e-5)
    assert rounds_to(inner["Fpsi_ch4"][1], 0.55, 1e-2)
    assert rounds_to(inner["Fpsi_ch4"][1], 0.5511, 1e-4)
    # the rules that do not reproduce, with the values docs/reproduction.md reports
    assert rounds_to(mx["Fw_ch4"][0], -3.805e-3, 1e-6)
    assert rounds_to(mx["Fw_ch6"][0], -2.0, 1e-5)
    assert rounds_to(mid["Fpsi_ch4"][1], 0.4101, 1e-4)
    assert rounds_to(modes["separate_max"]["Fpsi_ch4"][1], 0.0627, 1e-4)
    # the torque projection 14.04 is reproduced by no rule (mode 1 is fixed by F_w)
    for rule, val in (("midpoint", -23.337), ("max", -14.760), ("separate_max", -3.452)):
        assert rounds_to(modes[rule]["Fpsi_ch6"][0], val, 1e-3)
        assert not rounds_to(abs(modes[rule]["Fpsi_ch6"][0]), 14.04, 1e-2)
    # mode values the docs quote
    assert rounds_to(mid["W0"][0], -1.5812, 1e-4) and rounds_to(mx["Wmid"][0], 0.6324, 1e-4)
    assert rounds_to(mx["Wmid"][2], 0.8662, 1e-4) and rounds_to(mid["W0"][2], 1.1544, 1e-4)
    x2, w2 = modes["interior"]["extrema"][1]
    assert rounds_to(x2, 0.3118, 1e-4) and rounds_to(w2, 0.7440, 1e-4)
    assert rounds_to(inner["W1"][1], 1.3440, 1e-4)
    assert mx["library_check"] < 1e-10  # the max rule equals ModalBasis(normalization="max")


def test_tables_4_2_4_3_under_the_interior_rule(modes):
    """With mode 2 scaled by 1.344, Table 4.2's row alpha4 = 0 still matches (4.91, 1.85
    rounded; 0.25 truncated from 0.2567) and Table 4.3's (34.2, 23.7, 54.1) still does not."""
    t = modes["tables_4_2_4_3_interior"]
    assert rounds_to(t["eps_w"][0][0], 4.91, 1e-2) and rounds_to(t["eps_w"][0][1], 1.85, 1e-2)
    assert truncates_to(t["eps_w"][0][2], 0.25, 1e-2)
    for v, mine, thesis in zip(t["eps_psi"][0], (56.20, 59.23, 60.81), (34.2, 23.7, 54.1),
                               strict=True):
        assert rounds_to(v, mine, 1e-2) and not rounds_to(v, thesis, 0.1)


# ---------------------------------------------------------------- chapter 6
@pytest.fixture(scope="module")
def ch6():
    # the numbers only: main() also draws seven figures (seconds), checked below via docs/
    res = ch6_figures.compute(run_identify=False)
    return json.loads(json.dumps(ch6_figures.summary(res)))  # as written to the JSON file


def test_table_6_1_is_the_truth_used_everywhere(ch6):
    """Table 6.1 is input data: the studies use exactly its printed digits; the creep
    time of the interface (eq 6.17c, d = 1) is the c-equation's own rate in the model."""
    assert ch6_figures.TABLE_6_1 == ch6_tables.SPECIMENS
    assert ch6_tables.SPECIMENS["PH76"] == (0.80, 0.19, 3.76)
    taus = {k: v["tau_creep_interface"] for k, v in ch6["table_6_1"].items()}
    for k, printed in (("PH45", 4.69), ("PH56", 13.64), ("PH76", 7.86)):
        assert rounds_to(taus[k], printed, 1e-2)
    ex = ch6_figures.experiment()
    m = ex.model()
    A, _ = m.state_space(m.parameters(**ex.parameter_dict(beta1=0.8, beta2=0.19,
                                                          beta_mu=3.76)))
    assert -1.0 / A[m.nq, m.nq] == pytest.approx(taus["PH76"], rel=1e-12)


def test_fig_6_2b_stress_relaxation(ch6):
    """Caption parameters kappa1 = 2, kappa2 = 1.5, mu = 20: sigma from 3.5 to 1.5 N/m
    per unit strain with time constant 10 s; mbopt's integration equals the closed form."""
    f = ch6["fig_6_2b"]
    assert f["sigma0"] == 3.5 and f["sigma_inf"] == 1.5 and f["tau"] == 10.0
    assert rounds_to(f["sigma_at_tau"], 2.2358, 1e-4)
    assert f["max_difference"] < 1e-12


def test_figs_6_6_to_6_11_claims(ch6):
    """Creep under the step load, recovery after release, and the alpha4 trend (which is
    the opposite of the text's), with the values docs/reproduction.md prints."""
    force, torque = ch6["responses"]["boundary_force"], ch6["responses"]["distributed_torque"]
    r = force["10.0"]
    assert rounds_to(r["peak_w"][0], 0.2977, 1e-4) and rounds_to(r["peak_w"][1], 0.0443, 1e-4)
    assert rounds_to(r["peak_psi"][1], 1.488, 1e-3) and r["peak_psi"][0] < 1e-12
    assert rounds_to(r["eta_t1"], -0.0680, 1e-4) and rounds_to(r["eta_t20"], -0.1089, 1e-4)
    assert r["t_peak_eta"] == 20.0 and abs(r["eta_t100"]) < 1e-5
    assert rounds_to(r["load"][0], -3.16233, 1e-5)
    assert rounds_to(r["creep_fraction"], 0.375, 1e-3)
    rt = torque["10.0"]
    assert rounds_to(rt["peak_psi"][1], 0.1405, 1e-4) and rounds_to(rt["peak_w"][1], 0.0030, 1e-4)
    assert rounds_to(rt["eta_t1"], -0.00454, 1e-5) and rounds_to(rt["creep_fraction"], 0.38, 1e-2)
    for kind, d, peaks_w, peaks_eta, unit_eta in (
            ("force", force, (0.3572, 0.2977, 0.2571), (0.1306, 0.1089, 0.0940), 1e-4),
            ("torque", torque, (0.0260, 0.0201, 0.0160), (0.00951, 0.00733, 0.00585), 1e-5)):
        pw = [d[a]["peak_w"][0] for a in ("1.0", "10.0", "20.0")]
        pe = [d[a]["peak_eta"] for a in ("1.0", "10.0", "20.0")]
        assert pw[0] > pw[1] > pw[2] and pe[0] > pe[1] > pe[2], kind  # decreasing in alpha4
        for v, p in zip(pw, peaks_w, strict=True):
            assert rounds_to(v, p, 1e-4), (kind, v, p)
        for v, p in zip(pe, peaks_eta, strict=True):
            assert rounds_to(v, p, unit_eta), (kind, v, p)
    assert rounds_to(torque["10.0"]["load"][2], -23.337, 1e-3)
    # the text's alpha3 claim (stiffer legs, smaller w and eta) holds: alpha3 = 5, 10, 20
    sw = ch6["alpha3_sweep"]
    for a3, w, eta in (("5.0", 0.4069, 0.1487), ("10.0", 0.2977, 0.1089),
                       ("20.0", 0.1978, 0.0709)):
        assert rounds_to(sw[a3]["peak_w"][0], w, 1e-4) and rounds_to(sw[a3]["peak_eta"], eta, 1e-4)


def test_figs_6_12_6_13_noise_and_specimens(ch6):
    """Noise standard deviations of Fig 6.12; specimen peaks and creep of Fig 6.13."""
    n = ch6["noise"]
    assert rounds_to(n["0.06"]["sigma_w"], 0.0179, 1e-4)
    assert rounds_to(n["0.1"]["sigma_w"], 0.0298, 1e-4)
    sp = ch6["specimens"]
    for k, peak in (("PH45", 0.0948), ("PH56", 0.0826), ("PH76", 0.1089)):
        assert rounds_to(sp[k]["peak_eta"], peak, 1e-4), k
    assert rounds_to(sp["PH56"]["eta_t100"], -6.8e-5, 1e-6)
    # the thesis's own estimate (0.79, 0.22, 3.72) is within 0.07 noise sigma of the truth
    fw = ch6["fits"]["boundary_force"]["thesis_fit_minus_truth_in_sigma"]
    assert max(fw) < 0.08


FIGURES = ("fig_4_7_6_3_modes", "fig_5_5_5_9_errors", "fig_5_10_5_12_morphing", "fig_6_2b",
           "fig_6_6_6_7", "fig_6_8_6_11", "fig_6_9_6_10", "fig_6_12", "fig_6_13")


def test_documented_figures_exist_and_are_small():
    """The PNG files docs/reproduction.md shows are real images under 150 kB."""
    root = Path(__file__).resolve().parents[1] / "docs" / "figures"
    for name in FIGURES:
        data = (root / f"{name}.png").read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) < 150_000, name


# ---------------------------------------------------------------- Figs 5.5-5.12
def test_figs_5_8_5_9_alpha3_does_not_move_the_rigid_body():
    """Fig 5.8 window (s <= 1.5, v = 0.03): the rigid errors for alpha3 = 20 and 0.5
    agree to the integrator's tolerance; the transient starts from the offset (0.1, -0.2, 0.1)."""
    a = ch5_checks.run(20.0, 0.03, s_end=1.5, samples=151)
    b = ch5_checks.run(0.5, 0.03, s_end=1.5, samples=151)
    Ea, Eb = np.array(a["errors"]), np.array(b["errors"])
    assert np.abs(Ea - Eb).max() < 1e-7  # the integrator's tolerance (rtol 1e-7)
    assert rounds_to(np.abs(Ea).max(axis=0)[0], 0.2225, 1e-4)
    assert rounds_to(np.abs(Ea[:, 2]).max(), 0.1, 1e-4)
    assert np.abs(Ea[-1]).max() < 1e-6  # decayed by s = 1.5 (t = 50)


def test_figs_5_10_5_12_snapshots_at_s_10():
    """Head at s = 10, body on target: alpha3 = 20 deflects about 11 times more than
    alpha3 = 0.5 (Fig 5.10); n = 1 and n = 3 differ by 5.7e-4 (Fig 5.12; n = 7, whose
    model takes seconds to build, is in the study: 6.9e-4)."""
    s20, s05 = ch5_checks.snapshot(20.0, 10.0, 1), ch5_checks.snapshot(0.5, 10.0, 1)
    s3 = ch5_checks.snapshot(20.0, 10.0, 3)
    assert rounds_to(float(np.abs(s20["w"]).max()), 4.14e-3, 1e-5)
    assert rounds_to(float(np.abs(s05["w"]).max()), 3.66e-4, 1e-6)
    assert rounds_to(float(np.abs(s3["w"]).max()), 4.14e-3, 1e-5)
    assert rounds_to(float(np.abs(s20["w"] - s3["w"]).max()), 5.7e-4, 1e-5)
    assert rounds_to(s20["l2"], 0.04322, 1e-5) and rounds_to(s3["l2"], 0.04321, 1e-5)
    assert rounds_to(s05["l2"], 0.04348, 1e-5)
    assert rounds_to(float(np.abs(s20["w_desired"]).max()), 0.096, 1e-3)


def test_fig_5_11_curves_overlap():
    """Fig 5.11 at s = 2 and 8: the L2 error (eq 5.81) for n = 1 and 3 agrees to 3e-4
    relative, and ||w_3 - w_1|| is below 1 % of it."""
    c = ch5_checks.convergence(np.array([2.0, 8.0]), modes=(1, 3))
    e1, e3 = c["error"][1], c["error"][3]
    assert rounds_to(e1[0], 6.360e-3, 1e-6) and rounds_to(e3[0], 6.359e-3, 1e-6)
    assert rounds_to(e1[1], 3.329e-2, 1e-5) and rounds_to(e3[1], 3.328e-2, 1e-5)
    for a, b, d in zip(e1, e3, c["difference"][3], strict=True):
        assert abs(a - b) / a < 3e-4 and d < 0.01 * a
