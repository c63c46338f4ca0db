"""Write ``golden_rates.npz``: the rates of fixed particle sets as varsph 0.1.0 (commit
1618e3c, before the one-engine refactor) evaluated them, so that a refactor can be checked
against them (``tests/test_golden_rates.py``).

Each case stores its inputs (the state arrays the evaluation starts from, under ``<case>/in/``)
and its outputs (``<case>/out/``); the case's settings are in its name and in ``CASES``
below. The inputs are what the refactored code must be given; the generator is kept to show
how they were made and runs on the code of that commit only:

    PYTHONPATH=src python tests/data/make_golden_rates.py tests/data/golden_rates.npz
"""

from __future__ import annotations

import sys

import numpy as np
from varsph.relativistic_simulation import RelativisticSimulation

import varsph

NEWTONIAN_REFERENCES = ["mass", "number", "entropy", "energy"]
SR_CASES = [("baryon", "base"), ("baryon", "entropy_weighted"), ("baryon", "energy"),
            ("entropy", "base"), ("entropy", "energy")]
SIZES = {1: 80, 2: 150, 3: 250}


def jittered_lattice(rng, d: int) -> np.ndarray:
    """A periodic unit box: a lattice of 80 / 12^2 / 7^3 points, each moved by up to 0.3 of
    the spacing on every axis."""
    side = {1: 80, 2: 12, 3: 7}[d]
    grid = np.stack(np.meshgrid(*[np.arange(side)] * d, indexing="ij"), axis=-1).reshape(-1, d)
    return (grid + 0.5 + rng.uniform(-0.3, 0.3, grid.shape)) / side


def positions(rng, d: int, periodic: bool):
    """``(positions, box, periodic)`` of a case: the jittered lattice in the periodic unit box,
    or open: a jittered 1-D lattice on [-2, 2], Gaussian points in 2-D and 3-D."""
    if periodic:
        return jittered_lattice(rng, d), [1.0] * d, True
    n = SIZES[d]
    if d == 1:
        dx = 4.0 / n
        return (-2.0 + (np.arange(n) + 0.5 + rng.uniform(-0.3, 0.3, n)) * dx)[:, None], None, False
    return rng.normal(0.0, 1.0, (n, d)), None, False


def newtonian_set(d: int, reference: str, dissipation: bool, periodic: bool, seed: int):
    rng = np.random.default_rng(seed)
    pos, box, per = positions(rng, d, periodic)
    n = pos.shape[0]
    m = rng.uniform(0.5, 1.5, n)
    u = rng.uniform(0.5, 1.5, n)
    v = rng.normal(0.0, 0.3, (n, d))
    sim = varsph.Simulation.from_arrays(pos, v, m, u, dimension=d, box=box, periodic=per,
                                        reference=reference, dissipation=dissipation)
    if dissipation:
        sim.state.alpha = rng.uniform(0.05, 1.0, n)
    return sim


def sr_set(d: int, base: str, reference: str, dissipation: bool, periodic: bool, seed: int):
    rng = np.random.default_rng(seed)
    pos, box, per = positions(rng, d, periodic)
    n = pos.shape[0]
    nu = rng.uniform(0.5, 1.5, n)
    K = rng.uniform(0.5, 1.5, n) if base == "baryon" else None
    dirs = rng.normal(size=(n, d))
    dirs /= np.linalg.norm(dirs, axis=1)[:, None]
    u = (10.0 ** rng.uniform(-2.0, 0.0, n))[:, None] * dirs  # u = gamma v, up to gamma = 5
    u *= np.sqrt(5.0**2 - 1.0) / np.linalg.norm(u, axis=1).max()
    v = u / np.sqrt(1.0 + np.sum(u * u, axis=1))[:, None]
    sim = RelativisticSimulation.from_primitives(pos, v, nu, dimension=d, K=K, box=box,
                                                 periodic=per, base=base, reference=reference,
                                                 dissipation=dissipation)
    if dissipation:
        sim.state.alpha = rng.uniform(0.05, 1.0, n)
    return sim


def cases():
    seed = 100
    for d in (1, 2, 3):
        for ref in NEWTONIAN_REFERENCES:
            for diss in (False, True):
                for per in (False, True):
                    seed += 1
                    yield f"newtonian-{d}d-{ref}-{'diss' if diss else 'ideal'}-" \
                          f"{'periodic' if per else 'open'}", seed
        for base, ref in SR_CASES:
            for diss in (False, True):
                if diss and ref == "entropy_weighted":
                    continue  # (needs the entropy form: ideal flow only)
                for per in (False, True):
                    seed += 1
                    yield f"sr-{d}d-{base}-{ref}-{'diss' if diss else 'ideal'}-" \
                          f"{'periodic' if per else 'open'}", seed


def parse(name: str):
    parts = name.split("-")
    d = int(parts[1][0])
    per = parts[-1] == "periodic"
    diss = parts[-2] == "diss"
    if parts[0] == "newtonian":
        return "newtonian", d, {"reference": parts[2]}, diss, per
    return "sr", d, {"base": parts[2], "reference": parts[3]}, diss, per


def main(path: str) -> None:
    out: dict[str, np.ndarray] = {}
    for name, seed in cases():
        regime, d, opts, diss, per = parse(name)
        if regime == "newtonian":
            sim = newtonian_set(d, opts["reference"], diss, per, seed)
            s = sim.state
            r = sim.formulation.evaluate(sim.domain, s.positions, s.velocities, s.masses,
                                         s.thermal, s.smoothing_length, alpha=s.alpha)
            sig = sim.formulation.signal_speed(sim.domain, s.positions, s.velocities, r)
            inputs = {"positions": s.positions, "velocities": s.velocities, "masses": s.masses,
                      "thermal": s.thermal, "smoothing_length": s.smoothing_length}
            if diss:
                inputs["alpha"] = s.alpha
            outputs = {"acceleration": r.acceleration, "du_dt": r.du_dt,
                       "dthermal_dt": r.dthermal_dt, "density": r.density,
                       "pressure": r.pressure, "internal_energy": r.internal_energy,
                       "sound_speed": r.sound_speed, "smoothing_length": r.smoothing_length,
                       "div_v": r.div_v, "signal_speed": sig}
            if diss:
                outputs.update(dalpha_dt=r.dalpha_dt, viscous_heating=r.viscous_heating,
                               conduction=r.conduction)
        else:
            sim = sr_set(d, opts["base"], opts["reference"], diss, per, seed)
            s = sim.state
            sim.invalidate()
            r = sim.rates()
            sig = sim.formulation.signal_speed(sim.domain, s.positions, r)
            inputs = {"positions": s.positions, "S": s.S, "nu": s.nu, "smoothing_length": s.H}
            if s.thermal is not None:
                inputs["thermal"] = s.thermal
            if diss:
                inputs["alpha"] = s.alpha
            if getattr(s, "entropy", None) is not None:
                inputs["entropy"] = s.entropy
            outputs = {"dS_dt": r.dS_dt, "de_dt": r.de_dt, "N": r.N, "dN_dt": r.dN_dt, "n": r.n,
                       "v": r.v, "P": r.P, "w": r.w, "e_tilde": r.e_tilde,
                       "sound_speed": r.sound_speed, "smoothing_length": r.smoothing_length,
                       "div_v": r.div_v, "signal_speed": sig}
            if diss:
                outputs.update(dthermal_dt=r.dthermal_dt, dalpha_dt=r.dalpha_dt,
                               viscous_heating=r.viscous_heating, conduction=r.conduction)
                if r.dentropy_dt is not None:
                    outputs["dentropy_dt"] = r.dentropy_dt
        for k, a in inputs.items():
            out[f"{name}/in/{k}"] = np.array(a, dtype=np.float64)
        for k, a in outputs.items():
            out[f"{name}/out/{k}"] = np.array(a, dtype=np.float64)
        print(name, s.positions.shape[0])
    np.savez_compressed(path, **out)


if __name__ == "__main__":
    main(sys.argv[1])
