"""Nondimensional groups of the beam-on-legs system (thesis eqs 3.12, 4.5).

Chapter 4 convention (used throughout mbopt)::

    alpha1 = kG / E            alpha2 = A l^2 / I
    alpha3 = kappa l^2 / (kAG) alpha4 = kappa_theta l / (EI)
    alpha_w = c_w l^2 / (pi kAG)   alpha_psi = c_psi l^2 / (pi EI)
    omega* = omega_bar tau     tau^2 = rho l^2 / (kG)

Chapter 5 uses the reciprocals ``alpha1' = E/(kG)`` and ``alpha2' = I/(A l^2)``
(Table 5.1: alpha1' = 10, alpha1' alpha2' = 1e-2 is the chapter-4 beam
alpha1 = 0.1, alpha2 = 1000); :meth:`Groups.from_chapter5` and
:meth:`Groups.to_chapter5` convert.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from mbopt._validate import nonnegative, positive
from mbopt.errors import ConfigError

__all__ = ["Groups"]


@dataclass(frozen=True)
class Groups:
    """Immutable, validated set of nondimensional groups.

    Parameters
    ----------
    alpha1 : float
        ``kG/E`` (> 0).
    alpha2 : float
        ``A l^2 / I`` (> 0); slenderness squared.
    alpha3 : float
        Linear leg stiffness ``kappa l^2/(kAG)`` (>= 0).
    alpha4 : float
        Rotational leg stiffness ``kappa_theta l/(EI)`` (>= 0).
    alpha_w : float
        Structural damping factor of the deflection (>= 0).
    alpha_psi : float
        Structural damping factor of the rotation (>= 0).
    omega_star : float or None
        Nondimensional frequency of the equivalent viscous damping (> 0).
        ``None`` means "the fundamental frequency omega_1 of the free beam",
        the thesis's choice for static inputs; resolve it with
        :meth:`resolved_omega_star`.
    tau : float or None
        Time scale in seconds, known when built from physical quantities.

    Examples
    --------
    >>> g = Groups(alpha1=0.1, alpha2=1000.0, alpha3=10.0)
    >>> g.alpha1 * g.alpha2
    100.0
    """

    alpha1: float
    alpha2: float
    alpha3: float = 0.0
    alpha4: float = 0.0
    alpha_w: float = 0.0
    alpha_psi: float = 0.0
    omega_star: float | None = None
    tau: float | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "alpha1", positive("alpha1", self.alpha1))
        object.__setattr__(self, "alpha2", positive("alpha2", self.alpha2))
        for name in ("alpha3", "alpha4", "alpha_w", "alpha_psi"):
            object.__setattr__(self, name, nonnegative(name, getattr(self, name)))
        if self.omega_star is not None:
            object.__setattr__(self, "omega_star", positive("omega_star", self.omega_star))
        if self.tau is not None:
            object.__setattr__(self, "tau", positive("tau", self.tau))

    # ------------------------------------------------------------------ conversions
    @classmethod
    def from_physical(
        cls,
        *,
        E: float,
        G: float,
        k: float,
        rho: float,
        A: float,
        I: float,  # noqa: E741 - the thesis's symbol for the second moment of area
        length: float,
        kappa: float = 0.0,
        kappa_theta: float = 0.0,
        c_w: float = 0.0,
        c_psi: float = 0.0,
        omega_bar: float | None = None,
    ) -> Groups:
        """Build the groups from physical quantities in SI units.

        Parameters
        ----------
        E, G : float
            Young's and shear modulus [Pa].
        k : float
            Timoshenko shear correction factor [-].
        rho : float
            Density [kg/m^3].
        A, I : float
            Cross-section area [m^2] and second moment of area [m^4].
        length : float
            Body length [m].
        kappa : float
            Linear leg stiffness per unit length [N/m^2].
        kappa_theta : float
            Rotational leg stiffness per unit length [N/m].
        c_w, c_psi : float
            Structural damping constants ``c_bar`` of eq 4.5b.
        omega_bar : float, optional
            Excitation frequency for the equivalent viscous damping [rad/s].

        Returns
        -------
        Groups
            The nondimensional groups with ``tau`` set.
        """
        vals = {"E": E, "G": G, "k": k, "rho": rho, "A": A, "I": I, "length": length}
        for name, v in vals.items():
            positive(name, v)
        for name, v in {"kappa": kappa, "kappa_theta": kappa_theta,
                        "c_w": c_w, "c_psi": c_psi}.items():
            nonnegative(name, v)
        kG = k * G
        tau = math.sqrt(rho * length**2 / kG)
        return cls(
            alpha1=kG / E,
            alpha2=A * length**2 / I,
            alpha3=kappa * length**2 / (kG * A),
            alpha4=kappa_theta * length / (E * I),
            alpha_w=c_w * length**2 / (math.pi * kG * A),
            alpha_psi=c_psi * length**2 / (math.pi * E * I),
            omega_star=None if omega_bar is None else positive("omega_bar", omega_bar) * tau,
            tau=tau,
        )

    @classmethod
    def from_chapter5(cls, alpha1: float, alpha2: float, **gains: float) -> Groups:
        """Build from chapter 5's reciprocal convention ``E/(kG)``, ``I/(A l^2)``.

        Parameters
        ----------
        alpha1 : float
            Chapter-5 ``alpha1 = E/(kG)``.
        alpha2 : float
            Chapter-5 ``alpha2 = I/(A l^2)``.
        **gains : float
            Any other field of :class:`Groups`, passed through.

        Returns
        -------
        Groups
            Groups in mbopt's (chapter 4) convention.
        """
        return cls(alpha1=1.0 / positive("alpha1", alpha1),
                   alpha2=1.0 / positive("alpha2", alpha2), **gains)

    def to_chapter5(self) -> tuple[float, float]:
        """Return ``(E/(kG), I/(A l^2))``, chapter 5's ``(alpha1, alpha2)``.

        Returns
        -------
        tuple of float
            The reciprocal groups.
        """
        return 1.0 / self.alpha1, 1.0 / self.alpha2

    def to_hz(self, omega: float) -> float:
        """Convert a nondimensional angular frequency to Hz.

        Parameters
        ----------
        omega : float
            Nondimensional angular frequency.

        Returns
        -------
        float
            ``omega / (2 pi tau)`` in Hz.

        Raises
        ------
        ConfigError
            If the groups were not built from physical quantities (no ``tau``).
        """
        if self.tau is None:
            raise ConfigError("to_hz needs the time scale tau: build the groups with "
                              "Groups.from_physical or pass tau=...")
        return float(omega) / (2.0 * math.pi * self.tau)

    def with_gains(self, **changes: float | None) -> Groups:
        """Return a copy with some fields replaced (the original is unchanged).

        Parameters
        ----------
        **changes : float or None
            Fields to replace.

        Returns
        -------
        Groups
            A new, validated object.
        """
        unknown = set(changes) - set(self.__dataclass_fields__)
        if unknown:
            raise ConfigError(f"unknown group(s) {sorted(unknown)}; expected some of "
                              f"{sorted(self.__dataclass_fields__)}")
        return replace(self, **changes)  # type: ignore[arg-type]
