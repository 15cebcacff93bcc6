"""``identify dynamics --structure``: the options, the keys they add to the fit, the choice, the Dahl start.

The slow test records the twin with Dahl hysteresis and a first-order spool and checks that the structure
choice of ``--structure auto`` picks them against the twin's default structure by the held-out error, fits
their size and time constant, and says so in report.md and identified.toml.
"""

from __future__ import annotations

import math
import tomllib
from types import SimpleNamespace

import numpy as np
import pytest

from pam_axis.scenarios.cli import main as cli
from pam_axis.scenarios.engines import open_executor
from pam_axis.scenarios.outputs.identification.dynamics_report import identified_toml, report_md
from pam_axis.twin.identification.dynamics import (
    ChannelErrors,
    DynamicsFit,
    DynamicsSettings,
    IdentificationError,
    fit_parameters,
)
from pam_axis.twin.identification.intervals import Intervals
from pam_axis.twin.identification.structure import (
    CANDIDATES,
    Candidate,
    averaged_fit,
    choose,
    fit_keys,
    identify_structure,
    parse_structure,
    structure_keys,
    structure_weights,
    with_structure,
)
from pam_axis.twin.identification.windows import dahl_states
from pam_axis.twin.param_files import apply_tables, dump_parameters
from pam_axis.twin.params import PlantParameters
from pam_axis.twin.plant import Twin
from pam_axis.twin.recording import read_recording


def test_parse_structure() -> None:
    assert parse_structure("auto") == "auto"
    assert parse_structure("muscle.hysteresis_model=dahl, valve.spool_model=first_order") == {
        "muscle.hysteresis_model": "dahl",
        "valve.spool_model": "first_order",
    }
    for bad, needle in (
        ("muscle.hysteresis_model=maxwell", "not one of rate, dahl"),
        ("valve.leakage=0.1", "expected auto or KEY=VALUE"),
        ("muscle.hysteresis_model=dahl,muscle.hysteresis_model=rate", "named twice"),
    ):
        with pytest.raises(IdentificationError, match=needle):
            parse_structure(bad)


def test_a_structure_adds_its_size_bandwidth_and_leakage_to_the_fit() -> None:
    base = PlantParameters()
    assert structure_keys({}, base) == ("muscle.hysteresis", "valve.spool_frequency", "valve.leakage")
    dahl = {"muscle.hysteresis_model": "dahl", "valve.spool_model": "first_order"}
    assert structure_keys(dahl, base) == (
        "muscle.hysteresis",
        "muscle.hysteresis_length",
        "valve.spool_time_constant",
        "valve.leakage",
    )
    plant = with_structure(base, dahl)
    assert (plant.muscle.hysteresis_model, plant.valve.spool_model) == ("dahl", "first_order")
    # a key given by --fix stays out of the fit though the structure would add it; a key fitted already once
    keys = fit_keys(
        dahl, base, ["mechanics.carriage_mass", "valve.leakage"], fixed=["muscle.hysteresis_length"]
    )
    assert keys == [
        "mechanics.carriage_mass",
        "valve.leakage",
        "muscle.hysteresis",
        "valve.spool_time_constant",
    ]
    assert len(CANDIDATES) == 4 and CANDIDATES[0] == {
        "muscle.hysteresis_model": "rate",
        "valve.spool_model": "second_order",
    }


def _candidate(structure: dict, held_out: float, bic: float) -> Candidate:
    validation = SimpleNamespace(identified=SimpleNamespace(scaled_rms=held_out))
    return Candidate(structure=structure, fit=None, validation=validation, bic=bic)  # type: ignore[arg-type]


def test_the_lowest_held_out_error_wins_and_a_tie_goes_to_the_lower_bic() -> None:
    a, b, c, d = CANDIDATES
    chosen, reason = choose([_candidate(a, 2.0, 0.0), _candidate(b, 1.5, 10.0), _candidate(c, 3.0, -5.0)])
    assert chosen == 1
    assert reason.startswith("hysteresis rate, spool first_order: lowest held-out error (scaled rms 1.5;")
    assert "BIC prefers hysteresis dahl, spool second_order" in reason
    chosen, reason = choose([_candidate(a, 1.504, -3.0), _candidate(b, 1.5, 10.0), _candidate(d, 3.0, 0.0)])
    assert chosen == 0 and "within 1 %, lower BIC" in reason


def _fit(paths: list[str], value: list[float], se: list[float], rss: float, n: int = 3000) -> DynamicsFit:
    """Make a fit of ``paths``: recommended standard errors ``se`` (the block's, 10x the Jacobian's).

    Its n scaled residuals have the sum of squares ``rss``: all that the weights and the averaging read.
    """
    k = len(paths)
    se_arr = np.array(se)
    iv = Intervals(
        white=se_arr / 10.0, block=se_arr, halves=np.tile(value, (2, 1)), recommended=se_arr,
        lower=np.array(value) - 1.96 * se_arr, upper=np.array(value) + 1.96 * se_arr, level=0.95,
        blocks=10, block_s=1.0,
    )  # fmt: skip
    scales = (1e-4, 500.0)
    measured = np.zeros((n // 3, 1, 3))
    residual = np.full_like(measured, math.sqrt(rss / n)) * np.array([scales[0], scales[1], scales[1]])
    errors = ChannelErrors(0.0, 0.0, 0.0, 0.0, 0.0)
    base = PlantParameters()
    return DynamicsFit(
        parameters=fit_parameters(base, paths), value=np.array(value), standard_error=se_arr / 10.0,
        correlation=np.eye(k), start_errors=errors, final_errors=errors, plant=base, base=base,
        windows=n // 3, steps=1, scales=scales, evaluations=1, simulated_windows=1, wall_time_s=0.0,
        status="", intervals=iv, final_prediction=residual,
        data=SimpleNamespace(measured=measured),  # type: ignore[arg-type]
    )  # fmt: skip


def test_the_recommended_interval_of_auto_covers_the_disagreement_between_structures() -> None:
    mass, scale, length = "mechanics.carriage_mass", "muscle.force_scale", "muscle.hysteresis_length"
    # the chosen structure (with a Dahl length) and another that puts mass and force scale elsewhere
    chosen = _fit([mass, scale, length], [18.0, 1.0, 1e-3], [0.1, 0.005, 1e-4], rss=3000.0)
    other = _fit([mass, scale], [24.0, 1.3], [0.1, 0.005], rss=3000.0 * 1.15)
    weights, inflation = structure_weights([chosen, other])
    # the quasi-likelihood BIC: 1000 n ln(RSS / n) / c + k ln(n / c), c = (se_block / se_Jacobian)^2 = 100
    assert inflation == pytest.approx(100.0)
    q = np.array([3.0 * math.log(30.0), 30.0 * math.log(1.15) + 2.0 * math.log(30.0)])
    expected = np.exp(-0.5 * (q - q.min())) / np.exp(-0.5 * (q - q.min())).sum()
    np.testing.assert_allclose(weights, expected, rtol=1e-9)
    assert 0.3 < weights[1] < 0.5
    iv = averaged_fit([chosen, other], 0, weights).intervals
    assert iv is not None and iv.structures == 2
    np.testing.assert_array_equal(iv.within, [0.1, 0.005, 1e-4])
    # Buckland et al. (1997) about the chosen value: sum_i w_i sqrt(se_i^2 + (x_i - x)^2)
    w0, w1 = weights
    assert iv.recommended[0] == pytest.approx(w0 * 0.1 + w1 * math.hypot(0.1, 6.0), rel=1e-12)
    assert iv.recommended[1] == pytest.approx(w0 * 0.005 + w1 * math.hypot(0.005, 0.3), rel=1e-12)
    # the interval reaches towards the other structure's values by their weight (its own: 0.2 kg, 0.01)
    assert iv.upper[0] - 18.0 > 1.96 * w1 * 6.0 > 10 * (chosen.intervals.upper[0] - 18.0)
    assert iv.upper[1] - 1.0 > 1.96 * w1 * 0.3 > 10 * (chosen.intervals.upper[1] - 1.0)
    # a key only the chosen structure fits keeps its own interval
    assert iv.recommended[2] == pytest.approx(1e-4, rel=1e-12)
    # structures that agree leave the interval as it was; one far less likely barely widens it
    same = _fit([mass, scale], [18.0, 1.0], [0.1, 0.005], rss=3000.0)
    iv = averaged_fit([chosen, same], 0, structure_weights([chosen, same])[0]).intervals
    assert iv is not None
    np.testing.assert_allclose(iv.recommended, [0.1, 0.005, 1e-4], rtol=1e-12)
    unlikely = _fit([mass, scale], [24.0, 1.3], [0.1, 0.005], rss=3000.0 * 2.0)
    weights = structure_weights([chosen, unlikely])[0]
    assert weights[1] < 1e-3
    iv = averaged_fit([chosen, unlikely], 0, weights).intervals
    assert iv is not None and iv.recommended[0] < 0.102


def test_the_dahl_state_at_a_window_start_follows_the_measured_path() -> None:
    twin = Twin(with_structure(PlantParameters(), {"muscle.hysteresis_model": "dahl"}))
    length = twin.params.muscle.hysteresis_length
    still = np.zeros((1, 50))
    np.testing.assert_array_equal(dahl_states(twin, still), [[0.0, 0.0]])
    # the carriage 100 mm to +z: one muscle contracts by many L_h (state +1), the other extends (-1)
    out = dahl_states(twin, np.linspace(0.0, 0.1, 500)[None, :])
    assert sorted(np.round(out[0], 3).tolist()) == [-1.0, 1.0]
    # then back by a little: the state leaves the envelope by the exact Dahl solution, for both muscles
    back = np.r_[np.linspace(0.0, 0.1, 500), np.linspace(0.1, 0.0995, 20)][None, :]
    after = dahl_states(twin, back)[0]
    dl = [twin.contractions(math.atan(z / twin.params.mechanics.lever_length)) for z in (0.1, 0.0995)]
    for side in (0, 1):
        step = dl[1][side] - dl[0][side]
        s = math.copysign(1.0, step)
        assert after[side] == pytest.approx(s + (out[0, side] - s) * math.exp(-abs(step) / length), abs=1e-9)


# ----------------------------------------------------------------------------------------------------------
# auto on a twin rig with Dahl hysteresis and a first-order spool
# ----------------------------------------------------------------------------------------------------------

DAHL_RIG = {
    "muscle": {"hysteresis_model": "dahl", "hysteresis": 0.03, "hysteresis_length": 0.002},
    "valve": {"spool_model": "first_order", "spool_time_constant": 0.004},
}


@pytest.mark.slow
def test_auto_chooses_the_rigs_structure(tmp_path, capsys) -> None:
    rig = tmp_path / "rig.toml"
    keys = [f"{t}.{k}" for t, e in DAHL_RIG.items() for k in e]
    rig.write_text(dump_parameters(apply_tables(PlantParameters(), DAHL_RIG), keys=keys))
    plant = ["--plant", str(rig)]
    rec, val = tmp_path / "rec.csv", tmp_path / "val.csv"
    run = ["run", "identification", *plant, "--duration-s", "4", "--recording", str(rec)]
    assert cli.main([*run, "--out", str(tmp_path / "r1")]) == 0
    run = ["run", "nominal", *plant, "--duration-s", "2.5", "--seed", "7", "--recording", str(val)]
    assert cli.main([*run, "--out", str(tmp_path / "r2")]) == 0
    # the twin's default structure against the rig's (the command line fits all four candidates; two keep
    # the test short), the mass and the force scale fitted with them
    paths = ["mechanics.carriage_mass", "muscle.force_scale"]
    settings = DynamicsSettings(stride_s=0.4, max_evaluations=4)
    with open_executor("local", 2) as executor:
        choice = identify_structure(
            [read_recording(rec)],
            PlantParameters(),
            paths,
            read_recording(val),
            settings,
            executor,
            candidates=(CANDIDATES[0], CANDIDATES[3]),
        )
    print(choice.reason)
    assert choice.best.structure == {"muscle.hysteresis_model": "dahl", "valve.spool_model": "first_order"}
    assert choice.reason.startswith("hysteresis dahl, spool first_order: lowest held-out error")
    fit = choice.best.fit
    found = dict(zip(fit.paths, fit.value.tolist(), strict=True))
    print(found)
    assert found["valve.spool_time_constant"] == pytest.approx(0.004, rel=0.15)
    assert found["muscle.hysteresis"] == pytest.approx(0.03, rel=0.4)  # 0.040 measured: with the mass
    text = identified_toml(fit, [rec.name], "today", choice.best.structure)
    tables = tomllib.loads(text)
    assert tables["muscle"]["hysteresis_model"] == "dahl" and tables["valve"]["spool_model"] == "first_order"
    report = report_md(
        fit, [rec.name], "today", settings, choice.best.validation, "", choice, choice.best.structure
    )
    assert "| hysteresis dahl, spool first_order (chosen) |" in report and "Chosen: hysteresis dahl" in report
    # the chosen fit's intervals are averaged over both candidates, with the weights the report lists
    assert fit.intervals is not None and fit.intervals.structures == 2 and fit.intervals.within is not None
    assert sum(choice.weights) == pytest.approx(1.0) and "| se averaged over structures |" in report
    assert np.all(fit.intervals.recommended >= fit.intervals.within)
