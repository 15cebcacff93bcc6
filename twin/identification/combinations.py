"""What recordings determine where they cannot separate two parameters: a combination, with its interval.

Two pairs of the default fit set act on the recordings (encoder, pressures) almost only together:

- **the carriage's and the pivot's Coulomb friction**: both resist the motion with the sign of its speed; the
  pivot's torque T_P acts at the carriage as the force T_P cos^2(phi) / l (z = l tan(phi); cos^2(phi) is 0.84
  to 1 over the workspace). In a recording the two differ only by that factor and by how each is smoothed
  near zero speed (the carriage's speed, the rocker's rate): what separates them in a fit is the smoothing
  shape each is given, an assumption of the model, not a property of the data. The pair is therefore never
  counted as separately identified (``Combination.inseparable``); what the data determine is the lumped
  Coulomb force at the carriage, F_C + T_P / l. Their correlation is about -0.9 on the example rig and the
  independent plants.
- **the force-map scale and the carriage mass**: both set the acceleration per pressure difference (eq. (1),
  (2), (7)); they are not quite collinear (the rocker's and the rods' gravity torque and the part of eq. (7)
  that does not depend on pressure do not scale), but nearly. What the data determine is the ratio
  s_F / m_C. Weighing the carriage (``identify dynamics --fix mechanics.carriage_mass`` with the weighed
  mass in the ``--plant`` file) separates them: the force scale then comes out by itself.

For each pair whose members are both fitted, :func:`combinations_of` gives the combination's value and its
standard errors by the same methods as the parameters' (:mod:`pam_axis.twin.identification.intervals`):
the Jacobian's and the block sandwich's by the delta method, g' C g' with C the covariance of the pair
and g' the combination's gradient; the halves' spread from the combination of each half's values; the
recommended se = sqrt(se_block^2 + ((g_A - g_B) / 2)^2). The pair counts as not separately identified
where the recordings cannot separate it by construction (``Combination.inseparable``), or where these
data do not: ``|r|`` (the Jacobian's correlation) above
:data:`~pam_axis.twin.identification.dynamics.CORRELATION_WARNING`, or a member at a bound of its fit range
(the range, not the data, decided it). The report then gives the combination as what is identified, the
members with the reason they are not, and ``benchmarks/identify_coverage.py`` counts the combination's
coverage in their place.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace

import numpy as np

from pam_axis.twin.identification.intervals import Intervals, averaged_standard_error, z_of
from pam_axis.twin.param_files import get_value
from pam_axis.twin.params import PlantParameters


@dataclass(frozen=True)
class Combination:
    """A combination of two fitted parameters that the recordings determine (module docstring).

    Attributes
    ----------
    name : its name in the report (``lumped Coulomb friction at the carriage``).
    members : the two ``table.key`` paths.
    unit : its unit.
    formula : how it is made, in words of the keys.
    reason : why the recordings see the combination, not each member.
    function : its value from the members' values (in the order of ``members``) and the parameter set
        (for what is not fitted, such as the lever length).
    inseparable : why recordings cannot separate the members whatever their correlation in a fit ("": they
        can, where the data are rich enough).
    """

    name: str
    members: tuple[str, str]
    unit: str
    formula: str
    reason: str
    function: Callable[[Sequence[float], PlantParameters], float]
    inseparable: str = ""

    def of(self, params: PlantParameters) -> float:
        """Return the combination's value in a parameter set (a plant's truth, in the benchmark)."""
        return float(self.function([float(get_value(params, m)) for m in self.members], params))


#: The combinations the default fit set has (module docstring).
COMBINATIONS: tuple[Combination, ...] = (
    Combination(
        name="lumped Coulomb friction at the carriage",
        members=("friction.carriage_coulomb", "friction.pivot_coulomb"),
        unit="N",
        formula="carriage_coulomb + pivot_coulomb / lever_length",
        reason="both resist the motion with the sign of its speed; the pivot's torque acts at the carriage "
        "as torque / lever length, and how the sum is shared out between them depends on how each builds up "
        "with the speed",
        function=lambda v, p: v[0] + v[1] / p.mechanics.lever_length,
        inseparable="in a recording the pivot's torque differs from a carriage force only by cos^2(phi) "
        "(0.84..1) and by its smoothing near zero speed",
    ),
    Combination(
        name="force scale per carriage mass",
        members=("muscle.force_scale", "mechanics.carriage_mass"),
        unit="1/kg",
        formula="force_scale / carriage_mass",
        reason="both set the acceleration per pressure difference; weigh the carriage and give its mass "
        "(--fix mechanics.carriage_mass, the mass in the --plant file) to separate them",
        function=lambda v, p: v[0] / v[1],
    ),
)


@dataclass(frozen=True)
class CombinationEstimate:
    """A combination of a fit: its value, standard errors, interval, and whether its members are separated.

    Attributes
    ----------
    combination : the declaration.
    value : its value at the solution.
    white, block, recommended : its standard errors by the Jacobian, the block sandwich, and recommended.
    halves : its values from the two halves' values.
    lower, upper : the recommended interval at ``level``.
    level : the coverage level.
    correlation : the members' correlation (the Jacobian's).
    separated : whether the data separate the members (module docstring).
    why : why they are not separated, in words ("" where they are).
    within : with ``--structure auto``, the chosen structure's own recommended se before the averaging.
    """

    combination: Combination
    value: float
    white: float
    block: float
    recommended: float
    halves: tuple[float, float]
    lower: float
    upper: float
    level: float
    correlation: float
    separated: bool
    why: str = ""
    within: float | None = None

    @property
    def name(self) -> str:
        """The combination's name."""
        return self.combination.name


def _gradient(c: Combination, v: np.ndarray, params: PlantParameters) -> np.ndarray:
    """Return the combination's gradient in its members by central differences."""
    out = np.empty(len(v))
    for i in range(len(v)):
        h = 1e-6 * max(abs(float(v[i])), 1e-3)
        up, down = v.copy(), v.copy()
        up[i] += h
        down[i] -= h
        out[i] = (c.function(up.tolist(), params) - c.function(down.tolist(), params)) / (2.0 * h)
    return out


def _delta_se(grad: np.ndarray, cov: np.ndarray) -> float:
    """sqrt(g' C g), infinite where C is (a member the data do not see)."""
    if not np.all(np.isfinite(cov)):
        return math.inf
    return float(math.sqrt(max(float(grad @ cov @ grad), 0.0)))


def combinations_of(
    paths: Sequence[str],
    value: np.ndarray,
    intervals: Intervals,
    white_covariance: np.ndarray,
    correlation: np.ndarray,
    params: PlantParameters,
    at_bound: Sequence[bool],
    threshold: float,
    declared: Sequence[Combination] = COMBINATIONS,
) -> tuple[CombinationEstimate, ...]:
    """Every declared combination whose members are both fitted, with its intervals (module docstring).

    Parameters
    ----------
    paths : the fitted ``table.key`` paths, in the order of ``value``.
    value : the solution.
    intervals : the fit's intervals (with the block sandwich's covariance).
    white_covariance : the Jacobian's covariance s^2 (J^T J)^-1.
    correlation : the Jacobian's correlation matrix.
    params : the parameter set at the solution (what is not fitted, such as the lever length).
    at_bound : for each fitted parameter, whether its value is at a bound of its fit range.
    threshold : ``|r|`` above which the members count as not separated.
    declared : the combinations to look for.
    """
    where = {p: i for i, p in enumerate(paths)}
    x = np.asarray(value, float)
    z = z_of(intervals.level)
    out = []
    for c in declared:
        if not all(m in where for m in c.members):
            continue
        idx = [where[m] for m in c.members]
        v = x[idx]
        g = _gradient(c, v, params)
        sub = np.ix_(idx, idx)
        white = _delta_se(g, np.asarray(white_covariance, float)[sub])
        assert intervals.block_covariance is not None
        block = _delta_se(g, intervals.block_covariance[sub])
        halves = tuple(
            float(c.function(h[idx].tolist(), params)) if np.all(np.isfinite(h[idx])) else math.nan
            for h in intervals.halves
        )
        spread = 0.5 * abs(halves[0] - halves[1])
        recommended = math.sqrt(block**2 + (spread**2 if math.isfinite(spread) else math.inf))
        gx = float(c.function(v.tolist(), params))
        r = float(correlation[idx[0], idx[1]])
        reasons = [c.inseparable] if c.inseparable else []
        if math.isfinite(r) and abs(r) > threshold:
            reasons.append(f"correlated r = {r:+.3f}")
        reasons += [
            f"{m} at a bound of its fit range" for m, i in zip(c.members, idx, strict=True) if at_bound[i]
        ]
        out.append(
            CombinationEstimate(
                combination=c,
                value=gx,
                white=white,
                block=block,
                recommended=recommended,
                halves=(halves[0], halves[1]),
                lower=gx - z * recommended,
                upper=gx + z * recommended,
                level=intervals.level,
                correlation=r,
                separated=not reasons,
                why="; ".join(reasons),
            )
        )
    return tuple(out)


def averaged_combinations(
    chosen: Sequence[CombinationEstimate],
    others: Sequence[Sequence[CombinationEstimate]],
    weights: np.ndarray,
) -> tuple[CombinationEstimate, ...]:
    """Return the chosen structure's combinations with their intervals averaged over the structures.

    The same averaging as the parameters' (:func:`~pam_axis.twin.identification.intervals.model_averaged`),
    never narrower than the chosen structure's own; ``others`` is every structure's combinations, the chosen
    one's included, in the order of ``weights``.
    """
    out = []
    for c in chosen:
        found: list[Mapping[str, CombinationEstimate]] = [{e.name: e for e in o} for o in others]
        vals = np.array([[f[c.name].value if c.name in f else math.nan] for f in found])
        ses = np.array([[f[c.name].recommended if c.name in f else math.nan] for f in found])
        se = float(averaged_standard_error(np.array([c.value]), vals, ses, weights)[0])
        se = max(se, c.recommended)
        z = z_of(c.level)
        out.append(
            replace(c, recommended=se, lower=c.value - z * se, upper=c.value + z * se, within=c.recommended)
        )
    return tuple(out)


__all__ = [
    "COMBINATIONS",
    "Combination",
    "CombinationEstimate",
    "averaged_combinations",
    "combinations_of",
]
