"""Sweep specs: a TOML file that names a base scenario and the plant/controller variations to run it over.

A spec (stdlib :mod:`tomllib`)::

    name = "monte_carlo"
    description = "64 plants around the nominal one"
    scenario = "nominal"            # a built-in scenario or a scenario TOML (relative to this file)
    duration_s = 4.0                # optional: overrides the scenario's duration
    seed = 0                        # sample i runs the twin with seed + i (sensor noise)

    [fixed]                         # applied to every sample
    hysteresis_scale = 1.0

    [grid]                          # cartesian product; a list or {start, stop, step} (stop included)
    carriage_mass_kg = { start = 10.0, stop = 45.0, step = 5.0 }

    [monte_carlo]                   # ``samples`` draws per grid point (or alone)
    samples = 64
    seed = 2026
    force_map_scale = { uniform = [0.9, 1.1] }
    friction_scale = { log_uniform = [0.5, 2.0] }
    force_map = { choice = ["datasheet", "measured"] }

The keys of ``[fixed]``, ``[grid]`` and ``[monte_carlo]`` are the variations of
:mod:`pam_axis.scenarios.sweeps.variations`; a key may appear in one of the three only. Monte Carlo draw ``j``
comes from its own generator ``numpy.random.default_rng([monte_carlo.seed, j])``, so a draw does not depend on
how many samples there are, and every grid point sees the same draws (common random numbers).
Sample ``i = grid_index * samples + j``.

Every check runs before anything is executed or written: an unknown key, a wrong type, an empty grid, a value
out of range, or a sample whose varied plant fails the parameter set's validation raises :class:`SpecError`
with a one-line message naming the key.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from pam_axis.errors import InputError
from pam_axis.fields import FieldSpec, Style, check_field
from pam_axis.limits import MAX_GRID_VALUES, MAX_SIM_TIME_S, MAX_SWEEP_SAMPLES
from pam_axis.names import check_name
from pam_axis.scenarios import builtin
from pam_axis.scenarios.sweeps.variations import VARIATIONS, Value, apply_variations, lookup
from pam_axis.toml_files import TomlFileError, load_toml
from pam_axis.validation import Bounds

TOP_KEYS = {"name", "description", "scenario", "duration_s", "seed", "fixed", "grid", "monte_carlo"}
DISTRIBUTIONS = ("uniform", "log_uniform", "choice")


class SpecError(InputError):
    """A bad sweep spec; the message is one line that names the key."""


#: How a sweep spec reports a bad value: :class:`SpecError` naming the key.
SPEC_STYLE = Style(error=SpecError)
#: The typed values of a spec (the variations are declared in :mod:`pam_axis.scenarios.sweeps.variations`).
FIELDS = {
    "scenario": FieldSpec("str", noun="a scenario name or file", doc="built-in scenario or scenario TOML"),
    "description": FieldSpec("str"),
    "duration_s": FieldSpec(
        "float",
        Bounds(0.0, MAX_SIM_TIME_S, lo_open=True, unit="s"),
        optional=True,
        doc="overrides the scenario's duration",
    ),
    "seed": FieldSpec("int", Bounds(0), doc="sample i runs the twin with seed + i (sensor noise)"),
    "monte_carlo.samples": FieldSpec("int", Bounds(1, MAX_SWEEP_SAMPLES), doc="draws per grid point"),
    "monte_carlo.seed": FieldSpec("int", Bounds(0), doc="seed of the Monte Carlo draws"),
}


def _value(key: str, value: Any) -> Any:
    """``value`` checked against the declaration of ``key`` in :data:`FIELDS`."""
    return check_field(key, value, FIELDS[key], SPEC_STYLE)


@dataclass(frozen=True)
class Distribution:
    """A Monte Carlo distribution of one variation: ``uniform``/``log_uniform`` on [lo, hi] or ``choice``."""

    kind: str
    args: tuple[Value, ...]

    def draw(self, rng: np.random.Generator) -> Value:
        """One draw from ``rng``."""
        if self.kind == "uniform":
            lo, hi = self.args
            return float(rng.uniform(lo, hi))
        if self.kind == "log_uniform":
            lo, hi = self.args
            return float(math.exp(rng.uniform(math.log(lo), math.log(hi))))
        return self.args[int(rng.integers(len(self.args)))]

    def to_data(self) -> dict[str, list[Value]]:
        """Plain data, as written in a spec."""
        return {self.kind: list(self.args)}


@dataclass(frozen=True)
class Sample:
    """One closed-loop run of a sweep.

    Attributes
    ----------
    index : int
        Position in the sweep (the row key of the results).
    seed : int
        Seed of the twin (sensor noise) for this run.
    values : dict
        Every variation applied in this run, ``{name: value}`` (fixed, grid and drawn ones).
    """

    index: int
    seed: int
    values: dict[str, Value]


@dataclass(frozen=True)
class SweepSpec:
    """A validated sweep spec (see the module docstring for the file format).

    Parameters
    ----------
    name : str
        The sweep's name.
    scenario : str, optional
        The base scenario: a built-in name or a file (relative to ``base_dir``).
    description : str, optional
        One line on what the sweep checks.
    duration_s : float or None, optional
        Simulated time of each sample, s (None: the scenario's).
    seed : int, optional
        Sample i runs the twin with seed + i (sensor noise).
    fixed : dict, optional
        Variation -> value, the same in every sample.
    grid : dict, optional
        Variation -> values; every combination is a sample.
    mc_samples : int, optional
        Monte Carlo draws per grid point (``[monte_carlo] samples``; 0: none).
    mc_seed : int, optional
        Seed of the Monte Carlo draws (``[monte_carlo] seed``).
    monte_carlo : dict, optional
        Variation -> :class:`Distribution` of the Monte Carlo draws.
    base_dir : str, optional
        The folder file names in the spec are relative to.
    """

    name: str
    scenario: str = "nominal"
    description: str = ""
    duration_s: float | None = None
    seed: int = 0
    fixed: dict[str, Value] = field(default_factory=dict)
    grid: dict[str, tuple[Value, ...]] = field(default_factory=dict)
    mc_samples: int = 0
    mc_seed: int = 0
    monte_carlo: dict[str, Distribution] = field(default_factory=dict)
    base_dir: str = "."

    @property
    def columns(self) -> list[str]:
        """The variation names this sweep sets, in the order they are applied."""
        used = set(self.fixed) | set(self.grid) | set(self.monte_carlo)
        return [name for name in VARIATIONS if name in used]

    def to_data(self) -> dict[str, Any]:
        """Plain, canonical data of the spec (what a results folder records to recognise its sweep)."""
        data: dict[str, Any] = {
            "name": self.name,
            "description": self.description,
            "scenario": self.scenario,
            "duration_s": self.duration_s,
            "seed": self.seed,
            "fixed": dict(self.fixed),
            "grid": {k: list(v) for k, v in self.grid.items()},
        }
        if self.mc_samples:
            data["monte_carlo"] = {
                "samples": self.mc_samples,
                "seed": self.mc_seed,
                **{k: d.to_data() for k, d in self.monte_carlo.items()},
            }
        return data

    def samples(self) -> list[Sample]:
        """Every sample of the sweep, in index order, each validated against the parameter set."""
        names = list(self.grid)
        points = list(itertools.product(*(self.grid[n] for n in names))) if names else [()]
        draws = max(self.mc_samples, 1)
        mc_names = [n for n in VARIATIONS if n in self.monte_carlo]
        out: list[Sample] = []
        for g, point in enumerate(points):
            for j in range(draws):
                values: dict[str, Value] = dict(self.fixed)
                values.update(zip(names, point, strict=True))
                if self.mc_samples:
                    rng = np.random.default_rng([self.mc_seed, j])
                    values.update({n: self.monte_carlo[n].draw(rng) for n in mc_names})
                index = g * draws + j
                ordered = {n: values[n] for n in VARIATIONS if n in values}
                try:
                    apply_variations(ordered)
                except ValueError as exc:
                    raise SpecError(f"sample {index}: {exc}") from None
                out.append(Sample(index=index, seed=self.seed + index, values=ordered))
        return out


def _expect_list(value: Any, key: str, what: str) -> list[Any]:
    """``value`` if it is a list (the structure of a grid or a distribution); :class:`SpecError` otherwise."""
    if not isinstance(value, list):
        raise SpecError(f"{key} must be {what}, got {value!r}")
    return value


def _check_variation(name: str, value: Any, key: str) -> Value:
    try:
        return lookup(name).check(value)
    except ValueError as exc:
        raise SpecError(f"{key}: {exc}") from None


def _grid_values(name: str, raw: Any) -> tuple[Value, ...]:
    key = f"grid.{name}"
    if isinstance(raw, Mapping):
        if set(raw) != {"start", "stop", "step"}:
            raise SpecError(f"{key} must be a list or {{start, stop, step}}, got keys {sorted(raw)}")
        for k in ("start", "stop", "step"):
            if isinstance(raw[k], bool) or not isinstance(raw[k], int | float):
                raise SpecError(f"{key}.{k} must be a number, got {raw[k]!r}")
        start, stop, step = float(raw["start"]), float(raw["stop"]), float(raw["step"])
        if not all(math.isfinite(x) for x in (start, stop, step)):
            raise SpecError(f"{key}: start, stop and step must be finite numbers, got {dict(raw)}")
        if step <= 0.0 or stop < start:
            raise SpecError(f"{key}: needs step > 0 and stop >= start, got {dict(raw)}")
        count = math.floor((stop - start) / step + 1e-9) + 1
        if count > MAX_GRID_VALUES:
            raise SpecError(
                f"{key}: {{start = {start:g}, stop = {stop:g}, step = {step:g}}} has {count:.3g} values; "
                f"at most {MAX_GRID_VALUES} per variation"
            )
        raw = [round(start + i * step, 12) for i in range(count)]
    _expect_list(raw, key, "a list or {start, stop, step}")
    if not raw:
        raise SpecError(f"{key} is empty: give at least one value")
    if len(raw) > MAX_GRID_VALUES:
        raise SpecError(f"{key} has {len(raw)} values; at most {MAX_GRID_VALUES} per variation")
    return tuple(_check_variation(name, v, key) for v in raw)


def _distribution(name: str, raw: Any) -> Distribution:
    key = f"monte_carlo.{name}"
    if not isinstance(raw, Mapping) or len(raw) != 1 or next(iter(raw)) not in DISTRIBUTIONS:
        raise SpecError(
            f"{key} must be one of {{uniform = [lo, hi]}}, {{log_uniform = [lo, hi]}}, {{choice = [...]}}"
        )
    kind, args = next(iter(raw.items()))
    _expect_list(args, f"{key}.{kind}", "a list")
    if kind == "choice":
        if not args:
            raise SpecError(f"{key}.choice is empty: give at least one value")
        return Distribution(kind, tuple(_check_variation(name, v, key) for v in args))
    if len(args) != 2:
        raise SpecError(f"{key}.{kind} must be [lo, hi], got {args!r}")
    var = lookup(name)
    if var.kind is not float:
        raise SpecError(f"{key}: {name} is not a real number; use {{choice = [...]}}")
    lo, hi = (_check_variation(name, v, key) for v in args)
    if not lo < hi:
        raise SpecError(f"{key}.{kind} needs lo < hi, got {args!r}")
    if kind == "log_uniform" and lo <= 0.0:
        raise SpecError(f"{key}.log_uniform needs lo > 0, got {args!r}")
    return Distribution(kind, (lo, hi))


def _table(data: Mapping[str, Any], key: str) -> Mapping[str, Any]:
    value = data.get(key, {})
    if not isinstance(value, Mapping):
        raise SpecError(f"[{key}] must be a table, got {value!r}")
    for name in value:
        if key == "monte_carlo" and name in ("samples", "seed"):
            continue
        if name not in VARIATIONS:
            raise SpecError(f"{key}.{name} is not a known variation; known: {', '.join(VARIATIONS)}")
    return value


def parse_spec(data: Mapping[str, Any], base_dir: str | Path = ".") -> SweepSpec:
    """Validate plain spec data (as read from TOML) into a :class:`SweepSpec`."""
    unknown = sorted(set(data) - TOP_KEYS)
    if unknown:
        raise SpecError(f"unknown key {unknown[0]!r}; accepted: {', '.join(sorted(TOP_KEYS))}")
    if "name" not in data:
        raise SpecError("name is missing: every sweep spec needs a name")
    try:
        name = check_name(data["name"])
    except ValueError as exc:
        raise SpecError(str(exc)) from None
    duration = _value("duration_s", data.get("duration_s"))
    seed = _value("seed", data.get("seed", 0))

    fixed_raw, grid_raw, mc_raw = (_table(data, k) for k in ("fixed", "grid", "monte_carlo"))
    fixed = {n: _check_variation(n, v, f"fixed.{n}") for n, v in fixed_raw.items()}
    if "grid" in data and not grid_raw:
        raise SpecError("[grid] is empty: give at least one variation with values")
    grid = {n: _grid_values(n, v) for n, v in grid_raw.items()}
    mc_samples, mc_seed, mc = 0, 0, {}
    if "monte_carlo" in data:
        mc_samples = _value("monte_carlo.samples", mc_raw.get("samples"))
        mc_seed = _value("monte_carlo.seed", mc_raw.get("seed", 0))
        mc = {n: _distribution(n, v) for n, v in mc_raw.items() if n not in ("samples", "seed")}
        if not mc:
            raise SpecError("[monte_carlo] varies nothing: give at least one variation with a distribution")
    if not grid and not mc_samples:
        raise SpecError("the spec defines no samples: give a [grid] and/or a [monte_carlo] table")
    total = math.prod(len(v) for v in grid.values()) * max(mc_samples, 1)
    if total > MAX_SWEEP_SAMPLES:
        sizes = " x ".join(
            [*(str(len(v)) for v in grid.values()), *([str(mc_samples)] if mc_samples else [])]
        )
        raise SpecError(f"the spec has {sizes} = {total} samples; at most {MAX_SWEEP_SAMPLES} per sweep")
    seen: dict[str, str] = {}
    for table, names in (("fixed", fixed), ("grid", grid), ("monte_carlo", mc)):
        for n in names:
            if n in seen:
                raise SpecError(f"{table}.{n} is already set in [{seen[n]}]: a variation goes in one table")
            seen[n] = table
    spec = SweepSpec(
        name=name,
        scenario=_value("scenario", data.get("scenario", "nominal")),
        description=_value("description", data.get("description", "")),
        duration_s=duration,
        seed=seed,
        fixed=fixed,
        grid=grid,
        mc_samples=mc_samples,
        mc_seed=mc_seed,
        monte_carlo=mc,
        base_dir=str(base_dir),
    )
    try:
        apply_variations({**fixed, **{n: v[0] for n, v in grid.items()}})
    except ValueError as exc:
        raise SpecError(str(exc)) from None
    return spec


def resolve_spec_path(source: str | Path) -> Path:
    """Find the file of a sweep spec given as a path, or as the name of a shipped spec (``monte_carlo``)."""
    path = Path(source)
    text = str(source)
    if not text.endswith(".toml") and "/" not in text and not path.exists() and text in builtin.sweep_names():
        return Path(str(builtin.sweep_file(text)))
    return path


def load_spec(path: str | Path) -> SweepSpec:
    """Read and validate a sweep spec file (or a shipped spec by name); :class:`SpecError` if bad.

    Parameters
    ----------
    path : str or pathlib.Path
        The spec file, or the name of a shipped spec.
    """
    path = resolve_spec_path(path)
    try:
        data = load_toml(path, "sweep spec")
    except TomlFileError as exc:
        raise SpecError(str(exc)) from None
    return parse_spec(data, base_dir=path.resolve().parent)
