"""The variational pair function (SPEC §3.2, §5, §6.3): the one compiled pair function of the
equations of motion that every formulation's pair term is built from."""

from __future__ import annotations

import numba as nb


@nb.njit(cache=True, inline="always")
def ideal_pair(F_a, F_b, x_a, x_b, z_a, z_b, psi_a, psi_b, Q_a, Q_b):
    """SPEC §5 for one pair: ``(g_a, g_b, sp)`` with ``g_a = (x_b - z_b psi_a) F(r, H_a)``,
    force on ``a`` ``-sp r_ab`` (``sp = Q_a g_a + Q_b g_b``) and ``dy_a/dt = g_a v_ab . r_ab``
    (``sp``, not ``s``: in the gather terms ``s`` is the slot)."""
    g_a = (x_b - z_b * psi_a) * F_a
    g_b = (x_a - z_a * psi_b) * F_b
    return g_a, g_b, Q_a * g_a + Q_b * g_b
