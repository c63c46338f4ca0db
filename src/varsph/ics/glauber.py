"""Monte Carlo Glauber initial conditions (SPEC_MILNE §8.1): nucleons of two Woods-Saxon
nuclei, participants by the black-disk collision criterion, and the entropy deposited by
Gaussian nucleons.

* Nuclei (``NUCLEI``): Pb-208 (``R = 6.62`` fm, ``a = 0.546`` fm) and Au-197 (``R = 6.38``,
  ``a = 0.535``), the Woods-Saxon parameters of the PHOBOS Glauber code (Loizides, Kamin,
  d'Enterria, PRC 97 054910 (2018)); spherical, no minimum nucleon distance, each nucleus
  recentred on its nucleons' centre.
* ``sigma_NN(sqrt_s)``: the inelastic nucleon-nucleon cross section of the same paper's fit,
  ``28.84 + 0.0458 ln(s / GeV**2)**2.374`` mb (42 mb at 200 GeV, 67.2 mb at 5.02 TeV).
* Two nucleons of different nuclei collide when their transverse distance is below
  ``sqrt(sigma_NN / pi)``; a nucleon that collides at least once is a participant.
* Each participant deposits a Gaussian of width ``w`` (default 0.5 fm) in its nucleus's
  participant thickness ``T_A`` [1/fm**2]; the reduced thickness is ``tau0 s = norm
  sqrt(T_A T_B)`` (``deposition = "trento"``, TRENTo's ``p = 0``) or ``norm (T_A + T_B) / 2``
  (``"participants"``, the wounded-nucleon model). ``norm`` is the entropy per unit rapidity
  per nucleon: the default 75 gives ``dS/deta ~ 1.5e4`` for central Pb-Pb, about
  ``7.5 dN_ch/deta`` at 5.02 TeV; it does not follow the beam energy by itself.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..errors import ConfigError, unknown_name
from .grid import EntropyGrid

NUCLEI: dict[str, tuple[int, float, float]] = {"Pb": (208, 6.62, 0.546), "Au": (197, 6.38, 0.535)}
"""Nucleus -> ``(A, R [fm], a [fm])`` of its Woods-Saxon density."""

DEPOSITIONS = ("trento", "participants")
NORM_DEFAULT = 75.0
"""Entropy per unit rapidity per nucleon of the default deposition (see the module)."""


def sigma_nn(sqrt_s: float) -> float:
    """Inelastic nucleon-nucleon cross section [mb] at ``sqrt_s`` [GeV] (Loizides et al. 2018)."""
    e = float(sqrt_s)
    if not (np.isfinite(e) and e >= 10.0):
        raise ConfigError(f"sqrt_s must be a beam energy >= 10 GeV, got {sqrt_s!r}")
    return 28.84 + 0.0458 * np.log(e * e) ** 2.374


def sample_nucleus(rng: np.random.Generator, nucleus: str) -> np.ndarray:
    """``(A, 3)`` nucleon positions [fm] of ``nucleus`` (Woods-Saxon radii by rejection,
    isotropic directions), recentred on their mean."""
    if nucleus not in NUCLEI:
        raise unknown_name("nucleus", nucleus, NUCLEI)
    A, R, a = NUCLEI[nucleus]
    r_max = R + 10.0 * a
    radii = np.empty(0)
    while radii.size < A:  # r**2 / (1 + exp((r - R) / a)) under the bound r_max**2
        r = r_max * np.cbrt(rng.uniform(size=4 * A))  # (r**2 dr: uniform in the ball)
        keep = rng.uniform(size=r.size) < 1.0 / (1.0 + np.exp((r - R) / a))
        radii = np.concatenate([radii, r[keep]])
    r = radii[:A]
    cos_t = rng.uniform(-1.0, 1.0, A)
    phi = rng.uniform(0.0, 2.0 * np.pi, A)
    sin_t = np.sqrt(1.0 - cos_t**2)
    pos = np.stack([r * sin_t * np.cos(phi), r * sin_t * np.sin(phi), r * cos_t], axis=1)
    return pos - pos.mean(axis=0)


def participants(a: np.ndarray, b: np.ndarray, sigma_mb: float) -> tuple[np.ndarray, np.ndarray, int]:
    """Participant masks of nuclei ``a`` and ``b`` (transverse positions ``(A, 2)``, ``(B, 2)``
    [fm], already shifted by the impact parameter) and the number of binary collisions, by the
    black-disk criterion ``d**2 < sigma / pi`` (``sigma_mb`` [mb] = 0.1 fm**2)."""
    d2 = ((a[:, None, :] - b[None, :, :]) ** 2).sum(axis=2)
    hit = d2 < 0.1 * sigma_mb / np.pi
    return hit.any(axis=1), hit.any(axis=0), int(hit.sum())


def _thickness(points: np.ndarray, x: np.ndarray, y: np.ndarray, w: float) -> np.ndarray:
    """``(ny, nx)`` sum of unit 2-D Gaussians of width ``w`` at ``points (n, 2)`` [1/fm**2]."""
    gx = np.exp(-((x[None, :] - points[:, 0:1]) ** 2) / (2.0 * w * w))  # (n, nx)
    gy = np.exp(-((y[None, :] - points[:, 1:2]) ** 2) / (2.0 * w * w))  # (n, ny)
    return gy.T @ gx / (2.0 * np.pi * w * w)


def glauber_event(nucleus: str = "Pb", sqrt_s: float = 5020.0, b: float = 0.0, seed: int = 1,
                  step: float = 0.2, nucleon_width: float = 0.5, deposition: str = "trento",
                  norm: float = NORM_DEFAULT, half_width: float | None = None,
                  max_tries: int = 1000) -> EntropyGrid:
    """One Monte Carlo Glauber event of ``nucleus``-``nucleus`` at ``sqrt_s`` [GeV] and impact
    parameter ``b`` [fm] (along x: nucleus A at ``+b/2``, B at ``-b/2``), the random stream
    ``seed``: the reduced-thickness grid of cell side ``step`` [fm] over ``[-half_width,
    half_width]**2`` (default: ``R + 3 w + b/2`` of the nucleus, rounded up to whole cells).
    Events without a collision are drawn again (at most ``max_tries``). ``info`` holds ``b``,
    ``npart``, ``ncoll``, ``sigma_nn`` [mb], ``mult`` (``dS/deta``) and the settings."""
    for name, v in (("b", b), ("step", step), ("nucleon_width", nucleon_width), ("norm", norm)):
        if not (np.isfinite(v) and (v >= 0.0 if name == "b" else v > 0.0)):
            raise ConfigError(f"{name} must be finite and {'>= 0' if name == 'b' else '> 0'}, got {v!r}")
    if deposition not in DEPOSITIONS:
        raise unknown_name("deposition", deposition, DEPOSITIONS)
    if nucleus not in NUCLEI:
        raise unknown_name("nucleus", nucleus, NUCLEI)
    sig = sigma_nn(sqrt_s)
    _, R, _ = NUCLEI[nucleus]
    if b > 2.0 * R + 4.0:
        raise ConfigError(f"b = {b} fm: the nuclei (R = {R} fm) do not overlap")
    rng = np.random.default_rng(int(seed))
    for _ in range(int(max_tries)):
        na = sample_nucleus(rng, nucleus)[:, :2] + [0.5 * b, 0.0]
        nb = sample_nucleus(rng, nucleus)[:, :2] - [0.5 * b, 0.0]
        pa, pb, ncoll = participants(na, nb, sig)
        if ncoll > 0:
            break
    else:
        raise ConfigError(f"no collision in {max_tries} events at b = {b} fm")
    hw = R + 3.0 * nucleon_width + 0.5 * b if half_width is None else float(half_width)
    n = int(np.ceil(2.0 * hw / step))
    c = (np.arange(n) + 0.5) * step - n * step / 2.0
    TA = _thickness(na[pa], c, c, nucleon_width)
    TB = _thickness(nb[pb], c, c, nucleon_width)
    values = norm * (np.sqrt(TA * TB) if deposition == "trento" else 0.5 * (TA + TB))
    info: dict[str, Any] = {"source": "glauber", "nucleus": nucleus, "sqrt_s": float(sqrt_s),
                            "b": float(b), "seed": int(seed), "npart": int(pa.sum() + pb.sum()),
                            "ncoll": ncoll, "sigma_nn": sig, "nucleon_width": nucleon_width,
                            "deposition": deposition, "norm": norm}
    grid = EntropyGrid(values, step, info)
    grid.info["mult"] = grid.total()
    return grid
