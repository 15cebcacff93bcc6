"""The benchmark scripts and the IPOPT peer: the peer's model is the project's, and every script still runs.

The benchmark scripts are run as ``python -m benchmarks.<name> --quick`` in a child process from the
repository root (they are scripts, not part of the installed packages); the peer's CasADi model is loaded the
same way the scripts load it. No timing is asserted here: timings live in the scripts' output only.
"""

from __future__ import annotations

import importlib
import importlib.util
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[2]

casadi = pytest.importorskip("casadi", reason="the IPOPT peer needs the 'bench' extra (casadi)")


def _bench_module(name: str):
    """Import ``benchmarks.<name>``, the package loaded from this checkout's folder, whatever the cwd."""
    if "benchmarks" not in sys.modules:
        init = REPO / "benchmarks" / "__init__.py"
        spec = importlib.util.spec_from_file_location(
            "benchmarks", init, submodule_search_locations=[str(init.parent)]
        )
        package = importlib.util.module_from_spec(spec)
        sys.modules["benchmarks"] = package
        spec.loader.exec_module(package)
    return importlib.import_module(f"benchmarks.{name}")


@pytest.fixture(scope="module")
def model():
    from pam_axis.control.model import NominalModel

    return NominalModel.nominal()


def _random_states(rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """States over the operating range (phi past the end stops, 1..7 bar), inputs to the valve limits."""
    x = np.column_stack(
        [
            rng.uniform(-0.5, 0.5, n),
            rng.uniform(-3.0, 3.0, n),
            rng.uniform(1.0e5, 7.0e5, n),
            rng.uniform(1.0e5, 7.0e5, n),
        ]
    )
    u = rng.uniform(-2.0e3, 2.0e3, (n, 2))
    tau_u = rng.uniform(-50.0, 50.0, n)
    return x, u, tau_u


def test_peer_dynamics_equal_the_control_model(model):
    """The CasADi expressions of eq. (1) + (6) equal the control model's rhs to 1e-9 at random states."""
    peer_model = _bench_module("peer_model")
    f = peer_model.rhs_function(model)
    rng = np.random.default_rng(20260614)
    x, u, tau_u = _random_states(rng, 200)
    for xi, ui, ti in zip(x, u, tau_u, strict=True):
        got = np.asarray(f(xi, ui, ti)).ravel()
        want = model.rhs(xi, ui, ti)
        np.testing.assert_allclose(got, want, rtol=1e-9, atol=0.0)


def test_peer_euler_step_equals_the_control_model(model):
    """The peer's discrete map is the project's explicit-Euler step at t_s = 2 ms."""
    peer_model = _bench_module("peer_model")
    ts = 0.002
    step = peer_model.euler_function(model, ts)
    rng = np.random.default_rng(7)
    x, u, tau_u = _random_states(rng, 50)
    for xi, ui, ti in zip(x, u, tau_u, strict=True):
        np.testing.assert_allclose(
            np.asarray(step(xi, ui, ti)).ravel(), model.step(xi, ui, ti, ts), rtol=1e-9
        )


def test_peer_input_bounds_equal_the_project_bounds(model):
    """The peer's valve-capacity constraint is the bound the project's NMPC projects onto (0.5..7.5 bar)."""
    peer_model = _bench_module("peer_model")
    bounds = peer_model.input_bounds_function(model)
    for p in np.linspace(0.5e5, 7.5e5, 57):
        lo, hi = (float(v) for v in bounds(p))
        want_lo, want_hi = model.input_bounds(p)
        assert lo == pytest.approx(want_lo, rel=1e-12, abs=1e-9)
        assert hi == pytest.approx(want_hi, rel=1e-12, abs=1e-9)
        assert lo < hi


def test_peer_nmpc_respects_bounds_and_reaches_a_setpoint(model):
    """On the control model itself the IPOPT peer (M = 75) settles phi at a set point within the bounds."""
    peer_nmpc = _bench_module("peer_nmpc")
    from pam_axis.control.flatness import flat_point

    cfg = peer_nmpc.PeerConfig()
    ctrl = peer_nmpc.IpoptNmpc(model, cfg)
    th = model.theta
    target = 0.02
    d = flat_point(th, target, 0.0, 0.0, 0.0, 4.0e5, 0.0, 0.0)
    xd = np.tile(np.array(d[:4]), (cfg.horizon, 1))
    ud = np.zeros((cfg.horizon, 2))
    x = np.array([0.0, 0.0, 4.0e5, 4.0e5])
    saturated = 0
    for _ in range(150):  # 0.3 s: within both bounds below from the 118th step on
        u = ctrl.solve(x, xd, ud, 0.0)
        for side in (0, 1):
            lo, hi = model.input_bounds(x[2 + side])
            assert lo <= u[side] <= hi
            saturated += min(u[side] - lo, hi - u[side]) < 1e-3 * (hi - lo)
        # The bounds are IPOPT's constraints, not a clip after the fact: a converged U_0 meets them to its
        # tolerance (the cold first solve may stop at the iteration limit on an interior-point iterate).
        if ctrl.last.success:
            assert ctrl.last.bound_excess <= 1e-3 * 2.0e3
        x = model.step(x, u, 0.0, cfg.sample_time)
    assert saturated > 0  # the 20 mrad step is fast enough to drive a valve to its limit
    assert abs(x[0] - target) < 1e-4
    assert abs(x[1]) < 1e-2
    assert ctrl.stats.failures == 0
    # Only the first solves after the 15 mm step (cold start, far from the target) may use all iterations.
    assert max(ctrl.stats.iterations[5:]) < cfg.max_iter


@pytest.mark.parametrize(
    "script",
    [
        "nmpc_step",
        "peer_ipopt",
        "peer_tuning",
        "peers",
        "closed_loop",
        "loop_profile",
        "rollout_scaling",
        "identify",
        "identify_coverage",
        "cold_start",
        "command_wall",
        "bridge",
        "bridge_cycle",
        "pacing",
        "twin_structures",
        "rti_speed",
    ],
)
# a child process per script, 5-60 s each: the whole suite (CI's readme environment) runs them
@pytest.mark.slow
def test_benchmark_script_runs_quick(script: str, tmp_path: Path):
    """Each benchmark script runs end to end with --quick, exits 0 and writes its JSON and markdown."""
    json_out = tmp_path / f"{script}.json"
    md_out = tmp_path / f"{script}.md"
    env = dict(os.environ)
    env.pop("PYTHONPATH", None)
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            f"benchmarks.{script}",
            "--quick",
            "--json-out",
            str(json_out),
            "--md-out",
            str(md_out),
        ],
        cwd=REPO,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    data = json.loads(json_out.read_text())
    assert data["machine"]["nproc"] >= 1
    assert md_out.read_text().lstrip().startswith(("|", "#", "Measured"))
    assert "|" in md_out.read_text()


def test_peer_controller_rejects_a_different_horizon():
    """The peer must predict over the controller's horizon and sample time, or the comparison is void."""
    peer_controller = _bench_module("peer_controller")
    peer_nmpc = _bench_module("peer_nmpc")
    from pam_axis.control.controller import ControllerConfig
    from pam_axis.control.trajectory import Reference

    ref = Reference.plan(
        start_m=-0.1, waypoints_m=[0.1], dwell_s=0.1, max_velocity=0.8, max_acceleration=3.0, max_jerk=30.0
    )
    with pytest.raises(ValueError, match="horizon"):
        peer_controller.PeerController(
            ControllerConfig(horizon=75), ref, peer=peer_nmpc.PeerConfig(horizon=50)
        )


def test_common_helpers_summarise_and_refuse_bad_input(tmp_path: Path):
    """Check the helpers: summaries, tables and JSON.

    time_summary gives the median / p99 / max of its samples; tables refuse ragged rows; JSON is written
    atomically with NaN as null.
    """
    common = _bench_module("common")
    s = common.time_summary(np.arange(1.0, 101.0))
    assert s["median_s"] == pytest.approx(50.5)
    assert s["p99_s"] == pytest.approx(99.01)
    assert s["max_s"] == 100.0 and s["count"] == 100
    with pytest.raises(ValueError, match="at least one"):
        common.time_summary([])
    with pytest.raises(ValueError, match="non-finite"):
        common.time_summary([1.0, float("nan")])
    with pytest.raises(ValueError, match="cells"):
        common.text_table(["a", "b"], [["1"]])
    path = common.write_json(tmp_path / "sub" / "r.json", {"x": float("nan"), "y": np.float64(2.0)})
    assert json.loads(path.read_text()) == {"x": None, "y": 2.0}
    assert [p.name for p in path.parent.iterdir()] == ["r.json"]


def test_peer_mass_input_equals_the_control_model_at_that_mass(model):
    """With the carriage mass as an input the peer's Euler step is the control model's at that mass."""
    from pam_axis.control.model import MC, rhs

    peer_model = _bench_module("peer_model")
    ts = 0.002
    step = peer_model.euler_function(model, ts, mass_input=True)
    heavy = model.theta.copy()
    heavy[MC] = 43.0
    rng = np.random.default_rng(7)
    x, u, tau_u = _random_states(rng, 50)
    for xi, ui, ti in zip(x, u, tau_u, strict=True):
        got = np.asarray(step(xi, ui, ti, 43.0)).ravel()
        np.testing.assert_allclose(got, xi + ts * rhs(heavy, xi, ui, float(ti)), rtol=1e-9, atol=0.0)


@pytest.mark.parametrize("offset", [0.0002, 0.005])
def test_hpipm_peer_takes_the_rti_step(model, offset: float):
    """From the same state, guess and reference, HPIPM's QP step equals the rti kernel's (same OCP).

    0.2 mm from the set point no bound is active; 5 mm away the valves saturate (HPIPM's interior point
    against the kernel's interior point and polish).
    """
    from pam_axis.control.config import ControllerConfig
    from pam_axis.control.flatness import flat_grid
    from pam_axis.control.model import MC
    from pam_axis.control.rti.kernel import INFO, INFO_ACTIVE, RtiOptions, RtiWorkspace, rti_step

    peer_nmpc = _bench_module("peer_nmpc")
    cfg = ControllerConfig(method="rti")
    m = cfg.horizon
    grid = np.tile([0.0, 0.0, 0.0, 0.0, 4.0e5, 0.0], (m + 1, 1))
    xd, ud = np.empty((m + 1, 4)), np.empty((m + 1, 2))
    flat_grid(model.theta, grid, 0.0, xd, ud)
    x0 = xd[0] + np.array([offset, 0.0, 0.0, 0.0])
    opts = RtiOptions(
        cfg.sample_time,
        np.asarray(cfg.rti_state_weights, dtype=float),
        cfg.rti_input_weight,
        cfg.rti_rate_weight,
        cfg.input_scale,
        cfg.rti_qp_tol,
        cfg.rti_qp_max_iter,
    )
    u = ud[:m].copy()
    out, info = np.zeros(2), INFO.zeros()
    rti_step(model.theta, tuple(opts), RtiWorkspace(m).buffer, x0, 0.0, u, ud[0].copy(), grid, 0, info, out)
    peer = peer_nmpc.HpipmRti(model, peer_nmpc.StageCost.from_config(cfg))
    got = peer.solve_horizon(x0, xd, ud, 0.0, float(model.theta[MC]))
    assert peer.last.success
    np.testing.assert_allclose(got, out, rtol=0.0, atol=1e-4 * cfg.input_scale)
    assert (info[INFO_ACTIVE] > 0) == (offset > 0.001)  # the bounds matter only in the second case
