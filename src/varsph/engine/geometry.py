"""The computational domain: dimension, box and periodic axes, minimum-image displacement.

A domain is also the run's geometry (``docs/engine.md``, "Geometry"): per kernel axis a metric
scale factor turning a coordinate difference into a proper length, and the volume factor
``sqrt(-g)``, both functions of the time coordinate ``t`` passed explicitly. The engine works in
:meth:`Domain.frame` (a Cartesian :class:`Domain` in proper lengths at ``t``) on
:meth:`Domain.to_frame` positions; a formulation divides its kernel-sum density by
:meth:`Domain.density_factor`. :class:`Domain` itself is Cartesian (all factors 1, ``frame`` is
the domain itself); :class:`MetricDomain` carries other factors, :func:`milne` builds Milne
coordinates (``SPEC_MILNE.md`` §2, §3.1) and :func:`geometry_from_dict` reads either back.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numba as nb
import numpy as np

from ..errors import ConfigError, StateError


class Domain:
    """Dimension, box and boundary type of each axis.

    Parameters
    ----------
    dimension:
        1, 2 or 3.
    box:
        ``None`` (no box: all axes open), a sequence of ``d`` box lengths (lower corner at the
        origin), or a ``(2, d)`` array ``[lower corner, upper corner]``. Length units.
    periodic:
        ``True``/``False`` for all axes, or a sequence of ``d`` booleans. A periodic axis needs a box.
        Open axes ignore the box: particles move freely there.
    """

    def __init__(
        self,
        dimension: int,
        box: Sequence[float] | np.ndarray | None = None,
        periodic: bool | Sequence[bool] = False,
    ) -> None:
        if dimension not in (1, 2, 3) or isinstance(dimension, bool):
            raise ConfigError(f"dimension must be 1, 2 or 3, got {dimension!r}")
        d = int(dimension)
        self.dimension = d
        if isinstance(periodic, (bool, np.bool_, int)) and not isinstance(periodic, np.ndarray):
            per = np.full(d, bool(periodic))
        else:
            per = np.asarray(periodic, dtype=bool).ravel()
            if per.size != d:
                raise ConfigError(f"periodic needs {d} entries (one per axis), got {per.size}")
        self.periodic = per
        if box is None:
            if per.any():
                raise ConfigError("periodic axes need a box (box=None was given)")
            self.lower = np.zeros(d)
            self.upper = np.full(d, np.inf)
        else:
            b = np.asarray(box, dtype=np.float64)
            if b.shape == (d,):
                lower, upper = np.zeros(d), b.copy()
            elif b.shape == (2, d):
                lower, upper = b[0].copy(), b[1].copy()
            else:
                raise ConfigError(f"box must have shape ({d},) or (2, {d}), got {b.shape}")
            if not np.all(np.isfinite(lower)) or np.any(~np.isfinite(upper) & per):
                raise ConfigError(f"box corners must be finite, got {b.tolist()}")
            if np.any(upper <= lower):
                raise ConfigError(f"box lengths must be positive, got {(upper - lower).tolist()}")
            self.lower, self.upper = lower, upper
        self.length = np.where(per, self.upper - self.lower, np.inf)

    @property
    def box(self) -> np.ndarray:
        """``(2, d)`` array of the lower and upper box corners (``inf`` upper for open axes)."""
        return np.stack([self.lower, self.upper])

    @property
    def periodic_int(self) -> np.ndarray:
        """Periodic flags as an int64 array, for compiled code."""
        return self.periodic.astype(np.int64)

    def check_inside(self, positions: np.ndarray) -> None:
        """Raise :class:`StateError` naming the first particle outside a periodic box."""
        for k in np.flatnonzero(self.periodic):
            x = positions[:, k]
            bad = np.flatnonzero((x < self.lower[k]) | (x >= self.upper[k]))
            if bad.size:
                i = int(bad[0])
                raise StateError(
                    f"particle {i} lies outside the periodic box along axis {k}: "
                    f"x={x[i]!r} not in [{self.lower[k]}, {self.upper[k]})"
                )

    def wrap(self, positions: np.ndarray) -> None:
        """Map positions ``(N, d)`` on periodic axes back into ``[lower, upper)`` in place."""
        if self.periodic.any():
            _wrap(positions, self.lower, self.length, self.upper, self.periodic_int)

    def displacement(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Minimum-image displacement ``a - b`` (arrays of shape ``(..., d)``)."""
        dx = np.asarray(a, dtype=np.float64) - np.asarray(b, dtype=np.float64)
        L = np.where(self.periodic, self.length, 1.0)
        return np.where(self.periodic, dx - L * np.round(dx / L), dx)

    def to_dict(self) -> dict:
        """Plain description for snapshots and configuration files."""
        return {
            "dimension": self.dimension,
            "lower": self.lower.tolist(),
            "upper": self.upper.tolist(),
            "periodic": self.periodic.tolist(),
        }

    # -- geometry (Cartesian: every factor 1, the frame is the domain itself) ---------------

    @property
    def time_dependent(self) -> bool:
        """Whether a factor depends on the time coordinate (``False``: Cartesian)."""
        return False

    def scale_factors(self, t: float) -> np.ndarray:
        """``(d,)`` per kernel axis, the factor turning a coordinate difference into a proper
        length at time ``t`` (dimensionless for a length coordinate; Cartesian: ones)."""
        return np.ones(self.dimension)

    def volume_factor(self, t: float) -> float:
        """``sqrt(-g)`` at time ``t`` of the coordinates, with the axes the kernel does not see
        integrated out (Cartesian: 1.0)."""
        return 1.0

    def density_factor(self, t: float) -> float:
        """``volume_factor(t) / prod(scale_factors(t))``: a kernel-sum density (per unit volume
        of the frame) divided by it is the lab density ``N`` (per proper volume), the density
        that ``volume_factor(t)`` turns into the conserved coordinate density ``sigma*`` (SPEC_MILNE
        §2.1: ``N = sigma*/tau``, §3.1). Cartesian: exactly 1.0."""
        return float(self.volume_factor(t) / np.prod(self.scale_factors(t)))

    def frame(self, t: float) -> Domain:
        """The Cartesian :class:`Domain` in proper lengths at time ``t`` in which the engine
        (neighbour search, H solve, passes) works: box corners scaled per axis by
        :meth:`scale_factors`, the same periodic axes. A Cartesian domain returns itself."""
        return self

    def to_frame(self, positions: np.ndarray, t: float) -> np.ndarray:
        """``(N, d)`` coordinates -> positions in :meth:`frame` at time ``t`` (proper lengths).
        A Cartesian domain returns ``positions`` itself (the same object, no copy)."""
        return positions

    def from_frame(self, positions: np.ndarray, t: float) -> np.ndarray:
        """The inverse of :meth:`to_frame` (the same object for a Cartesian domain)."""
        return positions

    def __repr__(self) -> str:
        return (f"Domain(dimension={self.dimension}, box={self.box.tolist()}, "
                f"periodic={self.periodic.tolist()})")


ScaleFactors = Callable[[float], Sequence[float] | np.ndarray] | Sequence[float] | np.ndarray
"""Per-axis scale factors: ``d`` constants, or a function of the time coordinate returning them."""
VolumeFactor = Callable[[float], float] | float
"""The volume factor ``sqrt(-g)``: a constant, or a function of the time coordinate."""


class MetricDomain(Domain):
    """A :class:`Domain` in coordinates with a diagonal metric: per-axis scale factors and a
    volume factor, each constant or a function of the time coordinate ``t``.

    The box, periodic axes and the inherited :class:`Domain` methods (``wrap``,
    ``check_inside``, ``displacement``, ``to_dict``'s keys) are in coordinates; the engine works
    in :meth:`frame`, where lengths are proper lengths.

    Parameters
    ----------
    dimension, box, periodic:
        As :class:`Domain` (coordinate units per axis).
    scale_factors:
        ``d`` finite positive constants, or a callable ``t -> d`` of them: per kernel axis, the
        factor turning a coordinate difference into a proper length (Milne's rapidity axis:
        ``tau`` for the metric kernel). ``None``: ones.
    volume_factor:
        ``sqrt(-g)`` of the coordinates with the axes the kernel does not see integrated out: a
        finite positive constant or a callable ``t -> float``.
    name:
        The metric's name, recorded by :meth:`to_dict`.
    parameters:
        The constant (JSON-able) parameters :meth:`to_dict` records, from which the factory
        registered under ``name`` rebuilds the geometry (:func:`geometry_from_dict`). ``None``:
        the constant factors themselves (empty if either is a callable).

    Factors are checked when given (constants) or when evaluated (callables, the message
    naming ``t``); a bad one raises :class:`ConfigError` naming the parameter.
    """

    def __init__(
        self,
        dimension: int,
        box: Sequence[float] | np.ndarray | None = None,
        periodic: bool | Sequence[bool] = False,
        *,
        scale_factors: ScaleFactors | None = None,
        volume_factor: VolumeFactor = 1.0,
        name: str = "scaled",
        parameters: Mapping[str, Any] | None = None,
    ) -> None:
        super().__init__(dimension, box=box, periodic=periodic)
        if not isinstance(name, str) or not name:
            raise ConfigError(f"name must be a non-empty string, got {name!r}")
        self.name = name
        d = self.dimension
        self._scales: Callable[[float], Any] | None = None
        self._scale_const: np.ndarray | None = None
        if scale_factors is None:
            self._scale_const = np.ones(d)
        elif callable(scale_factors):
            self._scales = scale_factors
        else:
            self._scale_const = self._checked_scales(scale_factors, None)
        self._volume: Callable[[float], Any] | None = None
        self._volume_const: float | None = None
        if callable(volume_factor):
            self._volume = volume_factor
        else:
            self._volume_const = self._checked_volume(volume_factor, None)
        if parameters is None:
            parameters = {}
            if self._scales is None and self._volume is None:
                parameters = {"scale_factors": self._scale_const.tolist(),
                              "volume_factor": self._volume_const}
        self.parameters: dict[str, Any] = dict(parameters)
        self._frame: tuple[float | None, Domain] | None = None
        if self._scales is None:  # one frame for every t
            self._frame = (None, self._scaled_domain(self._scale_const))

    def _checked_scales(self, value: Any, t: float | None) -> np.ndarray:
        where = "scale_factors" if t is None else f"scale_factors(t={t!r})"
        d = self.dimension
        try:
            s = np.asarray(value, dtype=np.float64)
        except (TypeError, ValueError):
            raise ConfigError(f"{self.name} geometry: {where} must be {d} numbers, "
                              f"got {value!r}") from None
        if s.shape != (d,):
            raise ConfigError(f"{self.name} geometry: {where} must have shape ({d},) "
                              f"(one per axis), got shape {s.shape}: {s.tolist()}")
        if not np.all(np.isfinite(s) & (s > 0)):
            raise ConfigError(f"{self.name} geometry: {where} must be finite and > 0, "
                              f"got {s.tolist()}")
        return s.copy()

    def _checked_volume(self, value: Any, t: float | None) -> float:
        where = "volume_factor" if t is None else f"volume_factor(t={t!r})"
        try:
            v = float(np.asarray(value, dtype=np.float64).item())
        except (TypeError, ValueError):
            raise ConfigError(f"{self.name} geometry: {where} must be one number, "
                              f"got {value!r}") from None
        if not (np.isfinite(v) and v > 0):
            raise ConfigError(f"{self.name} geometry: {where} must be finite and > 0, got {v!r}")
        return v

    def _scaled_domain(self, s: np.ndarray) -> Domain:
        return Domain(self.dimension, box=np.stack([self.lower * s, self.upper * s]),
                      periodic=self.periodic.copy())

    @property
    def time_dependent(self) -> bool:
        """Whether a scale factor or the volume factor is a function of ``t``."""
        return self._scales is not None or self._volume is not None

    def scale_factors(self, t: float) -> np.ndarray:
        """``(d,)`` scale factors at time ``t`` (a new array; checked: finite, > 0)."""
        if self._scales is None:
            return self._scale_const.copy()
        return self._checked_scales(self._scales(t), t)

    def volume_factor(self, t: float) -> float:
        """``sqrt(-g)`` at time ``t`` (checked: finite, > 0)."""
        if self._volume is None:
            return self._volume_const
        return self._checked_volume(self._volume(t), t)

    def frame(self, t: float) -> Domain:
        """The Cartesian :class:`Domain` at time ``t``: box corners times the scale factors,
        the same periodic axes. Built once for constant scale factors, else cached for the
        last ``t`` (the same object while ``t`` repeats)."""
        cached = self._frame
        if cached is not None and (cached[0] is None or cached[0] == t):
            return cached[1]
        fr = self._scaled_domain(self.scale_factors(t))
        self._frame = (t, fr)
        return fr

    def _positions(self, positions: np.ndarray) -> np.ndarray:
        pos = np.asarray(positions, dtype=np.float64)
        if pos.ndim == 0 or pos.shape[-1] != self.dimension:
            raise StateError(f"positions must have shape (N, {self.dimension}), "
                             f"got {pos.shape}")
        return pos

    def to_frame(self, positions: np.ndarray, t: float) -> np.ndarray:
        """``(N, d)`` coordinates -> positions in :meth:`frame` at ``t`` (each axis times its
        scale factor; a new array, or ``positions`` itself where every factor is 1). A periodic
        coordinate inside the box stays inside the frame's box: one that the product rounds onto
        the frame's upper corner is put at its lower corner (the same image)."""
        s = self.scale_factors(t)
        if np.all(s == 1.0):
            return positions
        pos = self._positions(positions)
        fr = self.frame(t)
        return _onto_box(pos * s, pos, self.upper, fr.lower, fr.upper, self.periodic)

    def from_frame(self, positions: np.ndarray, t: float) -> np.ndarray:
        """Positions in :meth:`frame` at ``t`` -> coordinates (each axis divided by its scale
        factor; the inverse of :meth:`to_frame` to rounding)."""
        s = self.scale_factors(t)
        if np.all(s == 1.0):
            return positions
        pos = self._positions(positions)
        fr = self.frame(t)
        return _onto_box(pos / s, pos, fr.upper, self.lower, self.upper, self.periodic)

    def to_dict(self) -> dict:
        """:meth:`Domain.to_dict` (the coordinate box) plus ``"metric"``: the metric's
        ``name`` and its constant ``parameters`` (callables are not recorded)."""
        out = super().to_dict()
        out["metric"] = {"name": self.name, "parameters": dict(self.parameters)}
        return out

    def __repr__(self) -> str:
        return (f"MetricDomain(name={self.name!r}, dimension={self.dimension}, "
                f"box={self.box.tolist()}, periodic={self.periodic.tolist()}, "
                f"parameters={self.parameters!r})")


def _onto_box(out: np.ndarray, src: np.ndarray, src_upper: np.ndarray, lower: np.ndarray,
              upper: np.ndarray, periodic: np.ndarray) -> np.ndarray:
    """``out`` (positions mapped from ``src``) with every periodic value that rounded onto or
    above ``upper`` from a source below ``src_upper`` put at ``lower`` (its image)."""
    for k in np.flatnonzero(periodic):
        col = out[..., k]
        col[(col >= upper[k]) & (src[..., k] < src_upper[k])] = lower[k]
    return out


MILNE_KERNELS = ("metric", "coordinate")
"""The 3+1-D Milne kernel distances of SPEC_MILNE §3.1 (use ``coordinate``, §3.4)."""


def _milne_volume(tau: float) -> float:
    """Milne ``sqrt(-g) = tau``."""
    return tau


def _milne_metric_scales(tau: float) -> tuple[float, float, float]:
    """Axis scales ``(1, 1, tau)`` of the 3+1-D metric kernel (proper distance)."""
    return (1.0, 1.0, tau)


def milne(
    dimension: int,
    box: Sequence[float] | np.ndarray | None = None,
    periodic: bool | Sequence[bool] = False,
    kernel: str = "coordinate",
    length: float = 1.0,
) -> MetricDomain:
    """Milne coordinates, the time coordinate ``t`` being ``tau`` [fm].

    ``dimension`` 2 (boost invariant, axes ``(x, y)``, SPEC_MILNE §2): scale factors
    ``(1, 1)``, volume factor ``tau`` (so ``density_factor(tau) = tau``: ``N = sigma*/tau``).
    ``dimension`` 3 (axes ``(x, y, eta_s)``, §3.1): scale factors ``(1, 1, m)`` and volume
    factor ``tau``, with ``m = tau`` for ``kernel="metric"`` (proper distance;
    ``density_factor = 1``) or ``m = length`` (``lambda`` [fm], a fixed length) for
    ``kernel="coordinate"`` (``density_factor = tau / lambda``). ``box`` and ``periodic`` as
    :class:`Domain`, in coordinates (``eta_s`` dimensionless). ``kernel`` and ``length`` do not
    enter the 2-D geometry.
    """
    if dimension not in (2, 3) or isinstance(dimension, bool):
        raise ConfigError(f"milne: dimension must be 2 or 3, got {dimension!r}")
    if kernel not in MILNE_KERNELS:
        raise ConfigError(f"milne: kernel must be one of {list(MILNE_KERNELS)}, got {kernel!r}")
    scales: ScaleFactors
    params: dict[str, Any] = {}
    if dimension == 2:
        scales = (1.0, 1.0)
    elif kernel == "metric":
        scales = _milne_metric_scales
        params = {"kernel": kernel}
    else:
        lam = float(length)
        if not (np.isfinite(lam) and lam > 0):
            raise ConfigError(f"milne: length must be finite and > 0, got {length!r}")
        scales = (1.0, 1.0, lam)
        params = {"kernel": kernel, "length": lam}
    return MetricDomain(dimension, box=box, periodic=periodic, scale_factors=scales,
                        volume_factor=_milne_volume, name="milne", parameters=params)


_FACTORIES: dict[str, Callable[..., MetricDomain]] = {"milne": milne}
"""Metric name -> ``factory(dimension, box=, periodic=, **parameters)`` for
:func:`geometry_from_dict`."""


def geometry_from_dict(data: Mapping[str, Any]) -> Domain:
    """The geometry described by ``to_dict()`` output: a plain :class:`Domain` where there is
    no ``"metric"`` entry (every Cartesian description, as written before geometries), else the
    :class:`MetricDomain` its ``name`` and ``parameters`` rebuild (:func:`milne`, or constant
    ``scale_factors`` and ``volume_factor``). Raises :class:`ConfigError` for a metric that
    cannot be rebuilt (one of callables without a factory)."""
    try:
        dimension = int(data["dimension"])
        lower = np.array(data["lower"], dtype=np.float64)
        upper = np.array(data["upper"], dtype=np.float64)
        periodic = data["periodic"]
    except KeyError as e:
        raise ConfigError(f"domain description lacks {e.args[0]!r}") from None
    box = np.stack([lower, upper])
    metric = data.get("metric")
    if metric is None:
        return Domain(dimension, box=box, periodic=periodic)
    name = metric.get("name")
    params = dict(metric.get("parameters") or {})
    if name in _FACTORIES:
        try:
            return _FACTORIES[name](dimension, box=box, periodic=periodic, **params)
        except TypeError as e:
            raise ConfigError(f"bad parameters of the {name!r} geometry {params!r}: {e}") from None
    if set(params) == {"scale_factors", "volume_factor"}:
        return MetricDomain(dimension, box=box, periodic=periodic,
                            scale_factors=params["scale_factors"],
                            volume_factor=params["volume_factor"], name=str(name))
    raise ConfigError(f"geometry {name!r} cannot be rebuilt from its description "
                      f"(parameters {params!r}): known metrics {sorted(_FACTORIES)}, or constant "
                      f"scale_factors and volume_factor")


@nb.njit(cache=True, parallel=True)
def _wrap(pos, lower, length, upper, periodic):
    for i in nb.prange(pos.shape[0]):
        for k in range(pos.shape[1]):
            if periodic[k]:
                x = (pos[i, k] - lower[k]) % length[k]
                if x >= length[k]:  # the remainder of a tiny negative number can round up to L
                    x = 0.0
                x += lower[k]
                if x >= upper[k]:  # adding the lower corner back can round up to the upper one
                    x = lower[k]
                pos[i, k] = x


@nb.njit(cache=True, inline="always")
def nearest_image(dx: float, length: float, inv_length: float) -> float:
    """The minimum image of a separation ``dx`` along a periodic axis of ``length`` (with
    ``inv_length = 1 / length``), without branches; ``length = inv_length = 0`` on an open axis
    leaves ``dx`` unchanged (the form the pair loops vectorise)."""
    return dx - length * np.floor(dx * inv_length + 0.5)


@nb.njit(cache=True, inline="always")
def min_image(pos: np.ndarray, i: int, j: int, length: np.ndarray, periodic: np.ndarray,
              dx: np.ndarray) -> float:
    """Fill ``dx`` with the minimum-image ``r_i - r_j`` and return its norm (compiled)."""
    r2 = 0.0
    for k in range(pos.shape[1]):
        t = pos[i, k] - pos[j, k]
        # (the division only for the few pairs across a periodic boundary)
        if periodic[k] and abs(t) > 0.5 * length[k]:
            t -= length[k] * np.floor(t / length[k] + 0.5)
        dx[k] = t
        r2 += t * t
    return np.sqrt(r2)
