"""``identify dynamics`` on a "rig": the twin with a perturbed parameter file and sensor noise.

The rig differs from the defaults in the polytropic exponent (1.20 for 1.26), the valve's sonic conductance
(-12 %) and critical ratio (0.36 for 0.30), the friction (x2), the carriage (24 kg for 18 kg) and the force
map (x0.95). It is recorded with the ``identification`` scenario (what a user runs on a rig), the fit starts
from the defaults, a held-out recording of the ``nominal`` scenario (another trajectory, another noise seed)
is replayed in windows, and the nominal scenario is run on the rig with the controller's model from
``identified.toml`` (which includes the identified friction) and with the default model. The rig and its
recordings are made by the script of the shipped example, ``examples/make_rig_recording.py``, and must equal
the files in ``examples/rig/``.

Tolerances (relative to the truth): n, conductance and force scale 3 %, carriage mass 5 %, critical ratio
10 %, carriage Coulomb friction 25 %, viscous friction 10 %; each is tighter than the start's error, so a
parameter left at its start fails. The friction's smoothing speed the rig leaves at the twin's 5 mm/s: it must
come back within 10 %. The pivot friction (0.2 N m next to the carriage's 20 N x 0.75 m) is more
than the data resolve: the fit must say so (a "poorly determined" warning) and its standard error must cover
the truth within three.
"""

from __future__ import annotations

import importlib.util
import json
import tomllib
from pathlib import Path

import numpy as np
import pytest

from pam_axis.scenarios.cli import main as cli
from pam_axis.twin.identification.dynamics import (
    DEFAULT_FIT,
    ChannelErrors,
    DynamicsSettings,
    WindowEvaluator,
    recording_windows,
)
from pam_axis.twin.param_files import apply_tables, get_value, load_parameter_file, read_tables
from pam_axis.twin.params import PlantParameters
from pam_axis.twin.recording import read_recording

pytestmark = pytest.mark.slow

RIG = """# the "rig": defaults with these changes
[muscle]
polytropic_exponent = 1.20
force_scale = 0.95
[valve]
sonic_conductance = 2.42e-8
critical_ratio = 0.36
[friction]
carriage_coulomb = 20.0
carriage_viscous = 40.0
pivot_coulomb = 0.2
[mechanics]
carriage_mass = 24.0
"""

TOLERANCE = {
    "muscle.polytropic_exponent": 0.03,
    "valve.sonic_conductance": 0.03,
    "muscle.force_scale": 0.03,
    "mechanics.carriage_mass": 0.05,
    "valve.critical_ratio": 0.10,
    "friction.carriage_coulomb": 0.25,
    "friction.carriage_viscous": 0.10,
    "friction.carriage_smoothing": 0.10,
}
#: Keys the rig leaves at the defaults (the twin's 5 mm/s smoothing): the fit must not move them away.
AT_START = {"friction.carriage_smoothing"}
#: The one fitted parameter the recording cannot resolve (measured here: 0.337 +- 0.112 N m, truth 0.2).
UNRESOLVED = "friction.pivot_coulomb"


EXAMPLE = Path(__file__).resolve().parents[3] / "examples"


def _example_script():
    spec = importlib.util.spec_from_file_location("make_rig_recording", EXAMPLE / "make_rig_recording.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def rig(tmp_path_factory) -> dict:
    root = tmp_path_factory.mktemp("rig")
    # rig.toml, rec.csv (identification scenario), held_out.csv (nominal, --seed 7): the example's script
    _example_script().make(root)
    rig_file, rec, val = root / "rig.toml", root / "rec.csv", root / "held_out.csv"
    out = root / "ident"
    # windows of 0.2 s every 0.4 s: half the recording's windows, half the time
    argv = ["identify", "dynamics", str(rec), "--validate", str(val), "--workers", "2", "--stride-s", "0.4"]
    assert cli.main([*argv, "--out", str(out)]) == 0
    return {"root": root, "rig_file": rig_file, "rec": rec, "val": val, "out": out}


def test_the_shipped_example_is_this_rig_and_regenerated_exactly(rig: dict) -> None:
    expected = apply_tables(PlantParameters(), tomllib.loads(RIG))
    assert load_parameter_file(EXAMPLE / "rig" / "rig.toml") == expected
    # the values of rig.toml (its comments follow the parameter declarations), the recordings byte for byte
    assert read_tables(rig["rig_file"]) == read_tables(EXAMPLE / "rig" / "rig.toml")
    for name in ("rec.csv", "held_out.csv"):
        made, shipped = (_columns(path) for path in (rig["root"] / name, EXAMPLE / "rig" / name))
        assert list(made) == list(shipped) and len(made["t_s"]) == len(shipped["t_s"]), name
        changed = {
            c: float(np.max(np.abs(made[c] - shipped[c])))
            for c in shipped
            if not np.allclose(made[c], shipped[c], rtol=SAME_RTOL, atol=SAME_ATOL)
        }
        assert not changed, (
            f"examples/rig/{name} differs from what the code makes now (max abs difference by column: "
            f"{changed}); regenerate it (python examples/make_rig_recording.py) only for a change of the "
            "physics or the controller that is meant, never to make this test pass"
        )


#: How close a regenerated recording must be to the shipped one. The kernels are compiled for the CPU they run
#: on, so another processor rounds differently in the last bits (measured: valve voltages 1e-11 V, pressures
#: 2e-8 Pa apart, encoder readings identical, over the 30 s recording); a change of the physics or the
#: controller moves them by many orders of magnitude more.
SAME_RTOL = 1e-9
#: ... and in absolute terms, SI (for values at or near zero: a valve at 0 V).
SAME_ATOL = 1e-9


def _columns(path: Path) -> dict[str, np.ndarray]:
    header, *_ = path.read_text().splitlines()[:1]
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    return {c: data[:, i] for i, c in enumerate(header.split(","))}


def test_identified_values_within_tolerance(rig: dict) -> None:
    truth = load_parameter_file(rig["rig_file"])
    tables = read_tables(rig["out"] / "identified.toml")
    found = {f"{t}.{k}": v for t, e in tables.items() for k, v in e.items()}
    assert sorted(found) == sorted(DEFAULT_FIT)
    text = (rig["out"] / "identified.toml").read_text()
    assert "identified from rec.csv" in text and "+-" in text
    assert sorted([*TOLERANCE, UNRESOLVED]) == sorted(DEFAULT_FIT)
    rows = []
    for path, value in found.items():
        true = get_value(truth, path)
        rel = (value - true) / true
        rows.append(f"{path}: {value:.5g} (truth {true:.5g}, {100 * rel:+.2f} %)")
        if path in TOLERANCE:
            start = get_value(PlantParameters(), path)
            if path not in AT_START:
                assert TOLERANCE[path] < abs(start - true) / true, path  # the start itself must fail
            assert abs(rel) <= TOLERANCE[path], "\n".join(rows)
    print("\n".join(rows))
    report = (rig["out"] / "report.md").read_text()
    assert f"{UNRESOLVED} is poorly determined" in report
    line = next(x for x in text.splitlines() if x.startswith(UNRESOLVED.split(".")[1] + " = "))
    std_error = float(line.rsplit("+-", 1)[1].split()[0].rstrip(",;"))
    assert abs(found[UNRESOLVED] - get_value(truth, UNRESOLVED)) <= 3.0 * std_error, line
    assert "| parameter | start | identified | standard error | fit range | unit |" in report
    assert "## Correlation matrix" in report and "optimistic" in report
    assert (rig["out"] / "figure.png").stat().st_size > 10_000


def test_held_out_replay_error_three_times_smaller(rig: dict) -> None:
    identified = apply_tables(PlantParameters(), read_tables(rig["out"] / "identified.toml"))
    settings = DynamicsSettings()
    data = recording_windows([read_recording(rig["val"])], PlantParameters(), settings)
    pred = WindowEvaluator(data).predict([PlantParameters(), identified])
    scales = (settings.position_scale_m, PlantParameters().sensors.pressure_noise)
    before = ChannelErrors.of(pred[0], data.measured, scales)
    after = ChannelErrors.of(pred[1], data.measured, scales)
    print(f"held-out: before {before}\nafter {after}")
    assert before.scaled_rms >= 3.0 * after.scaled_rms
    assert before.position_rms_m >= 3.0 * after.position_rms_m
    assert before.pressure_rms_pa >= 3.0 * after.pressure_rms_pa
    assert "## Held-out recording: held_out.csv" in (rig["out"] / "report.md").read_text()


def test_identified_controller_model_tracks_at_least_as_well(rig: dict) -> None:
    results = {}
    for label, extra in (
        ("default", []),
        ("identified", ["--controller-model", str(rig["out"] / "identified.toml")]),
    ):
        out = rig["root"] / f"closed-{label}"
        assert cli.main(["run", "nominal", "--plant", str(rig["rig_file"]), "--out", str(out), *extra]) == 0
        results[label] = json.loads((out / "metrics.json").read_text())
    d, i = results["default"], results["identified"]
    position = ("rms_position_error_m", "max_position_error_moving_m", "max_position_error_steady_m")
    pressure = ("max_mean_pressure_error_moving_bar", "max_mean_pressure_error_steady_bar")
    shown = {k: {m: 1e3 * r[m] for m in position} | {m: r[m] for m in pressure} for k, r in results.items()}
    print(f"nominal on the rig, position error [mm], mean-pressure error [bar]: {shown}")
    assert not d["diverged"] and not i["diverged"]
    for metric in (*position, "max_mean_pressure_error_moving_bar"):
        assert i[metric] <= d[metric], (metric, shown)
