"""Run a scenario: build twin, reference and controller from it, close the loop, compute the metrics.

No file I/O here: :func:`run_scenario` returns a :class:`RunResult`; :mod:`pam_axis.scenarios.outputs.results`
writes it.

The twin gets the scenario's plant (its parameter file, then carriage mass, force map, supply pressure, seed)
or an explicit ``plant`` override (a sweep's plant variation); the controller always uses its own nominal
model (today's assumptions, or the scenario's ``[controller] model`` file), whatever the plant is, and never
sees the event list: events act on the twin, on the readings and on the valve commands
through :class:`pam_axis.scenarios.closed_loop.events.EventSchedule`.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from pam_axis.control.controller import ControllerConfig
from pam_axis.control.methods import make_controller
from pam_axis.control.model import NominalModel
from pam_axis.control.trajectory import Reference
from pam_axis.provenance import versions
from pam_axis.scenarios.closed_loop.events import EventSchedule
from pam_axis.scenarios.closed_loop.loop import simulate
from pam_axis.scenarios.outputs.metrics import compute_metrics
from pam_axis.scenarios.schema.scenario import FORCE_MAP_FROM_FILE, Scenario, ScenarioError
from pam_axis.twin.actuators.callbacks import DEFAULT_PHYSICS
from pam_axis.twin.param_files import ParameterFileError, apply_tables
from pam_axis.twin.params import BAR, Muscle, PlantParameters
from pam_axis.twin.plant import Twin


def plant_parameters(scenario: Scenario, nominal: PlantParameters | None = None) -> PlantParameters:
    """Build the twin's parameters for a scenario.

    ``nominal`` (default the parameter set) with the scenario's parameter file on top, then its carriage mass,
    force map, supply pressure and control period.
    """
    base = PlantParameters() if nominal is None else nominal
    spec = scenario.plant
    if spec.parameters:
        base = apply_tables(base, spec.parameters, "plant.parameters")
    muscle = base.muscle
    if spec.force_map != FORCE_MAP_FROM_FILE:
        forces = Muscle.with_force_map(spec.force_map)
        muscle = dataclasses.replace(muscle, force_alpha=forces.force_alpha, force_beta=forces.force_beta)
    return dataclasses.replace(
        base,
        mechanics=dataclasses.replace(base.mechanics, carriage_mass=spec.carriage_mass_kg),
        muscle=muscle,
        supply=dataclasses.replace(base.supply, supply_pressure=spec.supply_pressure_bar * BAR),
        simulation=dataclasses.replace(base.simulation, control_period=scenario.controller.sample_time_s),
    )


def controller_config(scenario: Scenario, **overrides: Any) -> ControllerConfig:
    """Build the controller's settings from the scenario's ``[controller]`` table.

    ``overrides`` are further ``ControllerConfig`` fields.
    """
    settings = dataclasses.asdict(scenario.controller)
    settings.pop("model", None)  # the controller's model file: see controller_model()
    return ControllerConfig.from_file_keys(settings, **overrides)


def build_reference(scenario: Scenario) -> Reference:
    """Plan the reference trajectory of a scenario.

    Raises
    ------
    ScenarioError
        A trajectory the planner rejects (e.g. a sine whose peak velocity exceeds the limit).
    """
    tr = scenario.trajectory
    common = {
        "mean_pressure": tr.mean_pressure_bar * BAR,
        "lead_in_s": tr.lead_in_s,
        "dwell_s": tr.dwell_s,
        "max_velocity": tr.max_velocity_m_s,
        "max_acceleration": tr.max_acceleration_m_s2,
        "max_jerk": tr.max_jerk_m_s3,
    }
    try:
        if tr.kind == "sine":
            return Reference.sine(
                center_m=tr.center_m,
                amplitude_m=tr.amplitude_m,
                period_s=tr.period_s,
                cycles=tr.cycles,
                **common,
            )
        mpw = tr.mean_pressure_waypoints_bar
        return Reference.plan(
            start_m=tr.start_m,
            waypoints_m=list(tr.waypoints_m),
            mean_pressure_waypoints=None if mpw is None else [p * BAR for p in mpw],
            **common,
        )
    except ValueError as exc:
        raise ScenarioError(f"trajectory: {exc}") from None


@dataclass(frozen=True)
class Prepared:
    """Everything a run needs, checked before anything is simulated or written.

    Attributes
    ----------
    scenario : Scenario
        The scenario as resolved (``duration_s`` filled in).
    plant : PlantParameters
        The twin's true parameters.
    config : ControllerConfig
        The controller's settings.
    reference : Reference
        The planned trajectory.
    model : NominalModel
        The controller's nominal model (never the plant's parameters).
    """

    scenario: Scenario
    plant: PlantParameters
    config: ControllerConfig
    reference: Reference
    model: NominalModel = field(default_factory=NominalModel.nominal)


def controller_model(scenario: Scenario) -> NominalModel:
    """Build the controller's model: today's nominal assumptions, or the ``[controller] model`` file's."""
    tables = scenario.controller.model
    if not tables:
        return NominalModel.nominal()
    try:
        return NominalModel.from_tables(tables, "controller.model")
    except ParameterFileError as exc:
        raise ScenarioError(str(exc)) from None


def prepare(
    scenario: Scenario,
    *,
    plant: PlantParameters | None = None,
    controller: Mapping[str, Any] | None = None,
) -> Prepared:
    """Resolve a scenario: plan its reference, fill in its duration, build plant and controller settings.

    Parameters
    ----------
    scenario : Scenario
        The scenario.
    plant : PlantParameters, optional
        The twin's parameters instead of :func:`plant_parameters` of the scenario (the caller owns them).
    controller : Mapping[str, Any], optional
        :class:`~pam_axis.control.config.ControllerConfig` field overrides, e.g.
        ``{"horizon": 50}``.

    Raises
    ------
    ScenarioError
        A trajectory the planner rejects, events after the end of the run, bad controller overrides.
    """
    reference = build_reference(scenario)
    if scenario.duration_s is None:
        # whole samples that cover the reference to its end
        ts = scenario.controller.sample_time_s
        scenario = scenario.replace(duration_s=round(math.ceil(reference.duration / ts - 1e-6) * ts, 9))
    try:
        config = controller_config(scenario, **dict(controller or {}))
    except (TypeError, ValueError) as exc:
        raise ScenarioError(f"controller: {exc}") from None
    try:
        params = plant_parameters(scenario) if plant is None else plant
    except ParameterFileError as exc:
        raise ScenarioError(str(exc)) from None
    if not math.isclose(params.simulation.control_period, config.sample_time, rel_tol=1e-12):
        raise ScenarioError(
            f"controller.sample_time_s = {config.sample_time!r} must equal the plant's control period "
            f"({params.simulation.control_period!r} s)"
        )
    return Prepared(
        scenario=scenario, plant=params, config=config, reference=reference, model=controller_model(scenario)
    )


@dataclass
class RunResult:
    """Outcome of one run (no files written).

    Attributes
    ----------
    scenario : Scenario
        The scenario as resolved (what ``scenario.toml`` records).
    series : dict[str, numpy.ndarray]
        The closed loop's series (one row per sample,
        :data:`pam_axis.scenarios.closed_loop.loop.COLUMNS`).
    metrics : dict[str, Any]
        :func:`pam_axis.scenarios.outputs.metrics.compute_metrics` plus ``scenario``, ``wall_time_s``,
        ``real_time_factor``, ``diverged``, ``error``, ``sim_time_s``, ``events`` and ``controller_stats``.
    diverged : bool
        The twin failed (non-finite, chain apart, end stop); ``error`` says when and why.
    error : str | None
        The failure message with the sim time, else None.
    wall_time_s : float
        Wall time of the closed loop, s.
    events : list[tuple[float, str]]
        ``(t_s, text)`` of every event that started or ended.
    plant : PlantParameters
        The twin's parameters of the run.
    """

    scenario: Scenario
    series: dict[str, np.ndarray]
    metrics: dict[str, Any]
    diverged: bool
    error: str | None
    wall_time_s: float
    events: list[tuple[float, str]] = field(default_factory=list)
    plant: PlantParameters | None = None


def run_prepared(
    prepared: Prepared,
    *,
    progress: Callable[[float], None] | None = None,
    on_rows: Callable[[Mapping[str, np.ndarray], int], None] | None = None,
    physics: str = DEFAULT_PHYSICS,
) -> RunResult:
    """Run a :class:`Prepared` scenario; ``progress`` gets the completed fraction 0..1.

    ``physics`` selects the twin's callbacks: ``"native"`` (compiled, default) or ``"python"`` (the reference;
    same series).

    ``on_rows(columns, rows)`` is called now and then with the growing series (see
    :func:`pam_axis.scenarios.closed_loop.loop.simulate`), e.g. to stream the run to a live viewer.

    Raises
    ------
    ScenarioError
        If the plant cannot rest at the start of the reference (pressures outside the supply range, a slack
        muscle); nothing has been simulated then.
    """
    controller = make_controller(prepared.config, prepared.reference, prepared.model)
    return run_with(prepared, controller, progress=progress, on_rows=on_rows, physics=physics)


def run_with(
    prepared: Prepared,
    controller: Any,
    *,
    progress: Callable[[float], None] | None = None,
    on_rows: Callable[[Mapping[str, np.ndarray], int], None] | None = None,
    physics: str = DEFAULT_PHYSICS,
) -> RunResult:
    """Run a :class:`Prepared` scenario's plant closed by ``controller`` (see :func:`run_prepared`).

    ``controller`` is anything with the interface :func:`pam_axis.scenarios.closed_loop.loop.simulate`
    uses: the scenario's own controller, or a link to a controller elsewhere (``pam-axis serve``).
    """
    scenario = prepared.scenario
    assert scenario.duration_s is not None
    schedule = EventSchedule(scenario.events, prepared.plant)
    twin = Twin(prepared.plant, seed=scenario.plant.seed, physics=physics)
    start = prepared.reference.at(0.0)
    with twin:
        try:
            p_left, p_right = twin.equilibrium_pressures(start.z, start.p_mean)
        except ValueError as exc:
            raise ScenarioError(f"trajectory: the plant cannot rest at the start: {exc}") from None
        twin.reset(z=start.z, p_left=p_left, p_right=p_right)
        loop = simulate(
            twin, controller, scenario.duration_s, hooks=schedule, progress=progress, on_rows=on_rows
        )
    series = loop.series
    n = len(series["t_s"])
    sim_time = n * prepared.plant.simulation.control_period
    metrics: dict[str, Any] = {"scenario": scenario.name, "versions": versions()}
    metrics.update(compute_metrics(series))
    metrics.update(
        {
            "wall_time_s": loop.wall_time_s,
            "sim_time_s": sim_time,
            "real_time_factor": sim_time / loop.wall_time_s if loop.wall_time_s > 0 else float("nan"),
            "diverged": bool(loop.diverged),
            "error": loop.error,
            "carriage_mass_kg": prepared.plant.mechanics.carriage_mass,
            "seed": scenario.plant.seed,
            "events": [{"t_s": round(t, 9), "event": text} for t, text in schedule.log],
            "controller_stats": dict(loop.controller_stats),
        }
    )
    return RunResult(
        scenario=scenario,
        series=series,
        metrics=metrics,
        diverged=bool(loop.diverged),
        error=loop.error,
        wall_time_s=loop.wall_time_s,
        events=list(schedule.log),
        plant=prepared.plant,
    )


def run_scenario(
    scenario: Scenario,
    *,
    plant: PlantParameters | None = None,
    controller: Mapping[str, Any] | None = None,
    progress: Callable[[float], None] | None = None,
    physics: str = DEFAULT_PHYSICS,
) -> RunResult:
    """Run one scenario headless and return its series and metrics (no files).

    Parameters
    ----------
    scenario : Scenario
        The scenario (``duration_s`` None: end of the trajectory + final dwell).
    plant : PlantParameters, optional
        The twin's parameters instead of those the scenario gives (e.g. a sweep's plant variation,
        starting from :func:`plant_parameters`); used as they are.
    controller : :class:`~pam_axis.control.config.ControllerConfig` field overrides.
    progress : called with the completed fraction 0..1 now and then.
    physics : the twin's callbacks, ``"native"`` or ``"python"`` (:mod:`pam_axis.twin.actuators.callbacks`).

    Raises
    ------
    ScenarioError
        If the scenario cannot be run (a trajectory the planner rejects, bad overrides, a start the plant
        cannot rest at).
    """
    return run_prepared(
        prepare(scenario, plant=plant, controller=controller), progress=progress, physics=physics
    )
