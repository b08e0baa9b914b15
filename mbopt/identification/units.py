"""Physical units of a sensing experiment: SI quantities <-> model C's nondimensional ones.

The beam's properties give the groups through :meth:`mbopt.beam.Groups.from_physical`
(``alpha1 = kG/E``, ``alpha2 = A l^2/I``, ``alpha3 = kappa l^2/(kAG)``, ...) and the time
scale ``tau = sqrt(rho l^2 / (kG))`` (eq 6.9).  The scales of eq 6.8, made consistent
with the nondimensional balance equations 6.10 (``p_b`` enters eq 6.10a without a
factor, so a distributed force is divided by ``kAG / l``, and a distributed couple by
``EI / l^2`` in eq 6.10b)::

    t = tau t^        x = l x^        w = l w^        psi = psi^ (rad)
    point or end force   P = kAG P^      [N]
    point or end moment  T = (EI/l) T^   [N m]
    distributed force    p_b = (kAG/l) p_b^   [N/m]
    distributed couple   p_c = (EI/l^2) p_c^  [N m/m]
    substrate depth      d = l d^

The substrate's standard linear solid (eq 6.4: stiffnesses ``kappa_1``, ``kappa_2`` and
viscosity ``mu`` per unit length of beam, in N/m and N s/m) is eq 6.11c::

    beta1 = kappa_1 / (kappa_w l)   beta2 = kappa_2 / (kappa_w l)
    beta_mu = mu / (kappa_w l tau)

with ``kappa_w = alpha3 kAG / l^2`` the legs' linear stiffness per unit length [N/m^2].
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from mbopt._validate import nonnegative, positive
from mbopt.beam.groups import Groups
from mbopt.errors import ConfigError

__all__ = ["LOAD_UNITS", "SUBSTRATE_UNITS", "PhysicalProperties"]

#: SI unit of each load kind's amplitude (and of a measured load series).
LOAD_UNITS = {"boundary_force": "N", "point_force": "N", "point_torque": "N m",
              "distributed_force": "N/m", "distributed_torque": "N m/m"}
#: SI units of the physical substrate parameters.
SUBSTRATE_UNITS = {"kappa1": "N/m", "kappa2": "N/m", "mu": "N s/m",
                   "kappa_w": "N/m^2", "kappa_theta": "N"}
_BETA_OF = {"kappa1": "beta1", "kappa2": "beta2", "mu": "beta_mu"}


@dataclass(frozen=True)
class PhysicalProperties:
    """The beam's and legs' physical properties in SI units.

    Parameters
    ----------
    E, G : float
        Young's and shear modulus [Pa].
    shear_factor : float
        Timoshenko shear correction factor ``k`` [-].
    rho : float
        Density [kg/m^3].
    area, inertia : float
        Cross-section area [m^2] and second moment of area [m^4].
    length : float
        Beam length ``l`` [m].
    leg_stiffness : float or None
        Legs' linear stiffness per unit length ``kappa_w`` [N/m^2] (gives ``alpha3``).
    leg_rotational_stiffness : float or None
        Legs' rotational stiffness per unit length ``kappa_theta`` [N] (gives ``alpha4``).
    damping_w, damping_psi : float or None
        Structural damping constants ``c_w``, ``c_psi`` of eq 4.5b (give ``alpha_w``,
        ``alpha_psi``).
    omega_bar : float or None
        Damping frequency [rad/s] (gives ``omega*``; ``None``: ``omega_1``).
    depth : float or None
        Substrate depth ``d`` [m] (gives ``d / l``).

    Raises
    ------
    ConfigError
        For a value that is not a finite positive number (non-negative for the legs
        and the damping).
    """

    E: float
    G: float
    shear_factor: float
    rho: float
    area: float
    inertia: float
    length: float
    leg_stiffness: float | None = None
    leg_rotational_stiffness: float | None = None
    damping_w: float | None = None
    damping_psi: float | None = None
    omega_bar: float | None = None
    depth: float | None = None

    def __post_init__(self) -> None:
        for name in ("E", "G", "shear_factor", "rho", "area", "inertia", "length"):
            object.__setattr__(self, name, positive(f"physical.{name}", getattr(self, name)))
        for name in ("leg_stiffness", "leg_rotational_stiffness", "damping_w",
                     "damping_psi"):
            v = getattr(self, name)
            if v is not None:
                object.__setattr__(self, name, nonnegative(f"physical.{name}", v))
        for name in ("omega_bar", "depth"):
            v = getattr(self, name)
            if v is not None:
                object.__setattr__(self, name, positive(f"physical.{name}", v))

    # ------------------------------------------------------------------ scales
    @property
    def kAG(self) -> float:
        """Shear stiffness ``k A G`` [N]: the force scale."""
        return self.shear_factor * self.area * self.G

    @property
    def EI(self) -> float:
        """Bending stiffness ``E I`` [N m^2]."""
        return self.E * self.inertia

    @property
    def tau(self) -> float:
        """Time scale ``sqrt(rho l^2 / (kG))`` [s] (eq 6.9)."""
        return math.sqrt(self.rho * self.length**2 / (self.shear_factor * self.G))

    def groups(self) -> Groups:
        """The nondimensional groups (:meth:`mbopt.beam.Groups.from_physical`).

        Absent leg and damping properties give 0 here; :meth:`overrides` lists only
        the groups that the properties determine.

        Returns
        -------
        Groups
            With ``tau`` set.
        """
        return Groups.from_physical(
            E=self.E, G=self.G, k=self.shear_factor, rho=self.rho, A=self.area,
            I=self.inertia, length=self.length, kappa=self.leg_stiffness or 0.0,
            kappa_theta=self.leg_rotational_stiffness or 0.0, c_w=self.damping_w or 0.0,
            c_psi=self.damping_psi or 0.0, omega_bar=self.omega_bar)

    def overrides(self) -> dict[str, float]:
        """The :class:`~mbopt.identification.experiment.Experiment` fields that these
        properties determine.

        Returns
        -------
        dict
            Always ``alpha1, alpha2``; ``alpha3, alpha4, alpha_w, alpha_psi,
            omega_star, depth`` where the corresponding property is given.
        """
        g = self.groups()
        out = {"alpha1": g.alpha1, "alpha2": g.alpha2}
        for prop, name in (("leg_stiffness", "alpha3"), ("leg_rotational_stiffness", "alpha4"),
                           ("damping_w", "alpha_w"), ("damping_psi", "alpha_psi")):
            if getattr(self, prop) is not None:
                out[name] = float(getattr(g, name))
        if self.omega_bar is not None:
            out["omega_star"] = float(g.omega_star)  # type: ignore[arg-type]
        if self.depth is not None:
            out["depth"] = self.depth / self.length
        return out

    def load_scale(self, kind: str) -> float:
        """SI value of one nondimensional unit of a load of this kind.

        Parameters
        ----------
        kind : str
            One of :data:`LOAD_UNITS`.

        Returns
        -------
        float
            ``kAG`` for forces, ``EI/l`` for moments, ``kAG/l`` for distributed
            forces, ``EI/l^2`` for distributed couples.
        """
        scales = {"boundary_force": self.kAG, "point_force": self.kAG,
                  "point_torque": self.EI / self.length,
                  "distributed_force": self.kAG / self.length,
                  "distributed_torque": self.EI / self.length**2}
        if kind not in scales:
            raise ConfigError(f"load kind must be one of {sorted(scales)}, got {kind!r}")
        return scales[kind]

    def to_model(self, *, t: NDArray[np.float64], x: NDArray[np.float64],
                 w: NDArray[np.float64],
                 psi: NDArray[np.float64] | None) -> tuple[NDArray[np.float64], ...]:
        """Measurements in SI units -> nondimensional.

        Parameters
        ----------
        t, x, w : ndarray
            Times [s], sensor positions [m], deflections [m].
        psi : ndarray or None
            Rotations [rad].

        Returns
        -------
        tuple of ndarray
            ``(t / tau, x / l, w / l, psi)`` (new arrays; ``x / l`` rounded to 12
            decimals, so that 0.15 m of a 0.2 m beam is the position 0.75).
        """
        tt = np.asarray(t, dtype=float) / self.tau
        xx = np.round(np.asarray(x, dtype=float) / self.length, 12)  # 0.15 / 0.2 -> 0.75
        ww = np.asarray(w, dtype=float) / self.length
        pp = None if psi is None else np.array(psi, dtype=float)
        return tt, xx, ww, pp  # type: ignore[return-value]

    # ------------------------------------------------------------------ substrate
    def kappa_w(self, alpha3: float) -> float:
        """Legs' linear stiffness per unit length ``alpha3 kAG / l^2`` [N/m^2].

        Parameters
        ----------
        alpha3 : float
            The group.

        Returns
        -------
        float
            ``kappa_w``.
        """
        return float(alpha3) * self.kAG / self.length**2

    def betas(self, *, kappa1: float, kappa2: float, mu: float,
              alpha3: float) -> dict[str, float]:
        """Nondimensional substrate parameters of physical ones (eq 6.11c).

        Parameters
        ----------
        kappa1, kappa2 : float
            Substrate stiffnesses per unit length [N/m].
        mu : float
            Substrate viscosity per unit length [N s/m].
        alpha3 : float
            The legs' group (``kappa_w = alpha3 kAG / l^2``).

        Returns
        -------
        dict
            ``beta1, beta2, beta_mu``.
        """
        kw = self.kappa_w(positive("alpha3", alpha3))
        return {"beta1": positive("kappa1", kappa1) / (kw * self.length),
                "beta2": positive("kappa2", kappa2) / (kw * self.length),
                "beta_mu": positive("mu", mu) / (kw * self.length * self.tau)}

    def substrate(self, names: tuple[str, ...], theta: NDArray[np.float64],
                  covariance: NDArray[np.float64] | None, *, alpha3: float,
                  quantile: float) -> dict[str, Any]:
        """Physical substrate parameters of estimates, with delta-method errors.

        ``kappa1 = beta1 kappa_w l``, ``kappa2 = beta2 kappa_w l``,
        ``mu = beta_mu kappa_w l tau`` with ``kappa_w = alpha3 kAG / l^2``; when
        ``alpha3`` is estimated too, its error enters through the covariance.

        Parameters
        ----------
        names : tuple of str
            The unknowns (``beta1, beta2, beta_mu`` and possibly ``alpha3``, ``alpha4``).
        theta : ndarray
            Their estimates.
        covariance : ndarray or None
            Their covariance (NaN or None: no errors).
        alpha3 : float
            The fixed ``alpha3`` when it is not estimated.
        quantile : float
            The interval's quantile (Student-t), as for the nondimensional intervals.

        Returns
        -------
        dict
            ``estimates``, ``stderr``, ``ci`` (name -> value, N/m and N s/m),
            ``units``, ``tau_s`` and ``kappa_w`` (and ``kappa_theta`` if ``alpha4``
            is estimated).
        """
        th = np.asarray(theta, dtype=float)
        idx = {n: i for i, n in enumerate(names)}
        a3 = float(th[idx["alpha3"]]) if "alpha3" in idx else float(alpha3)
        est: dict[str, float] = {}
        se: dict[str, float | None] = {}
        ci: dict[str, list[float | None]] = {}
        factor = {"kappa1": self.length, "kappa2": self.length,
                  "mu": self.length * self.tau}
        quantities: dict[str, tuple[float, NDArray[np.float64]]] = {}
        for phys, beta in _BETA_OF.items():
            if beta not in idx:
                continue
            c = self.kappa_w(1.0) * factor[phys]
            val = c * a3 * float(th[idx[beta]])
            grad = np.zeros(th.size)
            grad[idx[beta]] = c * a3
            if "alpha3" in idx:
                grad[idx["alpha3"]] = c * float(th[idx[beta]])
            quantities[phys] = (val, grad)
        if "alpha3" in idx:
            g = np.zeros(th.size)
            g[idx["alpha3"]] = self.kAG / self.length**2
            quantities["kappa_w"] = (self.kappa_w(a3), g)
        if "alpha4" in idx:
            g = np.zeros(th.size)
            g[idx["alpha4"]] = self.EI / self.length
            quantities["kappa_theta"] = (float(th[idx["alpha4"]]) * self.EI / self.length, g)
        cov = None if covariance is None else np.asarray(covariance, dtype=float)
        for name, (val, grad) in quantities.items():
            est[name] = val
            s = math.nan
            if cov is not None and cov.shape == (th.size, th.size):
                s = math.sqrt(max(float(grad @ cov @ grad), 0.0))
            ok = math.isfinite(s)
            se[name] = s if ok else None
            ci[name] = [val - quantile * s, val + quantile * s] if ok else [None, None]
        return {"estimates": est, "stderr": se, "ci": ci,
                "units": {k: SUBSTRATE_UNITS[k] for k in est},
                "tau_s": self.tau, "kappa_w": self.kappa_w(a3)}
