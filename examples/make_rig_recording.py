"""Make the example rig recordings in ``examples/rig/``.

The "rig" is the twin with a perturbed parameter file, ``rig.toml`` (the truth an identification is compared
against): polytropic exponent 1.20 (nominal 1.26), force map x0.95, sonic conductance 2.42e-8 m^3/(s Pa)
(-12 %), critical ratio 0.36 (0.30), carriage Coulomb and viscous friction and pivot friction x2, carriage
24 kg (18 kg). Its sensors are the twin's: quantised encoder, noisy pressure sensors.

- ``rec.csv``: the built-in ``identification`` experiment on the rig (30 s; the scenario's noise seed, 0),
  what ``pam-axis run identification --plant rig.toml --recording rec.csv`` writes;
- ``held_out.csv``: the ``nominal`` scenario on the rig with another noise seed (7), for ``identify dynamics
  --validate``.

Run ``python examples/make_rig_recording.py [--out DIR]``; the runs are deterministic, so the shipped files
are regenerated exactly (tests/twin/identification/test_identify_rig.py checks it). The files are written
only when both runs
have succeeded.
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
from pathlib import Path

from pam_axis.scenarios.cli import main as cli
from pam_axis.twin.param_files import apply_tables, dump_parameters, get_value
from pam_axis.twin.params import PlantParameters

HERE = Path(__file__).resolve().parent
#: The rig's values where it differs from the parameter set: ``table.key`` -> value (SI).
RIG = {
    "mechanics.carriage_mass": 24.0,
    "muscle.polytropic_exponent": 1.20,
    "muscle.force_scale": 0.95,
    "valve.sonic_conductance": 2.42e-8,
    "valve.critical_ratio": 0.36,
    "friction.carriage_coulomb": 20.0,
    "friction.carriage_viscous": 40.0,
    "friction.pivot_coulomb": 0.2,
}
#: Noise seed of the held-out recording (the identification experiment keeps its scenario's seed).
HELD_OUT_SEED = 7
FILES = ("rig.toml", "rec.csv", "held_out.csv")


def rig_parameters() -> PlantParameters:
    """Return the rig's parameter set: the defaults with :data:`RIG`."""
    tables: dict[str, dict[str, float]] = {}
    for path, value in RIG.items():
        table, _, key = path.partition(".")
        tables.setdefault(table, {})[key] = value
    return apply_tables(PlantParameters(), tables)


def rig_toml() -> str:
    """Return the text of ``rig.toml``: the rig's values, each with the nominal one it replaces."""
    nominal = PlantParameters()
    sources = {path: f"example rig, nominal {get_value(nominal, path):g}" for path in RIG}
    header = (
        'The example "rig" of examples/rig/: the twin with these values\n'
        "(python examples/make_rig_recording.py); the truth to compare identify dynamics on rec.csv against."
    )
    return dump_parameters(rig_parameters(), keys=RIG, sources=sources, header=header)


def _run(argv: list[str]) -> None:
    code = cli.main(argv)
    if code != 0:
        raise SystemExit(f"pam-axis {' '.join(argv)}: exit {code}")


def make(out: Path) -> list[Path]:
    """Write ``rig.toml``, ``rec.csv`` and ``held_out.csv`` into ``out``; returns their paths."""
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        (work / "rig.toml").write_text(rig_toml(), encoding="utf-8")
        plant = ["--plant", str(work / "rig.toml")]
        recording = ["--recording", str(work / "rec.csv")]
        _run(["run", "identification", *plant, *recording, "--out", str(work / "e")])
        held_out = ["--seed", str(HELD_OUT_SEED), "--recording", str(work / "held_out.csv")]
        _run(["run", "nominal", *plant, *held_out, "--out", str(work / "h")])
        out.mkdir(parents=True, exist_ok=True)
        paths = []
        for name in FILES:
            shutil.copyfile(work / name, out / name)
            paths.append(out / name)
    return paths


def main() -> None:
    """Write the example rig files (command line: ``--out``)."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=HERE / "rig", help="directory (examples/rig)")
    args = parser.parse_args()
    for path in make(args.out):
        print(f"wrote {path} ({path.stat().st_size / 1e3:.0f} kB)")


if __name__ == "__main__":
    main()
