"""Print the measured numbers of the SPEC §9 acceptance checks (T1-T10, T13, T14) per reference
weight. The tests assert bounds on these; this script shows the values themselves.

    python examples/acceptance_numbers.py
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from _helpers import REFERENCES, max_energy_error, random_set, reversal_error  # noqa: E402

import varsph  # noqa: E402
from varsph.engine.kernels import KERNEL_IDS, Kernel  # noqa: E402
from varsph.engine.smoothing import constraint_residual  # noqa: E402
from varsph.problems.acoustic_wave import measure_sound_speed  # noqa: E402
from varsph.problems.shock_tube import l1_errors  # noqa: E402


def t1() -> float:
    xg, wg = np.polynomial.legendre.leggauss(16)
    worst = 0.0
    for name in KERNEL_IDS:
        for d in (1, 2, 3):
            k = Kernel(name, d)
            S = {1: 2.0, 2: 2 * np.pi, 3: 4 * np.pi}[d]
            pieces = [0.0, 1 / 3, 0.5, 2 / 3, 1.0]
            tot = sum(0.5 * (b - a) * np.sum(wg * k.W((0.5 * (b - a) * xg + 0.5 * (a + b)), 1.0)
                                              * (0.5 * (b - a) * xg + 0.5 * (a + b)) ** (d - 1))
                      for a, b in zip(pieces[:-1], pieces[1:], strict=True))
            worst = max(worst, abs(1 - S * tot))
    return worst


def formulation_checks(d: int, ref: str) -> dict[str, float]:
    sim = random_set(d, ref, n=150)
    r = sim.rates()
    s = sim.state
    F = s.amounts[:, None] * r.acceleration
    out = {"T3 sum F": np.linalg.norm(F.sum(0)) / np.sqrt((F**2).sum(1)).sum()}
    if d == 2:
        tau = s.positions[:, 0] * F[:, 1] - s.positions[:, 1] * F[:, 0]
        out["T3 sum rxF"] = abs(tau.sum()) / np.abs(tau).sum()
    elif d == 3:
        tau = np.cross(s.positions, F)
        out["T3 sum rxF"] = np.linalg.norm(tau.sum(0)) / np.sqrt((tau**2).sum(1)).sum()
    kin = s.amounts * np.sum(s.momenta * r.acceleration, axis=1)
    th = s.amounts * r.du_dt
    out["T5 dE/dt"] = abs(kin.sum() + th.sum()) / (np.abs(kin).sum() + np.abs(th).sum())
    sm = r.smoothing
    out["T6 H residual"] = constraint_residual(sm.H, sm.n_tilde, r.z, sim.formulation.eta, d).max()
    # T4 by central differences, variable H
    sim = random_set(d, ref, n={1: 40, 2: 60, 3: 80}[d], h_tolerance=1e-14)
    r = sim.rates()
    s = sim.state
    F = s.amounts[:, None] * r.acceleration
    worst = 0.0
    for a in range(0, len(F), max(1, len(F) // 6)):
        for k in range(d):
            h = 1e-5 * r.smoothing_length[a]
            U = []
            for sgn in (1, -1):
                p = s.positions.copy()
                p[a, k] += sgn * h
                U.append(sim.formulation.internal_energy_total(sim.domain, p, s.amounts, r.x, r.z,
                                                               r.entropy, r.smoothing_length))
            worst = max(worst, abs(-(U[0] - U[1]) / (2 * h) - F[a, k]) / np.linalg.norm(F[a]))
    out["T4 FD (var H)"] = worst
    return out


def leapfrog_checks(d: int, ref: str) -> dict[str, float]:
    sim = varsph.problems.get("random_blob").build(dimension=d, n=200 if d == 2 else 150, reference=ref)
    sim.dt = 1e-3
    sim.run(1.0, snapshots=0, diagnostics_every=50)
    out = {"T7 p drift": sim.log.max_drift("momentum_drift"),
           "T7 L drift": sim.log.max_drift("angular_momentum_drift")}
    out["T8 ratio"] = max_energy_error(d, ref, 4e-3) / max_energy_error(d, ref, 2e-3)
    out["T9 |dr|/size"] = reversal_error(d, ref)[0]
    return out


def main() -> None:
    print(f"T1 max |1 - int W| over 5 kernels x 3 dims: {t1():.2e}")
    for ref in REFERENCES:
        for d in (1, 2, 3):
            vals = formulation_checks(d, ref)
            print(f"[{ref:7s} {d}-D] " + ", ".join(f"{k}={v:.2e}" for k, v in vals.items()))
    for ref in REFERENCES:
        for d in (2, 3):
            vals = leapfrog_checks(d, ref)
            print(f"[{ref:7s} {d}-D] " + ", ".join(f"{k}={v:.3g}" for k, v in vals.items()))
    for ref in REFERENCES:
        c, cs = measure_sound_speed(varsph.problems.get("acoustic_wave").build(n=200, reference=ref))
        print(f"T10 1-D {ref:7s}: c/c_s - 1 = {c / cs - 1:.2e}")
    for d, n, layers in ((2, 48, 10), (3, 24, 8)):
        sim = varsph.problems.get("acoustic_wave").build(dimension=d, n=n, layers=layers, kernel="WC4",
                                                         eta=3.6, lattice="cubic")
        c, cs = measure_sound_speed(sim)
        print(f"T10 {d}-D WC4 eta=3.6: c/c_s - 1 = {c / cs - 1:.2e}")
    for ref in REFERENCES:
        sim = varsph.problems.get("shock_tube").build(n_left=400, reference=ref)
        sim.run(0.2, snapshots=0)
        x = sim.state.positions[:, 0]
        plateau = sim.rates().density[(x > 0.75) & (x < 0.82)].mean()
        e = l1_errors(sim)
        print(f"T13 Sod {ref:7s}: L1 rho={e['rho']:.2e} v={e['v']:.2e} P={e['P']:.2e}, "
              f"plateau/0.26557-1={plateau / 0.26557 - 1:.2e}, "
              f"dE={sim.log.max_drift('energy_drift'):.2e}, "
              f"dp={sim.log.max_drift('momentum_drift'):.2e}, "
              f"min heating={sim.rates().viscous_heating.min():.1e}")


if __name__ == "__main__":
    main()
