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
from pam_axis.twin.identification.dynamics import DynamicsSettings, IdentificationError
from pam_axis.twin.identification.structure import (
    CANDIDATES,
    Candidate,
    choose,
    identify_structure,
    parse_structure,
    structure_keys,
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
