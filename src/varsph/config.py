"""Run configuration: TOML files, ``--set`` overrides, validation, and the commented default file.

A configuration file has one table per section::

    [problem]            # name and the problem's own parameters (``varsph list -v``)
    name = "shock_tube"
    n_left = 400
    [formulation]        # kernel, reference (volume weight), eta, gamma
    [dissipation]        # viscosity on/off, alpha_min, alpha_max, switch, alpha_u
    [integrator]         # courant, dt
    [output]             # dir, snapshots, times, interval
    [run]                # t_end, max_steps, diagnostics_every, progress, log_every,
                         # checkpoint_every
    [monitor]            # conservation monitor: enabled, every, momentum, angular_momentum, energy

Every key is optional. ``--set KEY=VALUE`` overrides a key given as ``section.key`` or, when the
name is unique, as the bare ``key`` (``--set n_left=800``). Unknown sections and keys, wrong types
and out-of-range values raise :class:`~varsph.errors.ConfigError` with the offending key named
(and a did-you-mean suggestion for misspellings). :func:`default_toml` writes the fully commented
default file of a problem (``varsph config PROBLEM``).
"""

from __future__ import annotations

import ast
import math
import re
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from . import problems
from .errors import ConfigError, unknown_name
from .problems._base import COMMON, Problem, coerce
from .simulation import set_run_config_resolver

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

SECTIONS = ("problem", "formulation", "dissipation", "integrator", "output", "run", "monitor")
"""The tables of a configuration file, in the order :func:`default_toml` writes them."""

SECTION_DOCS = {
    "problem": "the problem and its own parameters (`varsph list -v`)",
    "formulation": "kernel, volume weight and equation of state",
    "dissipation": "artificial viscosity and conductivity (SPEC §7)",
    "integrator": "time integration (SPEC §8)",
    "output": "snapshots (HDF5) and diagnostics, written to `dir`",
    "run": "run control",
    "monitor": "run-time conservation monitor: stop when a drift exceeds its threshold",
}

# Where the problem parameters (flat names, as the problem builders take them) live in the file.
_PARAM_SECTION = {
    "kernel": "formulation", "reference": "formulation", "eta": "formulation", "gamma": "formulation",
    "base": "formulation", "f": "formulation",
    "viscosity": "dissipation", "alpha_min": "dissipation", "alpha_max": "dissipation",
    "switch": "dissipation", "alpha_u": "dissipation",
    "courant": "integrator", "snapshots": "output", "t_end": "run",
}

PROGRESS_MODES = ("auto", "bar", "log", "off")


def _positive(name: str, v: float) -> None:
    if not (math.isfinite(v) and v > 0):
        raise ConfigError(f"{name} must be positive and finite, got {v!r}")


def _non_negative(name: str, v: float) -> None:
    if not (math.isfinite(v) and v >= 0):
        raise ConfigError(f"{name} must be finite and >= 0, got {v!r}")


def _at_least_one(name: str, v: int) -> None:
    if v < 1:
        raise ConfigError(f"{name} must be >= 1, got {v!r}")


def _progress_mode(name: str, v: str) -> None:
    if v not in PROGRESS_MODES:
        raise unknown_name(f"value of {name}", v, PROGRESS_MODES)


def _optional_positive(name: str, v: float | None) -> None:
    if v is not None:
        _positive(name, v)


_DURATION_UNITS = {
    "s": 1.0, "sec": 1.0, "secs": 1.0, "second": 1.0, "seconds": 1.0,
    "m": 60.0, "min": 60.0, "mins": 60.0, "minute": 60.0, "minutes": 60.0,
    "h": 3600.0, "hr": 3600.0, "hrs": 3600.0, "hour": 3600.0, "hours": 3600.0,
    "d": 86400.0, "day": 86400.0, "days": 86400.0,
}
_DURATION_PART = re.compile(r"\s*(\d+(?:\.\d*)?|\.\d+)\s*([a-z]+)\s*")
_DURATION_FORMS = ('a number of seconds (1800), or numbers with units s, min, h, d '
                   '("90s", "30min", "2h", "1h30min"); 0 or "" turns it off')


def parse_duration(name: str, value: Any) -> float:
    """A wall-clock duration in seconds from a configuration value.

    ``value`` is a number of seconds (``1800``, ``"1800"``, ``"1e3"``) or a string of numbers
    with units, summed: ``"90s"``, ``"30min"``, ``"2h"``, ``"1h30min"``, ``"1h 30m"``, ``"1.5d"``
    (units ``s``/``sec``/``seconds``, ``m``/``min``/``minutes``, ``h``/``hr``/``hours``,
    ``d``/``days``; case and spaces do not matter). ``0``, ``""``, ``"off"`` and ``"none"`` give
    ``0.0`` (off). Anything else, negative or non-finite values raise :class:`ConfigError`
    naming ``name`` (the key, e.g. ``"run.checkpoint_every"``) and the accepted forms.
    """
    def bad(why: str = "") -> ConfigError:
        return ConfigError(f"{name} must be a wall-clock duration{why}: {_DURATION_FORMS}; "
                           f"got {value!r}")

    if isinstance(value, bool):
        raise bad()
    if isinstance(value, (int, float)):
        seconds = float(value)
    elif isinstance(value, str):
        text = value.strip().lower()
        if text in ("", "off", "none"):
            return 0.0
        try:
            seconds = float(text)  # (plain seconds)
        except ValueError:
            seconds, pos = 0.0, 0
            while pos < len(text):
                m = _DURATION_PART.match(text, pos)
                if m is None or m.group(2) not in _DURATION_UNITS:
                    raise bad() from None
                seconds += float(m.group(1)) * _DURATION_UNITS[m.group(2)]
                pos = m.end()
    else:
        raise bad()
    if not math.isfinite(seconds):
        raise bad(" (finite)")
    if seconds < 0:
        raise bad(" (>= 0)")
    return seconds


# Run-control keys: section -> key -> (default, description, check). ``None`` defaults are
# optional numbers ("auto"); list defaults are lists of numbers.
RUN_KEYS: dict[str, dict[str, tuple[Any, str, Any]]] = {
    "integrator": {
        "dt": (None, "fixed time step; auto: the CFL step with `courant`", _optional_positive),
    },
    "output": {
        "dir": ("", "output folder; empty: runs/PROBLEM", None),
        "times": ([], "snapshot times; when not empty, replaces `snapshots`", None),
        "interval": (0.0, "time between snapshots; when > 0, replaces `snapshots`", _non_negative),
    },
    "run": {
        "max_steps": (0, "stop with an error after this many steps (0: no limit)", _non_negative),
        "diagnostics_every": (1, "record the conserved totals every this many steps", _at_least_one),
        "progress": ("auto", "auto (a bar on a terminal, log lines otherwise), bar, log or off",
                     _progress_mode),
        "log_every": (10.0, "seconds between progress lines in the log", _positive),
        "checkpoint_every": ("0", "wall-clock time between restart points `checkpoint.h5` "
                             "(\"30min\", \"2h\", \"1h30min\", \"90s\" or seconds; 0: off)",
                             parse_duration),
    },
    "monitor": {
        "enabled": (True, "check the drifts while running; false turns the monitor off", None),
        "every": (10, "check every this many steps", _at_least_one),
        "momentum": (1e-8, "largest |P - P0| / max(sum|p|, sqrt(2 M E))", _positive),
        "angular_momentum": (1e-8, "largest relative drift of L (checked only without periodic axes)",
                             _positive),
        "energy": (1e-2, "largest |E - E0| / |E0|", _positive),
    },
}


def _coerce_times(name: str, value: Any) -> list[float]:
    if isinstance(value, (str, bytes)) or not isinstance(value, Sequence):
        raise ConfigError(f"{name} must be a list of numbers, got {value!r}")
    out = [coerce(name, v, 0.0) for v in value]
    for t in out:
        _positive(name, t)
    if any(b <= a for a, b in zip(out, out[1:], strict=False)):
        raise ConfigError(f"{name} must be increasing, got {out!r}")
    return out


def _coerce_run_key(section: str, key: str, value: Any) -> Any:
    default, _, check = RUN_KEYS[section][key]
    name = f"{section}.{key}"
    if isinstance(default, list):
        return _coerce_times(name, value)
    if check is parse_duration:  # (a string with units or a number of seconds, kept as given)
        parse_duration(name, value)
        return value.strip() if isinstance(value, str) else float(value)
    v = coerce(name, value, default)
    if check is not None:
        check(name, v)
    return v


def parameter_section(problem: Problem, key: str) -> str:
    """The section a problem parameter (flat name) is written in."""
    return _PARAM_SECTION.get(key, "problem")


def _known_keys(problem: Problem) -> dict[str, dict[str, Any]]:
    """section -> key -> default, for ``problem``."""
    known: dict[str, dict[str, Any]] = {s: {} for s in SECTIONS}
    known["problem"]["name"] = problem.name
    for k, v in problem.defaults.items():
        known[parameter_section(problem, k)][k] = v
    for s, keys in RUN_KEYS.items():
        for k, (default, _, _) in keys.items():
            known[s][k] = default
    return known


def parse_set(items: Sequence[str]) -> dict[str, Any]:
    """``["key=value", ...]`` to a dict; values are Python/TOML literals or plain strings."""
    out: dict[str, Any] = {}
    for item in items:
        if not isinstance(item, str) or "=" not in item:
            raise ConfigError(f"--set expects key=value, got {item!r}")
        key, value = item.split("=", 1)
        key = key.strip()
        if not key:
            raise ConfigError(f"--set expects key=value, got {item!r}")
        text = value.strip()
        low = text.lower()
        if low in ("true", "false"):
            out[key] = low == "true"
            continue
        try:
            out[key] = ast.literal_eval(text)
        except (ValueError, SyntaxError, TypeError, MemoryError, RecursionError):
            out[key] = text
    return out


def read_toml(path: str | Path) -> dict[str, Any]:
    """Parse a TOML file; unreadable files and syntax errors raise :class:`ConfigError`."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as e:
        raise ConfigError(f"cannot read configuration file {path}: {e}") from None
    return parse_toml(text, str(path))


def parse_toml(text: str, source: str = "<string>") -> dict[str, Any]:
    """Parse TOML text; a syntax error raises :class:`ConfigError` naming ``source``."""
    try:
        return tomllib.loads(text)
    except (tomllib.TOMLDecodeError, ValueError, TypeError, RecursionError) as e:
        raise ConfigError(f"{source}: invalid TOML: {e}") from None


@dataclass
class RunConfig:
    """A resolved, validated run configuration.

    ``params`` is the flat parameter dict the problem builder takes; ``settings`` holds the
    run-control sections (``integrator.dt``, ``output``, ``run``, ``monitor``).
    """

    problem: str
    params: dict[str, Any]
    settings: dict[str, dict[str, Any]] = field(default_factory=dict)

    def get(self, section: str, key: str) -> Any:
        return self.settings[section][key]

    @property
    def output_dir(self) -> Path:
        d = self.settings["output"]["dir"]
        return Path(d) if d else Path("runs") / self.problem

    def snapshot_times(self, t0: float = 0.0) -> list[float]:
        """Absolute snapshot times after ``t0``, ending at ``t_end`` (empty: no snapshots)."""
        import numpy as np

        t_end = float(self.params["t_end"])
        out = self.settings["output"]
        close = 1e-12 * max(1.0, abs(t_end))
        if out["times"]:
            return [t for t in out["times"] if t0 + close < t < t_end - close] + [t_end]
        if out["interval"] > 0:
            k = int(math.floor((t_end - t0) / out["interval"] + 1e-9))
            times = [t0 + i * out["interval"] for i in range(1, k + 1)]
            return [t for t in times if t < t_end - close] + [t_end]
        n = int(self.params["snapshots"])
        return [float(t) for t in np.linspace(t0, t_end, n + 1)[1:]] if n > 0 else []

    def to_dict(self) -> dict[str, dict[str, Any]]:
        """The configuration as nested sections (what :func:`to_toml` writes)."""
        problem = problems.get(self.problem)
        out: dict[str, dict[str, Any]] = {s: {} for s in SECTIONS}
        out["problem"]["name"] = self.problem
        for k, v in self.params.items():
            out[parameter_section(problem, k)][k] = v
        for s, keys in self.settings.items():
            out[s].update(keys)
        return out


def resolve(doc: Mapping[str, Any] | None = None, overrides: Mapping[str, Any] | None = None,
            problem: str | None = None) -> RunConfig:
    """Validate a parsed configuration ``doc`` with ``overrides`` (``--set``) applied.

    ``problem`` (the command line's positional name) takes precedence over ``[problem] name``;
    the default problem is used when neither is given.
    """
    doc = dict(doc or {})
    overrides = dict(overrides or {})
    for s in doc:
        if s not in SECTIONS:
            raise unknown_name("section", s, SECTIONS)
        if not isinstance(doc[s], Mapping):
            raise ConfigError(f"[{s}] must be a table of key = value pairs, got {doc[s]!r}")
    name = problem
    for key in ("problem.name", "name"):
        if key in overrides:
            name = overrides.pop(key)
    if name is None:
        name = doc.get("problem", {}).get("name", problems.DEFAULT)
    if not isinstance(name, str):
        raise ConfigError(f"problem.name must be a string, got {name!r}")
    prob = problems.get(name)
    known = _known_keys(prob)
    flat: dict[tuple[str, str], Any] = {}
    for s, table in doc.items():
        for k, v in table.items():
            if k not in known[s]:
                raise unknown_name(f"key in [{s}]", k, known[s])
            if s == "problem" and k == "name":
                continue
            flat[(s, k)] = v
    owners: dict[str, list[str]] = {}
    for s, keys in known.items():
        for k in keys:
            owners.setdefault(k, []).append(s)
    for key, v in overrides.items():
        if not isinstance(key, str):
            raise ConfigError(f"--set key must be a string, got {key!r}")
        if "." in key:
            s, k = key.split(".", 1)
            if s not in SECTIONS:
                raise unknown_name("section", s, SECTIONS)
            if k not in known[s]:
                raise unknown_name(f"key in [{s}]", k, known[s])
        else:
            places = [s for s in owners.get(key, []) if not (s == "problem" and key == "name")]
            if not places:
                import difflib

                everything = [f"{s}.{k}" for s, ks in known.items() for k in ks] + list(owners)
                close = difflib.get_close_matches(key, everything, n=1)
                hint = f" Did you mean {close[0]!r}?" if close else ""
                raise ConfigError(f"unknown --set key {key!r} for problem {name!r}.{hint} "
                                  f"`varsph config {name}` lists every key")
            if len(places) > 1:
                raise ConfigError(f"--set key {key!r} is ambiguous; use one of "
                                  + ", ".join(f"{s}.{key}" for s in places))
            s, k = places[0], key
        flat[(s, k)] = v
    params = {k: v for (s, k), v in flat.items() if s not in RUN_KEYS or k not in RUN_KEYS[s]}
    resolved = prob.resolve(**params)
    settings: dict[str, dict[str, Any]] = {}
    for s, keys in RUN_KEYS.items():
        settings[s] = {}
        for k, (default, _, _) in keys.items():
            value = flat.get((s, k), default)
            settings[s][k] = _coerce_run_key(s, k, value) if (s, k) in flat else (
                list(default) if isinstance(default, list) else default)
    cfg = RunConfig(problem=name, params=resolved, settings=settings)
    _check_times(cfg)
    return cfg


def _check_times(cfg: RunConfig) -> None:
    t_end = cfg.params.get("t_end")
    if not isinstance(t_end, (int, float)) or not (math.isfinite(t_end) and t_end > 0):
        raise ConfigError(f"run.t_end must be positive and finite, got {t_end!r}")
    snaps = cfg.params.get("snapshots", 0)
    if not isinstance(snaps, int) or snaps < 0:
        raise ConfigError(f"output.snapshots must be an integer >= 0, got {snaps!r}")
    times = cfg.settings["output"]["times"]
    if times and times[-1] > t_end * (1 + 1e-12):
        raise ConfigError(f"output.times go beyond run.t_end={t_end}: {times!r}")


def load(path: str | Path | None = None, overrides: Mapping[str, Any] | None = None,
         problem: str | None = None) -> RunConfig:
    """Read ``path`` (or nothing) and resolve it with ``overrides``; see :func:`resolve`."""
    doc = read_toml(path) if path is not None else {}
    return resolve(doc, overrides, problem)


def problem_sections(problem: str, params: Mapping[str, Any]) -> dict[str, dict[str, Any]]:
    """The configuration-file sections of ``problem`` built with the flat parameters ``params``
    (what :meth:`Simulation.config` stores as ``run_config`` for a problem built from Python);
    raises :class:`ConfigError` as :func:`resolve` does."""
    return resolve(overrides=params, problem=problem).to_dict()


# Simulation.config() needs this module's resolution, but this module sits above the simulation
# (through the problems), so the simulation is handed the function instead of importing it.
set_run_config_resolver(problem_sections)


# ---------------------------------------------------------------------------- writing TOML
def _toml_value(v: Any) -> str:
    if v is None:
        return '"auto"'
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        if math.isnan(v):
            return "nan"
        return repr(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    s = str(v).replace("\\", "\\\\").replace('"', '\\"')
    return f'"{s}"'


def _doc_of(problem: Problem, section: str, key: str) -> str:
    if section == "problem" and key == "name":
        return "problem name (`varsph list`)"
    if section in RUN_KEYS and key in RUN_KEYS[section]:
        return RUN_KEYS[section][key][1]
    if key in problem.parameters:
        return problem.parameters[key][1]
    return COMMON[key][1]


def to_toml(cfg: RunConfig, comments: bool = True, auto_t_end: bool = False) -> str:
    """The configuration as TOML text (with a comment per key when ``comments``).

    ``auto_t_end`` writes ``t_end = "auto"`` for problems whose end time follows from the other
    parameters (so that the file stays consistent when they are edited).
    """
    problem = problems.get(cfg.problem)
    lines = [f"# varsph run configuration: problem {cfg.problem!r}",
             "# Run it with `varsph run FILE`; `--set section.key=value` overrides any key.", ""]
    for s, table in cfg.to_dict().items():
        if comments:
            lines.append(f"# {SECTION_DOCS[s]}")
        lines.append(f"[{s}]")
        for k, v in table.items():
            if s == "run" and k == "t_end" and auto_t_end and problem.t_end_rule is not None \
                    and problem.parameters.get("t_end", (0.0,))[0] is None:
                v = None
            text = f"{k} = {_toml_value(v)}"
            if comments:
                text = f"{text:<32} # {_doc_of(problem, s, k)}"
            lines.append(text)
        lines.append("")
    return "\n".join(lines)


def default_toml(problem: str | None = None) -> str:
    """The fully commented default configuration file of ``problem`` (default problem if None)."""
    return to_toml(resolve(problem=problem or problems.DEFAULT), auto_t_end=True)


def reference_markdown() -> str:
    """Markdown reference of every section and key (``docs/config.md`` is generated from it)."""
    out = ["# Configuration reference", "",
           "Generated by `python -m varsph.docgen` from the code (`varsph.config`); do not edit.", "",
           "A run is configured by a TOML file (`varsph run FILE`), `--set` overrides, or both.",
           "`varsph config PROBLEM` prints the commented default file of a problem.", "",
           "## Sections and keys shared by every problem", ""]
    for s in SECTIONS:
        rows = []
        for k, (default, doc) in COMMON.items():
            if _PARAM_SECTION.get(k) == s:
                rows.append((k, default, doc))
        if s == "run":
            rows.append(("t_end", "per problem", "end time"))
        if s == "dissipation":
            rows.append(("viscosity", "per problem", "artificial viscosity and conductivity on/off"))
        if s == "formulation":
            rows.append(("gamma", "per problem", "adiabatic index of the ideal gas"))
        for k, (default, doc, _) in RUN_KEYS.get(s, {}).items():
            rows.append((k, default, doc))
        if s == "problem":
            rows.append(("name", problems.DEFAULT, "problem name; its own parameters are listed below"))
        out += [f"### `[{s}]`: {SECTION_DOCS[s]}", "", "| key | default | meaning |", "|---|---|---|"]
        for k, default, doc in rows:
            shown = default if isinstance(default, str) and default == "per problem" else _toml_value(default)
            out.append(f"| `{k}` | `{shown}` | {doc} |")
        out.append("")
    out += ["## Problem parameters (`[problem]` table)", ""]
    for name, p in problems.available().items():
        own = {k: v for k, v in p.parameters.items() if parameter_section(p, k) == "problem"}
        out += [f"### `{name}`", "", p.description, "", "| key | default | meaning |", "|---|---|---|"]
        for k, (default, doc) in own.items():
            out.append(f"| `{k}` | `{_toml_value(default)}` | {doc} |")
        moved = [k for k in p.parameters if parameter_section(p, k) != "problem"]
        if moved:
            out.append("")
            out.append("Defaults of this problem in other sections: " + ", ".join(
                f"`{parameter_section(p, k)}.{k} = {_toml_value(p.parameters[k][0])}`" for k in moved) + ".")
        out.append("")
    return "\n".join(out)
