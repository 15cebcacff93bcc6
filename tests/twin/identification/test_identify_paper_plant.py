"""``identify dynamics`` on a plant that is not the twin: the paper's equations, simulated independently.

The plant (``tests/helpers/paper_plant.py``) has Dahl hysteresis with memory, a first-order valve lag, its
own leakage and atan friction smoothing; it is closed with the project's controller and recorded in the format
``identify dynamics`` reads. The fast tests check the plant's own structure; the slow one identifies one
seeded plant from a short recording and checks that the recommended intervals are wider than the Jacobian's
where the residuals are correlated and cover the truth more often (the full coverage over several plants is
``benchmarks/identify_coverage.py``).
"""

from __future__ import annotations

import math

import numpy as np
import paper_model as pm
import paper_plant as pp
import pytest

from pam_axis.twin.identification.dynamics import DEFAULT_FIT, DynamicsSettings, identify_dynamics
from pam_axis.twin.param_files import get_value
from pam_axis.twin.params import PlantParameters
from pam_axis.twin.recording import read_recording


def _plant(**structure) -> pp.PaperPlant:
    plant = pp.PaperPlant(PlantParameters(), pp.Structure(**structure))
    plant.reset(0.05, *plant.equilibrium(0.05, 4.0e5))
    return plant


def test_the_plant_rests_at_its_equilibrium() -> None:
    plant = _plant(leakage=0.0)
    v0 = plant.params.valve.closed_voltage
    for _ in range(25):
        plant.step(v0, v0)
    assert abs(plant.z_of(plant.state[0]) - 0.05) < 1e-7
    assert abs(plant.state[1]) < 1e-5


def test_the_valve_lags_first_order() -> None:
    plant = _plant(valve_lag_s=4e-3)
    v0 = plant.params.valve.closed_voltage
    steps = 2  # 4 ms: one time constant
    for _ in range(steps):
        plant.step(v0 + 3.0, v0)
    assert plant.state[4] - v0 == pytest.approx(3.0 * (1.0 - math.exp(-1.0)), rel=1e-4)
    assert plant.state[5] == pytest.approx(v0)


def test_the_hysteresis_is_rate_independent_with_memory() -> None:
    plant = _plant(hysteresis_length=1e-3)
    phi = plant.state[0]
    rate = pm.contraction_rate(plant.params, phi, True)

    def after(contraction: float, seconds: float, y0: float) -> float:
        s = plant.state.copy()
        s[6], s[1] = y0, contraction / rate / seconds  # rocker rate that contracts the left muscle so
        n = 200
        for _ in range(n):
            s[6] += seconds / n * plant.derivative(s, 5.0, 5.0)[6]
        return s[6]

    slow, fast = after(1e-3, 1.0, 0.0), after(1e-3, 0.01, 0.0)
    assert slow == pytest.approx(fast, rel=1e-9)  # the same contraction, 100x faster: the same state
    assert slow == pytest.approx(1.0 - math.exp(-1.0), rel=1e-2)
    # memory: at rest the state stays; reversed, it moves away from the envelope it was at
    still = plant.state.copy()
    still[1], still[6] = 0.0, 0.7
    assert plant.derivative(still, 5.0, 5.0)[6] == 0.0
    assert after(-1e-4, 0.1, 1.0) < 1.0


PLANT_INDEX = 0


@pytest.mark.slow
def test_one_independent_plant_identified_with_honest_intervals(tmp_path) -> None:
    params, structure, seed = pp.plants()[PLANT_INDEX]
    series = pp.record(params, structure, "identification", duration_s=6.0, seed=seed)
    path = tmp_path / "rec.csv"
    path.write_text(pp.recording(series))
    rec = read_recording(path)
    fit = identify_dynamics(
        [rec], PlantParameters(), DEFAULT_FIT, DynamicsSettings(stride_s=0.4, max_evaluations=8)
    )
    iv = fit.intervals
    rows, inside_white, inside_rec = [], 0, 0
    for i, p in enumerate(fit.parameters):
        if p.path == "friction.carriage_smoothing":
            continue  # the plant smooths its friction by atan, the twin by tanh: no common number
        truth = float(get_value(params, p.path))
        err = abs(fit.value[i] - truth)
        inside_white += err <= 1.96 * iv.white[i]
        inside_rec += iv.lower[i] <= truth <= iv.upper[i]
        rows.append(
            f"{p.path}: {fit.value[i]:.5g} truth {truth:.5g} se {iv.white[i]:.2g} / {iv.recommended[i]:.2g}"
        )
    print("\n".join(rows))
    assert np.all(iv.recommended >= iv.block) and np.all(iv.recommended > iv.white)
    # more often, not at 95 %: the structure the twin lacks biases n, C_max and b alike in every part of the
    # recording (benchmarks/identify_coverage.py measures the coverage over several plants)
    assert inside_rec > inside_white, "\n".join(rows)


#: The plant of the closed-loop test: the heaviest carriage of the seeded plants (29 kg against the default
#: model's 18 kg), 34 N of carriage friction.
LOOP_PLANT = 2
LOOP_METRICS = ("rms_position_error_m", "max_position_error_moving_m", "max_position_error_steady_m")


@pytest.mark.slow
def test_the_identified_model_tracks_an_independent_plant_at_least_as_well_as_the_default(tmp_path) -> None:
    # a short recording and fit: 6 s of the identification experiment, windows every 0.4 s, 8 evaluations
    from pam_axis.scenarios.outputs.identification.dynamics_report import identified_toml

    params, structure, seed = pp.plants()[LOOP_PLANT]
    series = pp.record(params, structure, "identification", duration_s=6.0, seed=seed)
    path = tmp_path / "rec.csv"
    path.write_text(pp.recording(series))
    fit = identify_dynamics(
        [read_recording(path)],
        PlantParameters(),
        DEFAULT_FIT,
        DynamicsSettings(stride_s=0.4, max_evaluations=8),
    )
    model = tmp_path / "identified.toml"
    model.write_text(identified_toml(fit, [path.name], "test"))
    runs = {
        label: pp.metrics(pp.record(params, structure, "nominal", seed=seed + 50, model_file=file))
        for label, file in (("default", None), ("identified", str(model)))
    }
    table = {k: (1e3 * runs["default"][k], 1e3 * runs["identified"][k]) for k in LOOP_METRICS}
    print(table)
    for key, (default, identified) in table.items():
        assert identified <= default, (key, table)
    rms = table["rms_position_error_m"]
    assert rms[1] < rms[0], table  # and better: a model no different from the default does not pass
