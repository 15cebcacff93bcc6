"""Make the example bench files in ``examples/bench/``.

They are what a tensile bench, a volume bench and a flow bench would record on a rig whose muscle has the
measured DMSP force map (fit B of the parameter set).

- ``force.csv``: fit B of eq. (7) (Martens & Boblan, Actuators 2017, 6(4):33), contractions 0..25 % in 1 %
  steps, 0.5..6 bar gauge in 0.5 bar steps, taut points only (force above 20 N); each reading the average of
  both approach directions, with 5 N rms load-cell noise; the regulator holds the level to 2 kPa rms and the
  pressure sensor reads it with 500 Pa rms noise.
- ``volume.csv``: the parameter set's eq. (5) at the same kind of grid (2 % steps, 1 bar steps), 1.5 cm^3 rms
  noise (water displacement).
- ``valve_flow.csv``: the twin's valve model with C_max = 2.4e-8 m^3/(s Pa), b = 0.35, overlap 0.1 V,
  leakage 1 %; ISO 6358-1 bench: upstream held at 7 bar (and 4 bar when venting), downstream throttled over
  pressure ratios 0.15..0.95, 32 voltages; flow meter noise 0.5 % of the reading + 2 mg/s.

Run ``python examples/make_bench_data.py [--out DIR] [--seed N]``; seeded (10 by default), so the shipped
files are regenerated exactly (tests/scenarios/test_cli_identify.py checks it).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from pam_axis.twin.identification.valve import PortPressures, valve_flow
from pam_axis.twin.params import ATMOSPHERE_PA, BAR, Muscle, Valve
from pam_axis.twin.physics.muscle import force_coefficients, muscle_force, volume

HERE = Path(__file__).resolve().parent
#: The rig's valve: what the flow bench measures.
RIG_VALVE = Valve(sonic_conductance=2.4e-8, critical_ratio=0.35, overlap=0.1, leakage=0.01)
#: The rig's muscle: fit B force map, the parameter set's volume characteristic.
RIG_MUSCLE = Muscle.with_force_map("measured")
TAUT_N = 20.0


def _write(path: Path, columns: dict[str, np.ndarray], formats: dict[str, str]) -> None:
    names = list(columns)
    lines = [",".join(names)]
    for i in range(len(columns[names[0]])):
        lines.append(",".join(format(columns[c][i], formats[c]) for c in names))
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")


def _true_force(dl: float, p: float) -> float:
    a, b = force_coefficients(RIG_MUSCLE)
    return muscle_force(a, b, dl, p)[0]


def force_bench(rng: np.random.Generator) -> dict[str, np.ndarray]:
    """Tensile bench on the fit-B muscle."""
    lm = RIG_MUSCLE.length
    rows = []
    for gauge_bar in np.arange(0.5, 6.01, 0.5):
        for kappa in np.arange(0.0, 0.2501, 0.01):
            dl_set = kappa * lm
            p_true = ATMOSPHERE_PA + gauge_bar * BAR + rng.normal(0.0, 2e3)
            dl_true = dl_set + rng.normal(0.0, 2e-5)
            f_true = _true_force(dl_true, p_true)
            if f_true < TAUT_N:
                continue
            rows.append((dl_set, p_true + rng.normal(0.0, 500.0), f_true + rng.normal(0.0, 5.0)))
    data = np.array(rows)
    return {"contraction_m": data[:, 0], "pressure_pa": data[:, 1], "force_n": data[:, 2]}


def volume_bench(rng: np.random.Generator) -> dict[str, np.ndarray]:
    """Volume bench (water displacement) on the same muscle, taut points only."""
    m = RIG_MUSCLE
    rows = []
    for gauge_bar in np.arange(1.0, 6.01, 1.0):
        for kappa in np.arange(0.0, 0.2501, 0.02):
            dl = kappa * m.length
            p_true = ATMOSPHERE_PA + gauge_bar * BAR + rng.normal(0.0, 2e3)
            if _true_force(dl, p_true) < TAUT_N:
                continue
            v = volume(m.volume_a, m.volume_b0, m.volume_b1, dl, p_true)[0]
            rows.append((dl, p_true + rng.normal(0.0, 500.0), v + rng.normal(0.0, 1.5e-6)))
    data = np.array(rows)
    return {"contraction_m": data[:, 0], "pressure_pa": data[:, 1], "volume_m3": data[:, 2]}


def valve_bench(rng: np.random.Generator) -> dict[str, np.ndarray]:
    """ISO 6358-1 flow bench on the rig's valve."""
    ports = PortPressures.nominal()
    steps = np.array([0.0, 0.05, 0.1, 0.15, 0.2, 0.3, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0, 4.5, 5.0])
    ratios = np.array([0.15, 0.2, 0.25, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.85, 0.9, 0.95])
    rows = []
    for u in np.concatenate([5.0 + steps, 5.0 - steps[1:]]):
        for p_up_set in (7e5,) if u >= 5.0 else (7e5, 4e5):
            for r in ratios:
                p_down_set = r * p_up_set
                if p_down_set < ATMOSPHERE_PA:
                    continue
                p_up = p_up_set + rng.normal(0.0, 1e3)
                p_down = p_down_set + rng.normal(0.0, 1e3)
                mdot = valve_flow(RIG_VALVE, np.array([u]), np.array([p_up]), np.array([p_down]), ports)[0]
                noise = rng.normal(0.0, 0.005 * abs(mdot) + 2e-6)
                rows.append((u, p_up + rng.normal(0.0, 500.0), p_down + rng.normal(0.0, 500.0), mdot + noise))
    data = np.array(rows)
    return {
        "voltage_v": data[:, 0],
        "upstream_pa": data[:, 1],
        "downstream_pa": data[:, 2],
        "mass_flow_kg_s": data[:, 3],
    }


def make(out: Path, seed: int = 10) -> list[Path]:
    """Write the three files into ``out``; returns their paths."""
    out.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    files = {
        "force.csv": (force_bench(rng), {"contraction_m": ".5f", "pressure_pa": ".0f", "force_n": ".2f"}),
        "volume.csv": (volume_bench(rng), {"contraction_m": ".5f", "pressure_pa": ".0f", "volume_m3": ".4e"}),
        "valve_flow.csv": (
            valve_bench(rng),
            {"voltage_v": ".2f", "upstream_pa": ".0f", "downstream_pa": ".0f", "mass_flow_kg_s": ".4e"},
        ),
    }
    paths = []
    for name, (columns, formats) in files.items():
        _write(out / name, columns, formats)
        paths.append(out / name)
    return paths


def main() -> None:
    """Write the example bench files (command line: ``--out``, ``--seed``)."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=HERE / "bench", help="directory (examples/bench)")
    parser.add_argument("--seed", type=int, default=10, help="seed of the noise (10)")
    args = parser.parse_args()
    for path in make(args.out, args.seed):
        print(f"wrote {path}")


if __name__ == "__main__":
    main()
