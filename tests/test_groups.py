"""Nondimensional groups: physical constructor, conversions, validation."""

import math

import pytest

from mbopt.beam import Groups, ModalBasis
from mbopt.errors import ConfigError

# Nyssodesmus python exoskeleton (thesis section 4.4): rho = 1660 kg/m^3, E = 17 GPa.
PHYS = dict(E=17e9, G=17e8 / 0.8333, k=0.8333, rho=1660.0, A=1e-5, I=1e-5 * 0.01**2 / 1000,
            length=0.1)


def test_from_physical_groups_and_tau():
    """alpha1 = kG/E, alpha2 = A l^2/I, tau^2 = rho l^2/(kG) (eqs 3.12, 4.5)."""
    g = Groups.from_physical(**PHYS, kappa=2e5, kappa_theta=3.0, c_w=1.0, c_psi=2.0,
                             omega_bar=100.0)
    kG = PHYS["k"] * PHYS["G"]
    assert g.alpha1 == pytest.approx(kG / PHYS["E"], rel=1e-12)
    assert g.alpha2 == pytest.approx(PHYS["A"] * PHYS["length"] ** 2 / PHYS["I"], rel=1e-12)
    assert g.alpha3 == pytest.approx(2e5 * 0.01 / (kG * PHYS["A"]), rel=1e-12)
    assert g.alpha4 == pytest.approx(3.0 * 0.1 / (PHYS["E"] * PHYS["I"]), rel=1e-12)
    assert g.tau == pytest.approx(math.sqrt(1660.0 * 0.01 / kG), rel=1e-12)
    assert g.omega_star == pytest.approx(100.0 * g.tau, rel=1e-12)


def test_hz_round_trip():
    """omega -> Hz uses tau: f = omega / (2 pi tau)."""
    g = Groups.from_physical(**PHYS)
    w1 = ModalBasis(alpha1=g.alpha1, alpha2=g.alpha2, n=1).omega[0]
    assert g.to_hz(w1) == pytest.approx(w1 / (2 * math.pi * g.tau), rel=1e-14)
    with pytest.raises(ConfigError, match="tau"):
        Groups(alpha1=0.1, alpha2=1000.0).to_hz(1.0)


def test_chapter5_convention_is_table_5_1():
    """Table 5.1's alpha1 = 10, alpha1 alpha2 = 1e-2 is the chapter-4 beam 0.1 / 1000."""
    g = Groups.from_chapter5(10.0, 1e-3)
    assert g.alpha1 == pytest.approx(0.1) and g.alpha2 == pytest.approx(1000.0)
    a1, a2 = g.to_chapter5()
    assert a1 * a2 == pytest.approx(1e-2)


def test_with_gains_returns_new_object():
    """Transformations return new objects; the original is unchanged."""
    g = Groups(alpha1=0.1, alpha2=1000.0)
    h = g.with_gains(alpha3=5.0)
    assert g.alpha3 == 0.0 and h.alpha3 == 5.0
    with pytest.raises(ConfigError, match="unknown group"):
        g.with_gains(alpha9=1.0)
    with pytest.raises(AttributeError):
        g.alpha1 = 2.0  # type: ignore[misc]


@pytest.mark.parametrize("kw, msg", [
    ({"alpha1": 0.0}, "alpha1 must be > 0"),
    ({"alpha2": float("inf")}, "alpha2 must be finite"),
    ({"alpha4": -1.0}, "alpha4 must be >= 0"),
    ({"omega_star": 0.0}, "omega_star must be > 0"),
    ({"alpha3": True}, "alpha3 must be a real number"),
])
def test_validation(kw, msg):
    """Physical validation states expected and actual values."""
    with pytest.raises(ConfigError, match=msg):
        Groups(**{"alpha1": 0.1, "alpha2": 1000.0, **kw})
    with pytest.raises(ConfigError, match="rho must be > 0"):
        Groups.from_physical(**{**PHYS, "rho": -1.0})
