"""Windows of ``identify dynamics`` and the checks of the fit machinery.

Started from a true state, windows continue the twin's own run; keys, bounds and bad data are refused.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from pam_axis.scenarios.cli import main as cli
from pam_axis.twin.identification.dynamics import (
    DEFAULT_FIT,
    DynamicsSettings,
    IdentificationError,
    fit_parameters,
    recording_windows,
    with_values,
)
from pam_axis.twin.identification.windows import WindowBatch, simulate_windows
from pam_axis.twin.params import PlantParameters
from pam_axis.twin.plant import Twin
from pam_axis.twin.recording import RECORDING_COLUMNS, Recording, recording_to_csv


def _open_loop_run(params: PlantParameters, n: int = 250) -> tuple[np.ndarray, np.ndarray]:
    """Voltages (n, 2) and the true (z, z_dot, p_left, p_right) before each period (n + 1, 4)."""
    t = np.arange(n) * params.simulation.control_period
    volts = np.column_stack([5.0 + 1.2 * np.sin(9.0 * t), 5.0 - 1.0 * np.sin(7.0 * t + 0.5)])
    twin = Twin(params)
    states = []
    with twin:
        p_l, p_r = twin.equilibrium_pressures(0.0, 4e5)
        twin.reset(0.0, p_l, p_r)
        for v in volts:
            st = twin.state()
            states.append((st.z, st.z_dot, st.p_left, st.p_right))
            twin.step(v)
        st = twin.state()
        states.append((st.z, st.z_dot, st.p_left, st.p_right))
    return volts, np.asarray(states)


def test_windows_from_true_states_continue_the_run() -> None:
    params = PlantParameters()
    volts, states = _open_loop_run(params)
    h, n = 8, 100
    starts = [40, 120, 149]
    batch = WindowBatch(
        starts=states[starts],
        history=np.stack([volts[k - h : k] for k in starts]),
        voltages=np.stack([volts[k : k + n] for k in starts]),
    )
    pred = simulate_windows(params, batch)
    truth = np.stack([states[k + 1 : k + n + 1][:, [0, 2, 3]] for k in starts])
    assert np.ptp(truth[..., 0]) > 1e-3  # the carriage moves in the windows
    err = np.abs(pred - truth)
    assert err[..., 0].max() < 2e-6  # m: rates of the three joints set consistently
    assert err[..., 1:].max() < 20.0  # Pa: spools from their command history
    # a changed parameter changes the prediction
    other = simulate_windows(
        with_values(params, fit_parameters(params, ["valve.sonic_conductance"]), [2.0e-8]), batch
    )
    assert np.abs(other - pred)[..., 1:].max() > 1e3


def test_fit_keys_and_bounds() -> None:
    base = PlantParameters()
    ps = fit_parameters(base, DEFAULT_FIT)
    assert [p.path for p in ps] == list(DEFAULT_FIT)
    n = ps[0]
    assert (n.start, n.lower, n.upper) == (1.26, 1.0, 1.4)  # declared range
    c = ps[1]
    assert (c.lower, c.upper) == (3.0e-9, 1.2e-7)  # its fit range (docs/parameters.md), not a multiple
    for bad, needle in (
        (["valve.nope"], "not a numeric key"),
        (["muscle.force_alpha"], "not a numeric key"),
        (["valve.critical_ratio", "valve.critical_ratio"], "named twice"),
    ):
        with pytest.raises(IdentificationError, match=needle):
            fit_parameters(base, bad)


def _recording(path: Path, z: np.ndarray, volts: np.ndarray, p: np.ndarray) -> Path:
    n = len(z)
    cols = dict(
        t_s=np.arange(n) * 0.002, valve_left_v=volts[:, 0], valve_right_v=volts[:, 1], z_m=z,
        p_left_pa=p[:, 0], p_right_pa=p[:, 1],
    )  # fmt: skip
    path.write_text(recording_to_csv(cols))
    return path


def test_windows_of_a_recording() -> None:
    params = PlantParameters()
    volts, states = _open_loop_run(params)
    t = np.arange(len(volts)) * 0.002
    rec = Recording("r", t, volts[:, 0], volts[:, 1], states[:-1, 0], states[:-1, 2], states[:-1, 3])
    data = recording_windows([rec], params, DynamicsSettings(window_s=0.1, stride_s=0.05))
    assert data.batch.steps == 50 and len(data) == 8  # starts 10, 35, .. 185 (edges kept free)
    k = round(data.t_start[0] / 0.002)
    assert np.array_equal(data.measured[0, :, 0], rec.z[k + 1 : k + 51])
    assert data.batch.starts[0, 1] == pytest.approx(states[k, 1], abs=2e-3)  # Savitzky-Golay rate


BAD = {
    "missing column": "missing column(s) p_right_pa",
    "no excitation": "no excitation",
    "unknown key": "--fit valve.nope",
    "too short": "too short for one 0.2 s window",
}


@pytest.mark.parametrize("case", list(BAD))
def test_bad_input_exit_2_nothing_written(tmp_path: Path, capsys, case: str) -> None:
    n = 400 if case != "too short" else 80
    t = np.arange(n) * 0.002
    z = 0.05 * np.sin(3.0 * t) if case != "no excitation" else np.zeros(n)
    volts = np.column_stack([5.0 + 0.5 * np.sin(5 * t), 5.0 - 0.5 * np.sin(5 * t)])
    p = np.full((n, 2), 4e5)
    rec = _recording(tmp_path / "rec.csv", z, volts, p)
    if case == "missing column":
        text = rec.read_text().splitlines()
        rec.write_text("\n".join(",".join(line.split(",")[:-1]) for line in text) + "\n")
    argv = ["identify", "dynamics", str(rec), "--out", str(tmp_path / "out")]
    if case == "unknown key":
        argv += ["--fit", "valve.nope"]
    assert cli.main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and BAD[case] in err, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["rec.csv"]
    assert RECORDING_COLUMNS[0] == "t_s"
