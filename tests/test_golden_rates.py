"""The rates of fixed particle sets equal those saved before the one-engine refactor.

``data/golden_rates.npz`` holds, for every Newtonian reference weight and every SR base and
weight, in 1, 2 and 3 dimensions, ideal and with dissipation, open and periodic, the state an
evaluation starts from and the rates varsph 0.1.0 (commit 1618e3c) computed from it
(``data/make_golden_rates.py`` made it, on an AVX2 machine). The code paths that compute them
may change (other loops, other summation orders, other compiled code), and so do the compiled
instructions between machines, so the comparison is to rounding: each array to ``2e-14``
(Newtonian) or ``1e-13`` (SR, whose primitive recovery iterates) of its largest entry. The
same code compiled for another instruction set (SSE2 only, ``NUMBA_CPU_NAME=generic``,
against the AVX2 data) differed by at most 1.06e-14 (Newtonian, the energy weight's 1-D open
set; 8e-15 next, 1e-15 typical) and 2e-15 (SR); hence the Newtonian bound of twice that.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from varsph.engine.geometry import Domain
from varsph.formulations.newtonian import NewtonianFormulation
from varsph.formulations.relativistic import RelativisticFormulation
from varsph.physics.dissipation import Dissipation
from varsph.physics.recovery import DUAL_ENERGY_ETA

DATA = np.load(Path(__file__).parent / "data" / "golden_rates.npz")
CASES = sorted({key.split("/")[0] for key in DATA.files})
TOLERANCE = {"newtonian": 2e-14, "sr": 1e-13}


def _case(name: str) -> tuple[str, int, dict[str, str], bool, bool]:
    """(regime, dimension, options, dissipation, periodic) from a case name such as
    ``newtonian-2d-energy-diss-periodic`` or ``sr-3d-baryon-base-ideal-open``."""
    parts = name.split("-")
    regime, d = parts[0], int(parts[1][0])
    diss, periodic = parts[-2] == "diss", parts[-1] == "periodic"
    opts = ({"reference": parts[2]} if regime == "newtonian"
            else {"base": parts[2], "reference": parts[3]})
    return regime, d, opts, diss, periodic


def _arrays(name: str, part: str) -> dict[str, np.ndarray]:
    prefix = f"{name}/{part}/"
    return {k[len(prefix):]: DATA[k] for k in DATA.files if k.startswith(prefix)}


def _evaluate(name: str) -> dict[str, np.ndarray]:
    regime, d, opts, diss, periodic = _case(name)
    inp = _arrays(name, "in")
    domain = Domain(d, box=[1.0] * d if periodic else None, periodic=periodic)
    dissipation = Dissipation() if diss else None
    if regime == "newtonian":
        form = NewtonianFormulation(kernel="M4", dimension=d, reference=opts["reference"],
                                    dissipation=dissipation)
        r = form.evaluate(domain, inp["positions"], inp["velocities"], inp["masses"],
                          inp["thermal"], inp["smoothing_length"], alpha=inp.get("alpha"))
        out = {"acceleration": r.acceleration, "du_dt": r.du_dt, "dthermal_dt": r.dthermal_dt,
               "density": r.density, "pressure": r.pressure,
               "internal_energy": r.internal_energy, "sound_speed": r.sound_speed,
               "smoothing_length": r.smoothing_length, "div_v": r.div_v,
               "signal_speed": form.signal_speed(domain, inp["positions"], inp["velocities"], r)}
        if diss:
            out.update(dalpha_dt=r.dalpha_dt, viscous_heating=r.viscous_heating,
                       conduction=r.conduction)
        return out
    dual = DUAL_ENERGY_ETA if diss and opts["base"] == "baryon" else 0.0
    form = RelativisticFormulation(kernel="M4", dimension=d, base=opts["base"],
                                   reference=opts["reference"], dissipation=dissipation,
                                   dual_energy=dual)
    r = form.evaluate(domain, inp["positions"], inp["S"], inp["nu"], inp.get("thermal"),
                      inp["smoothing_length"], alpha=inp.get("alpha"), entropy=inp.get("entropy"))
    out = {"dS_dt": r.dS_dt, "de_dt": r.de_dt, "N": r.N, "dN_dt": r.dN_dt, "n": r.n, "v": r.v,
           "P": r.P, "w": r.w, "e_tilde": r.e_tilde, "sound_speed": r.sound_speed,
           "smoothing_length": r.smoothing_length, "div_v": r.div_v,
           "signal_speed": form.signal_speed(domain, inp["positions"], r)}
    if diss:
        out.update(dthermal_dt=r.dthermal_dt, dalpha_dt=r.dalpha_dt,
                   viscous_heating=r.viscous_heating, conduction=r.conduction)
        if r.dentropy_dt is not None:
            out["dentropy_dt"] = r.dentropy_dt
    return out


def test_the_golden_cases_cover_every_regime_weight_and_dimension():
    names = set(CASES)
    for d in (1, 2, 3):
        for ref in ("mass", "number", "entropy", "energy"):
            for diss in ("ideal", "diss"):
                assert f"newtonian-{d}d-{ref}-{diss}-open" in names
        for case in ("baryon-base", "baryon-entropy_weighted", "baryon-energy", "entropy-base",
                     "entropy-energy"):
            assert f"sr-{d}d-{case}-ideal-periodic" in names
        for case in ("baryon-base", "baryon-energy", "entropy-base", "entropy-energy"):
            assert f"sr-{d}d-{case}-diss-open" in names


@pytest.mark.parametrize("name", CASES)
def test_rates_equal_the_golden_rates(name):
    want = _arrays(name, "out")
    got = _evaluate(name)
    assert set(got) == set(want)
    tol = TOLERANCE[_case(name)[0]]
    for key, ref in want.items():
        a = np.asarray(got[key], dtype=np.float64)
        assert a.shape == ref.shape, key
        scale = np.abs(ref).max()
        err = np.abs(a - ref).max()
        assert err <= tol * scale, f"{key}: max difference {err:.3g}, {err / scale:.3g} relative"
