"""Hostile but realistic input: names that are paths, unbounded work, tracebacks.

One line, exit 2, nothing written.

Every refusal here must happen before any simulation: the twin's step is made to fail the test if it is
called.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from hostile_helpers import refuse

from pam_axis.limits import MAX_GRID_VALUES, MAX_NAME_LENGTH, MAX_SWEEP_SAMPLES, MAX_TOML_DEPTH
from pam_axis.scenarios.cli.main import EXIT_CODES, EXIT_INTERNAL, main


def spec(path: Path, body: str, name: str = '"s"') -> Path:
    path.write_text(f'name = {name}\nscenario = "nominal"\nduration_s = 0.1\n{body}', encoding="utf-8")
    return path


# ------------------------------------------------------------------------------------------------ names


@pytest.mark.parametrize(
    "name",
    [
        '"x/../../../ESCAPED"',
        '"../up"',
        '"/abs"',
        '"a\\\\b"',
        '".hidden"',
        '"abc\\n"',
        '""',
        f'"{"n" * 300}"',
    ],
)
def test_sweep_name_is_a_name_never_a_path(name, workdir, capsys):
    src = spec(workdir / "s.toml", "[grid]\ncarriage_mass_kg = [18.0]\n", name=name)
    refuse(["sweep", str(src)], "is not accepted: must be 1-64 letters", capsys, workdir.parent)


@pytest.mark.parametrize("name", ['"abc\\n"', '"x/../y"', f'"{"n" * (MAX_NAME_LENGTH + 1)}"'])
def test_scenario_name_is_a_name_never_a_path(name, workdir, capsys):
    src = workdir / "sc.toml"
    src.write_text(f"name = {name}\n", encoding="utf-8")
    refuse(["run", str(src)], "is not accepted", capsys, workdir.parent)


# ------------------------------------------------------------------------------------------ bounded work


def test_replay_longer_than_the_bound_is_refused_before_it_runs(workdir, capsys):
    src = workdir / "in.csv"
    src.write_text("t_s,valve_left_v,valve_right_v\n0,5,5\n1000000,5,5\n", encoding="utf-8")
    refuse(["replay", str(src), "--out", "o"], "a replay covers at most 3600 s", capsys, workdir.parent)
    src.write_text("t_s,valve_left_v,valve_right_v\n1e300,5,5\n1e301,5,5\n", encoding="utf-8")
    refuse(["replay", str(src), "--out", "o"], "a replay covers at most", capsys, workdir.parent)


@pytest.mark.parametrize(
    ("body", "message"),
    [
        (
            "[grid]\ncarriage_mass_kg = {start = 1, stop = 500, step = 1e-9}\n",
            f"at most {MAX_GRID_VALUES} per",
        ),
        ("[grid]\ncarriage_mass_kg = {start = 10, stop = 40, step = nan}\n", "must be finite numbers"),
        ("[grid]\ncarriage_mass_kg = {start = 10, stop = inf, step = 1}\n", "must be finite numbers"),
        (
            "[grid]\ncarriage_mass_kg = {start = 10, stop = 40, step = 0.05}\n"
            "friction_scale = {start = 0.5, stop = 2, step = 0.01}\n",
            f"at most {MAX_SWEEP_SAMPLES} per sweep",
        ),
        (
            "[monte_carlo]\nsamples = 1000000000\ncarriage_mass_kg = {uniform = [18, 43]}\n",
            "must be in [1, 10000]",
        ),
        (
            "[grid]\ncarriage_mass_kg = [18.0, 25.0]\n[monte_carlo]\nsamples = 9000\n"
            "friction_scale = {uniform = [0.5, 2]}\n",
            "2 x 9000 = 18000 samples",
        ),
    ],
)
def test_sweep_work_is_bounded_up_front(body, message, workdir, capsys):
    src = spec(workdir / "s.toml", body)
    refuse(["sweep", str(src), "--out", "o"], message, capsys, workdir.parent)


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--workers", "1000"], "is more than the"),
        (["--duration-s", "1e9"], "must be 0.004..3600 s"),
        (["--duration-s", "inf"], "must be 0.004..3600 s"),
        (["--duration-s", "0.001"], "must be 0.004..3600 s"),
        (["--engine", "dask", "--scheduler", "not a url"], "is not a scheduler address"),
        (["--out", ""], "--out is empty"),
    ],
)
def test_sweep_options_are_bounded(extra, message, workdir, capsys):
    src = spec(workdir / "s.toml", "[grid]\ncarriage_mass_kg = [18.0]\n")
    argv = ["sweep", str(src), *extra]
    if "--out" not in extra:
        argv += ["--out", "o"]
    refuse(argv, message, capsys, workdir.parent)


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--p-left0-bar", "1e9", "--p-right0-bar", "4"], "--p-left0-bar = 1000000000.0 is out of range"),
        (["--p-mean0-bar", "nan"], "--p-mean0-bar = nan is out of range"),
        (["--seed", str(2**64)], "--seed = 18446744073709551616 is out of range"),
    ],
)
def test_replay_options_are_checked_like_run(extra, message, workdir, capsys):
    src = workdir / "in.csv"
    src.write_text("t_s,valve_left_v,valve_right_v\n0,5,5\n0.1,5,5\n", encoding="utf-8")
    refuse(["replay", str(src), "--out", "o", *extra], message, capsys, workdir.parent)


def test_run_shorter_than_two_samples_and_empty_out(workdir, capsys):
    refuse(["run", "nominal", "--duration-s", "0.001"], "duration_s", capsys, workdir.parent)
    refuse(["run", "nominal", "--out", ""], "--out is empty", capsys, workdir.parent)


# ------------------------------------------------------------------------------------------- bad files


def test_non_utf8_and_deeply_nested_toml(workdir, capsys):
    bad = workdir / "latin1.toml"
    bad.write_bytes('name = "caf\xe9"\n'.encode("latin-1"))
    refuse(["run", str(bad)], "not UTF-8 text", capsys, workdir.parent)
    refuse(["sweep", str(bad)], "not UTF-8 text", capsys, workdir.parent)
    deep = workdir / "deep.toml"
    deep.write_text('name = "d"\nx = ' + "[" * (MAX_TOML_DEPTH + 5) + "]" * (MAX_TOML_DEPTH + 5) + "\n")
    refuse(["run", str(deep)], "nested too deeply", capsys, workdir.parent)
    very_deep = workdir / "very_deep.toml"
    very_deep.write_text('name = "d"\nx = ' + "[" * 100_000 + "]" * 100_000 + "\n")
    refuse(["sweep", str(very_deep)], "nested too deeply", capsys, workdir.parent)


def test_sweep_into_a_non_empty_folder_keeps_the_users_files(workdir, capsys):
    out = workdir / "o"
    out.mkdir()
    (out / "summary.md").write_text("my notes\n")
    src = spec(workdir / "s.toml", "[grid]\ncarriage_mass_kg = [18.0]\n")
    refuse(["sweep", str(src), "--out", str(out)], "is not empty", capsys, workdir.parent)
    assert (out / "summary.md").read_text() == "my notes\n"


# ---------------------------------------------------------------------------------------- the one guard


def test_an_unexpected_error_is_one_line_with_a_pointer(monkeypatch, tmp_path, capsys):
    import pam_axis.scenarios.cli.params as params_cmd

    def broken(args):
        raise RuntimeError("something deep\nwith a second line")

    monkeypatch.setattr(params_cmd, "run", broken)
    monkeypatch.delenv("PAM_AXIS_TRACEBACK", raising=False)
    assert main(["params"]) == EXIT_INTERNAL
    err = capsys.readouterr().err
    assert err == (
        "pam-axis: internal error: RuntimeError: something deep "
        "(run with --traceback or PAM_AXIS_TRACEBACK=1 for the full trace)\n"
    )
    assert main(["--traceback", "params"]) == EXIT_INTERNAL
    err = capsys.readouterr().err
    assert "Traceback (most recent call last)" in err and err.endswith("for the full trace)\n")


def test_exit_codes_are_in_the_help(capsys):
    with pytest.raises(SystemExit):
        main(["--help"])
    out = " ".join(capsys.readouterr().out.split())
    for code, text in EXIT_CODES.items():
        assert f"{code} {' '.join(text.split())}" in out


def test_broken_pipe_exits_quietly(tmp_path):
    """The reader of stdout is gone before anything is written (like ``| head`` that has had enough)."""
    import subprocess
    import sys

    script = "import sys; from pam_axis.scenarios.cli.main import main; sys.exit(main(['params', '--json']))"
    proc = subprocess.Popen(
        [sys.executable, "-c", script], stdout=subprocess.PIPE, stderr=subprocess.PIPE, cwd=tmp_path
    )
    proc.stdout.close()  # the interpreter takes far longer to start than this: every write finds no reader
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=60) == 141
    assert err == ""


def test_sigterm_is_handled_like_ctrl_c(tmp_path):
    """SIGTERM once the run is under way (its .rrd sink is open): a message, exit 143, nothing left."""
    import signal
    import subprocess
    import sys
    import time

    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen(
        [sys.executable, "-m", "pam_axis", "run", "nominal", "--out", "o", "--save", "r.rrd"],
        cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env,
    )  # fmt: skip
    deadline = time.monotonic() + 120
    while not any(p.name.endswith(".partial") for p in tmp_path.iterdir()):  # the sink is open: running
        assert proc.poll() is None and time.monotonic() < deadline
        time.sleep(0.05)
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(timeout=60) == 143
    assert "terminated" in proc.stderr.read().decode()
    assert sorted(p.name for p in tmp_path.iterdir()) == []


def test_sigterm_inside_a_native_callback_is_not_lost():
    """A SIGTERM whose handler runs inside a ctypes callback is raised again once the callback returned.

    numba's compiler calls back into Python while a command runs; an exception raised there is only reported.
    """
    import ctypes
    import signal
    import time

    from pam_axis.scenarios.cli import main as cli

    callback_type = ctypes.CFUNCTYPE(None)

    @callback_type
    def interrupted() -> None:  # what llvmlite's object-cache callback does when SIGTERM lands in it
        raise cli.Terminated

    previous = cli._install_sigterm()
    try:
        with pytest.raises(cli.Terminated):
            interrupted()  # ctypes reports the exception and returns; the signal follows
            deadline = time.monotonic() + 5.0
            while time.monotonic() < deadline:
                time.sleep(0.001)
        assert signal.getsignal(signal.SIGTERM) is cli._on_sigterm
    finally:
        cli._restore_sigterm(previous)
    assert signal.getsignal(signal.SIGTERM) is not cli._on_sigterm
