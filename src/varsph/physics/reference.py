"""Volume-weight (reference density) choices, SPEC §5.

A particle carries a weight ``x_a``; ``y_a = sum_b x_b W(r_ab, H_a)``, ``V_a = x_a / y_a`` and the
mass density is ``rho_a = m_a y_a / x_a``. The smoothing-length constraint uses weights ``z_a``
(SPEC §3.2). Each choice below is a value of this one parameter:

============  ==================================  =====  ===============  ==============
name          x_a                                 z_a    thermal variable variational
============  ==================================  =====  ===============  ==============
``mass``      m_a                                 m_a    entropy A        yes
``number``    1                                   1      entropy A        yes
``entropy``   m_a A_a^(1/gamma) (pressure-entropy) 1     entropy A        yes
``energy``    m_a u_a (pressure-energy)           1      internal u       no (x evolves)
============  ==================================  =====  ===============  ==============

For ``energy`` the weights are frozen at their current values during each evaluation (SPEC §5).

Special relativity (SPEC §6.1, §6.6): :class:`SRReference` (:func:`get_sr_reference`), the
choices ``base``, ``entropy_weighted`` and ``energy`` of ``x_a`` in ``N_a = (nu_a / x_a) y_a``,
with ``z = nu`` for all three.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import unknown_name


@dataclass(frozen=True)
class Reference:
    """A volume-weight choice.

    Attributes
    ----------
    name:
        ``"mass"``, ``"number"``, ``"entropy"`` or ``"energy"``.
    thermal:
        The evolved thermal variable: ``"entropy"`` (the entropy function ``A``, constant in ideal
        flow) or ``"internal_energy"`` (``u``, evolved by ``du/dt``).
    description:
        One line for listings.
    """

    name: str
    thermal: str
    description: str

    def weights(self, masses: np.ndarray, entropy: np.ndarray, internal_energy: np.ndarray,
                gamma: float) -> tuple[np.ndarray, np.ndarray]:
        """Return ``(x, z)``, each ``(N,)``, for the given particle masses and thermal state."""
        m = masses
        one = np.ones_like(m)
        if self.name == "mass":
            return m, m
        if self.name == "number":
            return one, one
        if self.name == "entropy":
            return m * entropy ** (1.0 / gamma), one
        return m * internal_energy, one  # energy


REFERENCES: dict[str, Reference] = {
    r.name: r
    for r in (
        Reference("mass", "entropy", "standard SPH, x = z = m"),
        Reference("number", "entropy", "number-density SPH, x = z = 1"),
        Reference("entropy", "entropy", "pressure-entropy SPH, x = m A^(1/gamma), z = 1"),
        Reference("energy", "internal_energy", "pressure-energy SPH, x = m u, z = 1 (not variational)"),
    )
}


def get_reference(name: str) -> Reference:
    """Return the Newtonian :class:`Reference` called ``name``."""
    if isinstance(name, Reference):
        return name
    key = str(name).strip().lower()
    if key not in REFERENCES:
        raise unknown_name("reference", name, REFERENCES)
    return REFERENCES[key]


# --------------------------------------------------------------------------------------------
# special relativity (SPEC §6.1, §6.6)


@dataclass(frozen=True)
class SRReference:
    """An SR volume-weight choice (SPEC §6.1, §6.6). ``N_a = (nu_a / x_a) y_a``.

    ==================== =============================== ======= ===============================
    name                 x_a                             z_a     notes
    ==================== =============================== ======= ===============================
    ``base``             nu_a                            nu_a    standard, ``N = sum nu W``
    ``entropy_weighted`` nu_a K_a^(1/Gamma)              nu_a    Gamma-law only; exactly
                                                                 variational, ``P = (y/gamma)^Gamma``
    ``energy``           nu_a e_a, frozen per evaluation nu_a    experimental: conservative, not
                                                                 exactly variational (SPEC 6.6)
    ``number``           1                               1       particle number: ``N_a = nu_a
                                                                 sum_b W_ab``, exactly variational
    ==================== =============================== ======= ===============================

    The constraint weight is ``z = nu`` for the first three (``z = 1`` for ``number``, whose
    ``H`` follows the particle number density): ``H`` follows the density of the base
    quantity and, as ``z`` is constant, stays a function of the positions alone (SPEC §3.2 allows
    any time-independent ``z``; ``z = x`` would tie ``H`` to ``e`` for the energy weight).
    """

    name: str
    description: str

    def constraint_weight(self, nu: np.ndarray) -> np.ndarray:
        """The constraint weight ``z`` ``(N,)``: ``nu``, or ones for ``number``; it depends on
        the fixed amounts alone, so an integrator that freezes ``x`` keeps it."""
        return np.ones_like(nu) if self.name == "number" else nu

    def weights(self, nu: np.ndarray, K: np.ndarray | None, e: np.ndarray | None,
                gamma: float) -> tuple[np.ndarray, np.ndarray]:
        """Return ``(x, z)``, each ``(N,)``, from ``nu``, the entropy constants ``K`` (Gamma-law
        ``P = K n**Gamma``; ``entropy_weighted`` only) and the energies per base ``e``
        (``energy`` only)."""
        if self.name == "base":
            return nu, nu
        if self.name == "number":
            one = np.ones_like(nu)
            return one, one
        if self.name == "entropy_weighted":
            return nu * K ** (1.0 / gamma), nu
        return nu * e, nu  # energy


SR_REFERENCES: dict[str, SRReference] = {
    r.name: r
    for r in (
        SRReference("base", "x = z = nu (the base quantity)"),
        SRReference("entropy_weighted", "x = nu K^(1/Gamma), z = nu (Gamma-law; smooth pressure)"),
        SRReference("energy", "x = nu e frozen per evaluation, z = nu (experimental, not variational)"),
        SRReference("number", "x = z = 1 (particle number: N = nu sum W, smooth where the "
                              "particles are evenly spaced)"),
    )
}


def get_sr_reference(name: str) -> SRReference:
    """Return the SR :class:`SRReference` called ``name``."""
    if isinstance(name, SRReference):
        return name
    key = str(name).strip().lower()
    if key not in SR_REFERENCES:
        raise unknown_name("SR reference", name, SR_REFERENCES)
    return SR_REFERENCES[key]
