"""The plant's structure chosen from the data: ``identify dynamics --structure auto|KEY=VALUE,...``.

A structure is a choice of the twin's model options (``docs/parameters.md``): the muscles' hysteresis
(``muscle.hysteresis_model``: ``"rate"``, memoryless, or ``"dahl"``, rate independent with memory) and the
valves' spool dynamics (``valve.spool_model``: ``"second_order"`` or ``"first_order"``). With a structure the
fit also takes the keys of its options - the hysteresis size (and the Dahl length), the valve's bandwidth (the
spool frequency or time constant) and the leakage (:func:`structure_keys`).

``auto`` fits every candidate (:data:`CANDIDATES`) and compares them by the prediction error on a held-out
recording (``--validate``) in windows, and by an information criterion of the fit, BIC = n ln(RSS / n) +
k ln(n) over the n residuals (k fitted parameters; the residuals are correlated, so n overstates what the data
know and BIC penalises too little - it is reported, the held-out error decides). The lowest held-out error
wins; within :data:`TIE` of each other, the lower BIC. The candidates start from the first candidate's fit.

The chosen structure's recommended intervals are then averaged over the candidates (Buckland, Burnham &
Augustin 1997; :func:`pam_axis.twin.identification.intervals.model_averaged`), so that a parameter the
structures disagree about gets an interval that covers the disagreement. The weights are those of a
quasi-likelihood BIC (Burnham & Anderson 2002, sec. 6.2: the log-likelihood divided by the variance inflation
c of correlated residuals), w_i proportional to exp(-QBIC_i / 2), QBIC = n ln(RSS / n) / c + k ln(n / c):
the data carry about n / c independent residuals. c is the median, over the candidates and their
parameters, of (se_block / se_Jacobian)^2, the variance inflation the block sandwich finds
(:func:`structure_weights`).
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import Executor
from dataclasses import dataclass

import numpy as np

from pam_axis.twin.identification.combinations import averaged_combinations
from pam_axis.twin.identification.dynamics import (
    DynamicsFit,
    DynamicsSettings,
    IdentificationError,
    Validation,
    fit_warnings,
    identify_dynamics,
    validate,
)
from pam_axis.twin.identification.intervals import model_averaged
from pam_axis.twin.param_files import apply_tables, get_value
from pam_axis.twin.params import HYSTERESIS_MODELS, SPOOL_MODELS, PlantParameters
from pam_axis.twin.recording import Recording

#: The structure keys and their choices.
OPTIONS: dict[str, tuple[str, ...]] = {
    "muscle.hysteresis_model": HYSTERESIS_MODELS,
    "valve.spool_model": SPOOL_MODELS,
}
#: Every combination of the options, the twin's defaults first.
CANDIDATES: tuple[dict[str, str], ...] = tuple(
    dict(zip(OPTIONS, combo, strict=True)) for combo in itertools.product(*OPTIONS.values())
)
#: Held-out errors closer than this fraction count as a tie (the lower BIC then decides).
TIE = 0.01

#: What each option adds to the fit.
_KEYS = {
    ("muscle.hysteresis_model", "rate"): ("muscle.hysteresis",),
    ("muscle.hysteresis_model", "dahl"): ("muscle.hysteresis", "muscle.hysteresis_length"),
    ("valve.spool_model", "second_order"): ("valve.spool_frequency",),
    ("valve.spool_model", "first_order"): ("valve.spool_time_constant",),
}


def parse_structure(text: str) -> str | dict[str, str]:
    """Read ``--structure``: ``"auto"``, or ``KEY=VALUE[,KEY=VALUE]`` of :data:`OPTIONS`.

    Raises
    ------
    IdentificationError
        An unknown key or value, a key named twice.
    """
    text = text.strip()
    if text == "auto":
        return "auto"
    out: dict[str, str] = {}
    for item in (s.strip() for s in text.split(",") if s.strip()):
        key, sep, value = (s.strip() for s in item.partition("="))
        if not sep or key not in OPTIONS:
            raise IdentificationError(
                f"--structure {item}: expected auto or KEY=VALUE with KEY one of {', '.join(OPTIONS)}"
            )
        if value not in OPTIONS[key]:
            raise IdentificationError(f"--structure {key}={value}: not one of {', '.join(OPTIONS[key])}")
        if key in out:
            raise IdentificationError(f"--structure {key}: named twice")
        out[key] = value
    if not out:
        raise IdentificationError("--structure: auto or KEY=VALUE")
    return out


def structure_keys(structure: Mapping[str, str], base: PlantParameters) -> tuple[str, ...]:
    """Return the keys a structure adds to the fit: its options' parameters and the valve leakage.

    The options not named keep the value of ``base``.
    """
    out: list[str] = []
    for key in OPTIONS:
        value = structure.get(key, get_value(base, key))
        out += [k for k in _KEYS[(key, value)] if k not in out]
    return (*out, "valve.leakage")


def fit_keys(
    structure: Mapping[str, str], base: PlantParameters, paths: Sequence[str], fixed: Sequence[str] = ()
) -> list[str]:
    """Return ``paths`` and the keys the structure adds (:func:`structure_keys`) but the ``fixed`` ones."""
    return [*paths, *(k for k in structure_keys(structure, base) if k not in paths and k not in fixed)]


def with_structure(base: PlantParameters, structure: Mapping[str, str]) -> PlantParameters:
    """Return ``base`` with the structure's options set."""
    tables: dict[str, dict[str, str]] = {}
    for path, value in structure.items():
        table, _, key = path.partition(".")
        tables.setdefault(table, {})[key] = value
    return apply_tables(base, tables)


def describe(structure: Mapping[str, str]) -> str:
    """``hysteresis dahl, spool first_order``."""
    return ", ".join(f"{k.split('.')[1].split('_')[0]} {v}" for k, v in structure.items())


@dataclass(frozen=True)
class Candidate:
    """One fitted structure: its options, fit, held-out replay and information criterion.

    Attributes
    ----------
    structure : the options (``table.key`` -> choice).
    fit : the fit with them.
    validation : the held-out recording replayed with the fit.
    bic : the fit's information criterion (:func:`bic`).
    """

    structure: dict[str, str]
    fit: DynamicsFit
    validation: Validation
    bic: float

    @property
    def held_out(self) -> float:
        """Scaled rms error of the held-out replay with the identified values."""
        return self.validation.identified.scaled_rms


@dataclass(frozen=True)
class StructureChoice:
    """The candidates of ``--structure auto``, the one chosen and why.

    Attributes
    ----------
    candidates : every fitted structure, in the order of the candidates; the chosen one's fit carries the
        intervals averaged over all of them.
    chosen : the index of the one chosen.
    reason : why, in words (:func:`choose`).
    weights : the candidates' weights in the averaged intervals (:func:`structure_weights`).
    inflation : the variance inflation c of those weights.
    """

    candidates: tuple[Candidate, ...]
    chosen: int
    reason: str
    weights: tuple[float, ...] = ()
    inflation: float = 1.0

    @property
    def best(self) -> Candidate:
        """The chosen candidate."""
        return self.candidates[self.chosen]


def _residuals(fit: DynamicsFit) -> tuple[int, float]:
    """(n, RSS) of a fit's scaled residuals at its solution."""
    assert fit.final_prediction is not None and fit.data is not None
    scales = np.array([fit.scales[0], fit.scales[1], fit.scales[1]])
    r = ((fit.final_prediction - fit.data.measured) / scales).ravel()
    return r.size, float(r @ r)


def bic(fit: DynamicsFit, inflation: float = 1.0) -> float:
    """Return BIC = n ln(RSS / n) + k ln(n) of a fit's scaled residuals (module docstring).

    ``inflation`` c > 1: the quasi-likelihood form n ln(RSS / n) / c + k ln(n / c).
    """
    n, rss = _residuals(fit)
    k = len(fit.parameters)
    return float(n * math.log(rss / n) / inflation + k * math.log(n / inflation))


def variance_inflation(fits: Sequence[DynamicsFit]) -> float:
    """c: the median over the fits and their parameters of (se_block / se_Jacobian)^2, at least 1."""
    ratios = []
    for fit in fits:
        assert fit.intervals is not None
        white, block = fit.intervals.white, fit.intervals.block
        ok = np.isfinite(white) & np.isfinite(block) & (white > 0.0)
        ratios += ((block[ok] / white[ok]) ** 2).tolist()
    return max(1.0, float(np.median(ratios))) if ratios else 1.0


def structure_weights(fits: Sequence[DynamicsFit]) -> tuple[np.ndarray, float]:
    """Return the candidates' weights by their quasi-likelihood BIC and the inflation c (module docstring)."""
    c = variance_inflation(fits)
    q = np.array([bic(f, c) for f in fits])
    w = np.exp(-0.5 * (q - q.min()))
    return w / w.sum(), c


def averaged_fit(fits: Sequence[DynamicsFit], chosen: int, weights: np.ndarray) -> DynamicsFit:
    """Return the chosen fit with its recommended intervals averaged over all candidates.

    The averaging is :func:`~pam_axis.twin.identification.intervals.model_averaged`, that of the
    combinations :func:`~pam_axis.twin.identification.combinations.averaged_combinations`.
    """
    fit = fits[chosen]
    assert fit.intervals is not None
    others = []
    for f in fits:
        assert f.intervals is not None
        where = {p: i for i, p in enumerate(f.paths)}
        idx = [where.get(p) for p in fit.paths]
        others.append(
            (
                np.array([np.nan if i is None else f.value[i] for i in idx]),
                np.array([np.nan if i is None else f.intervals.recommended[i] for i in idx]),
            )
        )
    bounds = (np.array([p.lower for p in fit.parameters]), np.array([p.upper for p in fit.parameters]))
    iv = model_averaged(fit.intervals, fit.value, others, weights, bounds)
    return dataclasses.replace(
        fit,
        intervals=iv,
        warnings=fit_warnings(fit.parameters, fit.value, iv.recommended, fit.correlation),
        combinations=averaged_combinations(fit.combinations, [f.combinations for f in fits], weights),
    )


def choose(candidates: Sequence[Candidate]) -> tuple[int, str]:
    """Return the index of the best candidate and the reason, in words (module docstring)."""
    order = sorted(range(len(candidates)), key=lambda i: candidates[i].held_out)
    best = order[0]
    tied = [i for i in order if candidates[i].held_out <= (1.0 + TIE) * candidates[best].held_out]
    by_bic = min(tied, key=lambda i: candidates[i].bic)
    c = candidates[by_bic]
    others = "; ".join(
        f"{describe(candidates[i].structure)} {candidates[i].held_out:.4g} "
        f"({100 * (candidates[i].held_out / c.held_out - 1):+.1f} %), BIC {candidates[i].bic - c.bic:+.4g}"
        for i in order
        if i != by_bic
    )
    lowest_bic = min(range(len(candidates)), key=lambda i: candidates[i].bic)
    agree = (
        "the lowest BIC too"
        if lowest_bic == by_bic
        else (f"BIC prefers {describe(candidates[lowest_bic].structure)}")
    )
    how = "lowest held-out error" if by_bic == best else f"held-out error within {100 * TIE:g} %, lower BIC"
    reason = (
        f"{describe(c.structure)}: {how} (scaled rms {c.held_out:.4g}; {agree}). Others, held-out error and "
        f"BIC against it: {others}"
    )
    return by_bic, reason


def identify_structure(
    recordings: Sequence[Recording],
    base: PlantParameters,
    paths: Sequence[str],
    held_out: Recording | None,
    settings: DynamicsSettings | None = None,
    executor: Executor | None = None,
    progress: Callable[[str], None] | None = None,
    candidates: Sequence[Mapping[str, str]] = CANDIDATES,
    fixed: Sequence[str] = (),
) -> StructureChoice:
    """Fit every candidate structure (default :data:`CANDIDATES`) and choose one (module docstring).

    ``fixed`` keys keep their values of ``base`` where a structure would add them to the fit (``--fix``).

    Raises
    ------
    IdentificationError
        No held-out recording.
    """
    if held_out is None:
        raise IdentificationError("--structure auto needs a held-out recording (--validate REC.csv)")
    settings = settings or DynamicsSettings()
    out: list[Candidate] = []
    start = base
    for structure in (dict(c) for c in candidates):
        keys = fit_keys(structure, base, paths, fixed)
        plant = with_structure(start, structure)
        if progress is not None:
            progress(f"structure {describe(structure)}: fitting {len(keys)} parameters")
        fit = identify_dynamics(recordings, plant, keys, settings, executor, progress)
        if not out:  # the others start from the first fit's values
            start = fit.plant
        out.append(Candidate(structure, fit, validate(fit, held_out, settings, executor), bic(fit)))
    chosen, reason = choose(out)
    weights, inflation = structure_weights([c.fit for c in out])
    averaged = averaged_fit([c.fit for c in out], chosen, weights)
    out[chosen] = dataclasses.replace(out[chosen], fit=averaged)
    return StructureChoice(tuple(out), chosen, reason, tuple(weights.tolist()), inflation)


__all__ = [
    "CANDIDATES",
    "OPTIONS",
    "Candidate",
    "StructureChoice",
    "averaged_fit",
    "bic",
    "choose",
    "fit_keys",
    "identify_structure",
    "parse_structure",
    "structure_keys",
    "structure_weights",
    "variance_inflation",
    "with_structure",
]
