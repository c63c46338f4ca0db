"""What the shock tubes share: the tube's layout (open or mirrored ends) and where the exact
infinite-tube solution holds at a time.

Layout. The tube ``[0, 1]`` holds the left state on ``[0, x0)`` and the right one on
``[x0, 1)``. Its ends are

* ``open`` (the default): a zone of held particles (:mod:`varsph.boundaries`) on each side,
  ``[-W_l, 0)`` and ``[1, 1 + W_r)``, on the lattice of its state, at least ``2.6 H`` deep (two
  support radii and a margin) plus, on an inflow side, the inflow speed times ``t_end``; the
  x axis is open. Any velocities then give the infinite-tube Riemann problem until a wave
  reaches a zone (its edge: ``x = 0`` and ``1`` on inflow sides, moving with the flow on
  outflow sides).
* ``mirrored``: the periodic box ``[0, 2)`` with the tube's mirror image on ``[1, 2)``
  (``x -> 2 - x``, ``v_x -> -v_x``): reflecting walls at ``x = 0`` and ``1``. A state moving
  away from or into a wall starts a wave there at ``t = 0``.

Validity. :func:`valid_interval` gives the interval of the tube in which the exact solution of
the infinite tube holds at ``t``: all of it until the first wave reaches an end (from the
exact fan), then the part not yet reached by anything coming back from that end, which
travels no faster than the fastest characteristic speed of the solution's states (an upper
bound: the reflected wave may be slower). For the mirrored tube the walls' own Riemann
problems (a state against its mirror image) give the waves they start.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..engine.evaluation import default_eta
from ..engine.kernels import Kernel
from ..errors import ConfigError

BOUNDARIES = ("open", "mirrored")
"""The ends of a tube (``boundary``)."""

BOUNDARY_PARAMETER: tuple[str, str] = (
    "open", "tube ends: open (zones of held particles keep the far-field states: the "
            "infinite-tube Riemann problem for any velocities) or mirrored (the periodic box "
            "[0, 2) with the mirror image: reflecting walls)")
"""The tubes' ``boundary`` parameter: ``(default, description)``."""

ZONE_SUPPORTS = 2.6
"""Depth of a held zone in support radii ``H`` of its state (beyond what inflow uses up)."""

Sampler = Callable[[np.ndarray, float, tuple, tuple, float], dict[str, np.ndarray]]
"""``sample(x, t, left, right, x0) -> {"density", "velocity", "pressure", "speed"}``: the
exact solution of the Riemann problem of two states at positions ``x`` and time ``t``, with
``speed`` the largest characteristic speed ``|lambda|`` along x at each point."""


def check_boundary(p: dict[str, Any]) -> str:
    """``p["boundary"]`` checked (:data:`BOUNDARIES`)."""
    b = p["boundary"]
    if b not in BOUNDARIES:
        raise ConfigError(f"boundary must be one of {', '.join(BOUNDARIES)}, got {b!r}")
    return b


def support_radius(p: dict[str, Any], d: int, volume: float) -> float:
    """The support radius ``H = eta V^(1/d)`` of a state whose particles have the volume ``V``
    each (``eta``: ``p["eta"]`` or the kernel's default), for its zone's depth."""
    eta = default_eta(Kernel(p["kernel"], d)) if p["eta"] is None else p["eta"]
    return eta * volume ** (1.0 / d)


def tube_box(boundary: str, width: np.ndarray) -> tuple[np.ndarray, bool | list[bool]]:
    """``(box, periodic)`` of the tube's domain, ``width`` the ``(d - 1,)`` widths across:
    the periodic box ``[0, 2) x width`` (mirrored), or the x axis open and periodic across."""
    d = width.size + 1
    if boundary == "mirrored":
        return np.concatenate([[2.0], width]), True
    return np.array([[0.0] * d, [1.0, *width]]), [False] + [True] * (d - 1)


def zone_width(H: float, inflow: float, t_end: float) -> float:
    """Depth of a held zone: :data:`ZONE_SUPPORTS` support radii ``H`` plus ``inflow * t_end``
    (``inflow >= 0``: the speed at which its particles enter the tube)."""
    return ZONE_SUPPORTS * H + max(inflow, 0.0) * 1.02 * t_end


def segment_count(a: float, b: float, spacing: float) -> int:
    """How many lattice points of about ``spacing`` fill ``[a, b)``."""
    return max(1, int(round((b - a) / spacing)))


@dataclass
class Segment:
    """A stretch ``[a, b)`` of the tube on a lattice of x spacing ``dx``: the state of
    ``side`` (``"left"``/``"right"``), its image (``mirrored``) or a zone of held particles."""

    a: float
    b: float
    dx: float
    side: str
    mirrored: bool = False
    held: bool = False


def segments(x0: float, dx_left: float, dx_right: float, boundary: str,
             zones: tuple[float, float] = (0.0, 0.0)) -> list[Segment]:
    """The stretches of the tube (module docstring). ``dx_left``, ``dx_right``: the x spacings
    asked for; each state's is adjusted to fill its stretch evenly and its zone continues that
    lattice. ``zones``: the depths ``(W_l, W_r)`` of the open tube's zones (rounded up to whole
    lattice spacings)."""
    dl = x0 / segment_count(0.0, x0, dx_left)
    dr = (1.0 - x0) / segment_count(x0, 1.0, dx_right)
    if boundary == "mirrored":
        return [Segment(0.0, x0, dl, "left"), Segment(x0, 1.0, dr, "right"),
                Segment(1.0, 2.0 - x0, dr, "right", mirrored=True),
                Segment(2.0 - x0, 2.0, dl, "left", mirrored=True)]
    kl = max(1, math.ceil(zones[0] / dl - 1e-9))
    kr = max(1, math.ceil(zones[1] / dr - 1e-9))
    return [Segment(-kl * dl, 0.0, dl, "left", held=True), Segment(0.0, x0, dl, "left"),
            Segment(x0, 1.0, dr, "right"), Segment(1.0, 1.0 + kr * dr, dr, "right", held=True)]


def lattice(seg: Segment) -> np.ndarray:
    """The x positions of ``seg``'s lattice (its points ``a + (i + 1/2) dx``)."""
    n = segment_count(seg.a, seg.b, seg.dx)
    return seg.a + (np.arange(n) + 0.5) * (seg.b - seg.a) / n


# ----------------------------------------------------------------------------- validity
def _front(sample: Sampler, left: tuple, right: tuple, x0: float, reach: float
           ) -> tuple[float, float, float]:
    """``(s_lo, s_hi, c_max)`` of the Riemann problem of ``left`` and ``right`` with its
    interface at ``x0``: the speeds of its outermost waves (``nan`` when the states are equal:
    no wave) and the largest characteristic speed in it. ``reach`` bounds the wave speeds."""
    xi = np.linspace(-reach, reach, 200_001)
    sol = sample(x0 + xi, 1.0, left, right, x0)
    keys = ("density", "velocity", "pressure")
    c_max = float(np.nanmax(sol["speed"]))
    far_l = [sol[k][0] for k in keys]
    far_r = [sol[k][-1] for k in keys]
    differs_l = np.zeros(xi.size, dtype=bool)
    differs_r = np.zeros(xi.size, dtype=bool)
    for k, fl, fr in zip(keys, far_l, far_r, strict=True):
        scale = max(abs(fl), abs(fr), 1e-300)
        differs_l |= np.abs(sol[k] - fl) > 1e-12 * scale
        differs_r |= np.abs(sol[k] - fr) > 1e-12 * scale
    if not differs_l.any():
        return math.nan, math.nan, c_max
    s_lo = float(xi[np.flatnonzero(differs_l)[0]])
    s_hi = float(xi[np.flatnonzero(differs_r)[-1]])
    return s_lo, s_hi, c_max


@dataclass
class Validity:
    """Where the exact solution of the infinite tube holds (:func:`valid_interval`): the
    influence of each end (0: left, 1: right) enters the tube's flow at ``t_hit`` at
    ``x_hit``, and its front moves at ``s_first`` until ``t_switch``, at most ``c_max``
    inwards after that."""

    t_hit: tuple[float, float]
    """When something from the left and from the right end first enters the flow (``inf``:
    never before the fan's waves reach no end)."""
    x_hit: tuple[float, float]
    s_first: tuple[float, float]
    t_switch: tuple[float, float]
    c_max: float
    """The largest characteristic speed of the solution's states."""

    def front(self, t: float, end: int) -> float:
        """How far into the tube the influence of ``end`` has come at ``t`` (``-inf`` or
        ``inf`` before it enters)."""
        sign = 1.0 if end == 0 else -1.0
        if not t > self.t_hit[end]:
            return -sign * math.inf
        th, xh, s1, ts = (self.t_hit[end], self.x_hit[end], self.s_first[end],
                          self.t_switch[end])
        if t <= ts:
            return xh + s1 * (t - th)
        return xh + s1 * (ts - th) + sign * self.c_max * (t - ts)

    def interval(self, t: float) -> tuple[float, float]:
        """``(a, b)``: the exact infinite-tube solution holds for ``a < x < b`` at ``t``."""
        return self.front(t, 0), self.front(t, 1)


def valid_interval(sample: Sampler, left: tuple, right: tuple, x0: float, boundary: str,
                   reach: float, mirror: Callable[[tuple], tuple]) -> Validity:
    """Where the exact solution holds (module docstring), for states ``left`` and ``right``
    whose normal velocity is their second entry; ``reach`` bounds the wave speeds;
    ``mirror(state)`` is a state's mirror image (the normal velocity reversed)."""
    s_lo, s_hi, c_max = _front(sample, left, right, x0, reach)
    walls: list[float] = [math.nan, math.nan]  # (the wall waves' inward front speeds)
    if boundary == "mirrored":
        for end, (a, b) in enumerate(((mirror(left), left), (right, mirror(right)))):
            w_lo, w_hi, w_c = _front(sample, a, b, float(end), reach)
            c_max = max(c_max, w_c)
            if not math.isnan(w_lo):
                walls[end] = w_hi if end == 0 else w_lo
    t_hit, x_hit = [math.inf, math.inf], [0.0, 1.0]
    s_first, t_switch = [c_max, -c_max], [math.inf, math.inf]
    fan = (s_lo, s_hi)
    for end, sign in ((0, 1.0), (1, -1.0)):
        s_fan = fan[end]
        if not math.isnan(walls[end]):  # the wall starts a wave at t = 0
            s_w = walls[end]
            t_hit[end], s_first[end] = 0.0, s_w
            x_end = float(end)
            # it meets the fan's outer wave (x0 + s_fan t) when x_end + s_w t = x0 + s_fan t
            if not math.isnan(s_fan) and sign * (s_w - s_fan) > 0.0:
                t_switch[end] = (x0 - x_end) / (s_w - s_fan)
            continue
        if math.isnan(s_fan):  # (equal states: no fan)
            continue
        # the fan reaches an end: fixed (a wall, an inflow zone's edge) or moving with an
        # outflow (x_L = v_l t, x_R = 1 + v_r t) on an open tube
        u_end = 0.0
        if boundary == "open":
            u_end = min(0.0, left[1]) if end == 0 else max(0.0, right[1])
        if sign * (u_end - s_fan) > 0.0:
            t_hit[end] = (float(end) - x0) / (s_fan - u_end)
            x_hit[end] = float(end) + u_end * t_hit[end]
            t_switch[end] = t_hit[end]
    return Validity(tuple(t_hit), tuple(x_hit), tuple(s_first), tuple(t_switch), c_max)


def warn_if_reached(v: Validity, t_end: float, boundary: str, problem: str,
                    stacklevel: int = 4) -> None:
    """Warn when a wave from an end enters the tube's flow before ``t_end`` (:class:`Validity`;
    ``stacklevel`` as :func:`warnings.warn`'s, counted from here: the caller of the problem's
    ``build`` by default)."""
    ends = [(t, side) for t, side in zip(v.t_hit, ("left", "right"), strict=True) if t < t_end]
    if not ends:
        return
    a, b = v.interval(t_end)
    where = (f"holds only for {max(a, 0.0):.3g} < x < {min(b, 1.0):.3g}"
             if a < min(b, 1.0) and max(a, 0.0) < b else "holds nowhere in the tube")
    what = "; ".join(
        (f"the {side} wall starts a wave at t = 0 (a state moving along the mirrored tube)"
         if t == 0.0 else f"a wave reaches the {side} end at t = {t:.3g}") for t, side in ends)
    hint = (" Use boundary = 'open' for a tube with bulk motion." if boundary == "mirrored"
            and any(t == 0.0 for t, _ in ends) else
            " Use a shorter t_end (or a longer tube: another x0).")
    warnings.warn(f"{problem}: {what}; at t_end = {t_end:.3g} the exact infinite-tube solution "
                  f"{where}.{hint}", stacklevel=stacklevel)


def mask_outside(values: dict[str, np.ndarray], x_tube: np.ndarray, interval: tuple[float, float]
                 ) -> dict[str, np.ndarray]:
    """``values`` with NaN where the tube coordinate ``x_tube`` lies outside ``interval``."""
    a, b = interval
    keep = (x_tube > a) & (x_tube < b)
    return {k: np.where(keep, np.asarray(v, dtype=np.float64), np.nan) for k, v in values.items()}
