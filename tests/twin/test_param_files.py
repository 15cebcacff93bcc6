"""Plant parameter files: round trip, partial override, bad files refused, scenarios, controller model."""

from __future__ import annotations

import dataclasses
import math
import tomllib
from pathlib import Path

import numpy as np
import pytest

from pam_axis.control.model import CMAX, MC, NO_FRICTION, NominalModel
from pam_axis.scenarios.cli import main as cli
from pam_axis.scenarios.closed_loop.runner import prepare, run_prepared
from pam_axis.scenarios.schema.scenario import (
    ParameterFiles,
    ScenarioError,
    dump_scenario,
    load_builtin,
    load_scenario_file,
    loads_scenario,
)
from pam_axis.twin.param_files import (
    HEADER,
    TABLES,
    ParameterFileError,
    dump_parameters,
    format_tables,
    identified_source,
    load_parameter_file,
    read_tables,
)
from pam_axis.twin.params import PlantParameters


def perturbed() -> PlantParameters:
    p = PlantParameters()
    return dataclasses.replace(
        p,
        muscle=dataclasses.replace(p.muscle, polytropic_exponent=1.2, force_scale=0.95),
        valve=dataclasses.replace(p.valve, sonic_conductance=p.valve.sonic_conductance * 0.88 + 1.234e-12),
        mechanics=dataclasses.replace(p.mechanics, carriage_mass=24.000000000000004),
    )


@pytest.mark.parametrize("params", [PlantParameters(), perturbed()], ids=["defaults", "perturbed"])
def test_round_trip_is_identical(tmp_path: Path, params: PlantParameters) -> None:
    path = tmp_path / "plant.toml"
    path.write_text(dump_parameters(params))
    assert load_parameter_file(path) == params
    data = tomllib.loads(path.read_text())
    assert list(data) == list(TABLES)  # one table per dataclass, in order
    assert "# kg; paper" in path.read_text()  # unit and source per key


def test_format_tables_round_trips_and_refuses_what_toml_cannot_hold():
    tables = {
        "valve": {
            "sonic_conductance": (2.4000000000000003e-08, "m^3/(s Pa); identified"),
            "overlap": (0.1, ""),
        },
        "muscle": {"force_alpha": ((276.1, -1.0e3, 0.0, 1e-300), "N/bar"), "length": (1, "m")},
    }
    text = format_tables(tables, header="two\nlines")
    assert text.startswith("# two\n# lines\n")
    back = tomllib.loads(text)
    assert back["valve"]["sonic_conductance"] == 2.4000000000000003e-08
    assert back["muscle"]["force_alpha"] == [276.1, -1.0e3, 0.0, 1e-300]
    assert list(back) == ["valve", "muscle"]
    for bad in (
        {"bad table": {"k": (1.0, "")}},
        {"t": {"bad.key": (1.0, "")}},
        {"t": {"k": (1.0, "two\nlines")}},
        {"t": {"k": (math.nan, "")}},
    ):
        with pytest.raises(ValueError):
            format_tables(bad)


def test_identified_source_names_files_date_and_standard_errors() -> None:
    assert identified_source(["a.csv", "b.csv"], "2026-01-02") == "identified from a.csv + b.csv, 2026-01-02"
    assert identified_source([Path("r/a.csv")], "d", 1.23456e-10) == "identified from r/a.csv, d, +-1.23e-10"
    assert identified_source(["a"], "d", [0.5, math.inf]) == "identified from a, d, +-[0.5, inf]"


def test_a_partial_file_keeps_the_layout_of_the_whole_set() -> None:
    """Identified files and ``params --toml`` come out of one writer: the same header, comments and values."""
    params = perturbed()
    whole = dump_parameters(params).splitlines()
    source = identified_source(["rig.csv"], "2026-01-02", 1.1e-10)
    part = dump_parameters(
        params, keys=["valve.sonic_conductance", "mechanics.carriage_mass"],
        sources={"valve.sonic_conductance": source}, header="identified",
    ).splitlines()  # fmt: skip
    assert part[: len(HEADER.splitlines())] == whole[: len(HEADER.splitlines())]
    assert "# identified" in part
    mass = next(x for x in whole if x.startswith("carriage_mass = "))
    assert mass in part  # untouched source: the line as in the whole set
    cmax = next(x for x in part if x.startswith("sonic_conductance = "))
    assert cmax.startswith(f"sonic_conductance = {params.valve.sonic_conductance!r}  # m^3/(s Pa); {source}")
    for table in ("[mechanics]", "[valve]"):  # each table with its class's description, as in the whole set
        assert part[part.index(table) + 1] == whole[whole.index(table) + 1]
    assert tomllib.loads("\n".join(part)) == {
        "mechanics": {"carriage_mass": 24.000000000000004},
        "valve": {"sonic_conductance": params.valve.sonic_conductance},
    }


def test_cli_writes_the_whole_set_and_refuses_to_overwrite(tmp_path: Path, capsys) -> None:
    out = tmp_path / "rig.toml"
    assert cli.main(["params", "--toml", "--out", str(out)]) == 0
    assert load_parameter_file(out) == PlantParameters()
    assert cli.main(["params", "--toml", "--out", str(out)]) == 2
    assert "exists" in capsys.readouterr().err


def test_partial_file_overrides_only_its_keys(tmp_path: Path) -> None:
    path = tmp_path / "rig.toml"
    path.write_text("[valve]\nsonic_conductance = 2.4e-8\n[friction]\ncarriage_coulomb = 20\n")
    p, d = load_parameter_file(path), PlantParameters()
    assert p.valve.sonic_conductance == 2.4e-8 and p.friction.carriage_coulomb == 20.0
    assert p.valve == dataclasses.replace(d.valve, sonic_conductance=2.4e-8)
    assert p.friction == dataclasses.replace(d.friction, carriage_coulomb=20.0)
    assert (p.mechanics, p.muscle, p.supply, p.sensors, p.simulation) == (
        d.mechanics,
        d.muscle,
        d.supply,
        d.sensors,
        d.simulation,
    )


BAD_FILES = {
    "unknown table": ("[motor]\nk = 1.0\n", ["[motor]", "accepted tables", "mechanics"]),
    "unknown key": ("[valve]\nconductance = 1e-8\n", ["valve.conductance", "accepted keys"]),
    "wrong type": ('[valve]\nsonic_conductance = "big"\n', ["valve.sonic_conductance must be a number"]),
    "list for a number": ("[muscle]\npolytropic_exponent = [1.2]\n", ["muscle.polytropic_exponent"]),
    "number for a list": ("[muscle]\nforce_alpha = 1.0\n", ["muscle.force_alpha must be a list"]),
    "out of range": (
        "[muscle]\npolytropic_exponent = 1.6\n",
        ["muscle.polytropic_exponent = 1.6", "out of range", "must be in [1, 1.4]"],
    ),
    "out of range, open bound": (
        "[mechanics]\ncarriage_mass = 0.0\n",
        ["mechanics.carriage_mass = 0.0 kg", "must be in (0, 500] kg"],
    ),
    "inconsistent": ("[mechanics]\nworkspace = 0.5\n", ["workspace", "end stops"]),
    "not TOML": ("[valve\n", ["not valid TOML"]),
}


@pytest.mark.parametrize("case", list(BAD_FILES))
def test_bad_file_exit_2_one_line_nothing_written(tmp_path: Path, capsys, case: str) -> None:
    text, needles = BAD_FILES[case]
    bad = tmp_path / "bad.toml"
    bad.write_text(text)
    with pytest.raises(ParameterFileError):
        read_tables(bad)
    commands = [
        ["params", "--plant", str(bad), "--toml", "--out", str(tmp_path / "x.toml")],
        ["run", "nominal", "--plant", str(bad), "--duration-s", "0.1", "--out", str(tmp_path / "run")],
        [
            "run",
            "nominal",
            "--controller-model",
            str(bad),
            "--duration-s",
            "0.1",
            "--out",
            str(tmp_path / "r2"),
        ],
        ["replay", str(tmp_path / "v.csv"), "--plant", str(bad), "--out", str(tmp_path / "rep")],
    ]
    (tmp_path / "v.csv").write_text("t_s,valve_left_v,valve_right_v\n0,5,5\n0.002,5,5\n")
    for argv in commands:
        assert cli.main(argv) == 2, argv
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1, err
        assert "bad.toml" in err
        for needle in needles:
            assert needle in err, (argv, err)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.toml", "v.csv"]  # nothing written


SCENARIO = """name = "on_rig"
duration_s = 0.3
[trajectory]
start_m = 0.0
waypoints_m = [0.05]
[plant]
parameters = "rig.toml"
seed = 1
"""


def _rig_scenario(tmp_path: Path, rig: str, scenario: str = SCENARIO) -> Path:
    sub = tmp_path / "rig"
    sub.mkdir(exist_ok=True)
    (sub / "rig.toml").write_text(rig)
    path = sub / "scenario.toml"
    path.write_text(scenario)
    return path


def test_scenario_parameter_file_is_the_plant_and_the_resolved_file_repeats_it(tmp_path: Path) -> None:
    path = _rig_scenario(tmp_path, "[valve]\nsonic_conductance = 2.0e-8\n[mechanics]\ncarriage_mass = 24.0\n")
    sc = load_scenario_file(path)  # rig.toml relative to the scenario's folder
    assert sc.plant.carriage_mass_kg == 24.0  # not given in [plant]: the file's value
    prepared = prepare(sc)
    assert prepared.plant.valve.sonic_conductance == 2.0e-8
    assert prepared.plant.mechanics.carriage_mass == 24.0
    # [plant] keys act on top of the file
    on_top = _rig_scenario(
        tmp_path, "[mechanics]\ncarriage_mass = 24.0\n", SCENARIO + "carriage_mass_kg = 30.0\n"
    )
    assert prepare(load_scenario_file(on_top)).plant.mechanics.carriage_mass == 30.0
    # the resolved scenario embeds the file: it repeats the run without it
    text = dump_scenario(prepared.scenario)
    assert "[plant.parameters.valve]" in text
    again = loads_scenario(text)
    assert again == prepared.scenario
    assert prepare(again).plant == prepared.plant


def test_a_changed_conductance_changes_the_run(tmp_path: Path) -> None:
    nominal_c = PlantParameters().valve.sonic_conductance
    runs = []
    for c in (nominal_c, 0.7 * nominal_c):
        sc = load_scenario_file(_rig_scenario(tmp_path, f"[valve]\nsonic_conductance = {c!r}\n"))
        runs.append(run_prepared(prepare(sc)))
    a, b = runs
    assert not a.diverged and not b.diverged
    assert a.plant.valve.sonic_conductance == nominal_c and b.plant.valve.sonic_conductance == 0.7 * nominal_c
    # the controller is the same, the plant's valve is slower: the pressures and the commands differ
    assert np.max(np.abs(a.series["p_left_pa"] - b.series["p_left_pa"])) > 500.0
    assert np.max(np.abs(a.series["valve_left_v"] - b.series["valve_left_v"])) > 0.05


def test_controller_model_reaches_the_controller_not_the_plant(tmp_path: Path) -> None:
    model_file = tmp_path / "identified.toml"
    model_file.write_text("[valve]\nsonic_conductance = 2.2e-8\n[mechanics]\ncarriage_mass = 30.0\n")
    files = ParameterFiles(controller_model=str(model_file))
    sc = load_builtin("nominal", files).with_overrides(duration_s=0.3)
    prepared = prepare(sc)
    assert prepared.plant == prepare(load_builtin("nominal")).plant  # the plant is untouched
    assert prepared.model.theta[CMAX] == 2.2e-8  # given: taken as it is (no 10 % assumption)
    assert prepared.model.theta[MC] == 30.0
    # and it is the model the run's controller uses: the commands differ from the default model's
    with_model = run_prepared(prepared)
    default = run_prepared(prepare(load_builtin("nominal").with_overrides(duration_s=0.3)))
    assert with_model.plant == default.plant
    assert np.max(np.abs(with_model.series["valve_left_v"] - default.series["valve_left_v"])) > 0.01
    # the resolved scenario keeps the model
    assert (
        loads_scenario(dump_scenario(prepared.scenario)).controller.model
        == prepared.scenario.controller.model
    )


def test_plant_file_does_not_reach_the_controller(tmp_path: Path) -> None:
    plant_file = tmp_path / "rig.toml"
    plant_file.write_text("[valve]\nsonic_conductance = 2.0e-8\n[mechanics]\ncarriage_mass = 30.0\n")
    prepared = prepare(load_builtin("nominal", ParameterFiles(plant=str(plant_file))))
    assert prepared.plant.valve.sonic_conductance == 2.0e-8
    assert prepared.plant.mechanics.carriage_mass == 30.0
    assert np.array_equal(prepared.model.theta, NominalModel.nominal().theta)


def test_model_without_conductance_keeps_the_nominal_assumption() -> None:
    model = NominalModel.from_tables({"muscle": {"polytropic_exponent": 1.2}})
    assert model.conductance_factor == NominalModel.nominal().conductance_factor
    assert model.params.muscle.polytropic_exponent == 1.2


def test_model_file_friction_gives_the_model_only_the_keys_it_names() -> None:
    model = NominalModel.from_tables({"friction": {"carriage_coulomb": 15.0, "carriage_smoothing": 0.002}})
    assert model.friction == dataclasses.replace(NO_FRICTION, carriage_coulomb=15.0, carriage_smoothing=0.002)
    assert NominalModel.from_tables({"muscle": {"polytropic_exponent": 1.2}}).friction == NO_FRICTION


def test_bad_parameter_file_in_a_scenario_names_both(tmp_path: Path) -> None:
    path = _rig_scenario(tmp_path, "[valve]\nsonic_conductance = -1.0\n")
    with pytest.raises(
        ScenarioError, match=r"plant\.parameters: .*rig\.toml: valve\.sonic_conductance = -1\.0"
    ):
        load_scenario_file(path)
    missing = _rig_scenario(tmp_path, "", SCENARIO.replace("rig.toml", "absent.toml"))
    with pytest.raises(ScenarioError, match=r"plant\.parameters = 'absent\.toml': no such parameter file"):
        load_scenario_file(missing)
