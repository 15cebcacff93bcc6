"""``pam-axis params``: print the plant parameter set, or write it as a parameter file (``--toml``)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from pam_axis.errors import InputError
from pam_axis.twin.param_files import dump_parameters, load_parameter_file
from pam_axis.twin.params import PlantParameters


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Declare the arguments of ``pam-axis params``."""
    p.add_argument("--json", action="store_true", help="machine-readable JSON")
    p.add_argument(
        "--toml",
        action="store_true",
        help="a plant parameter file (TOML, one table per parameter class, unit and source per key)",
    )
    p.add_argument("--out", metavar="FILE", help="with --toml: write the file here (must not exist)")
    p.add_argument("--plant", metavar="FILE.toml", help="the parameter set of this (partial) parameter file")
    p.set_defaults(handler=run)


def _flatten(tree: dict, prefix: str = "") -> list[tuple[str, dict]]:
    rows: list[tuple[str, dict]] = []
    for key, val in tree.items():
        if isinstance(val, dict) and "value" not in val:
            rows.extend(_flatten(val, f"{prefix}{key}."))
        else:
            rows.append((f"{prefix}{key}", val))
    return rows


def run(args: argparse.Namespace) -> int:
    """Print the parameters as JSON, TOML or a table, or write the TOML file."""
    from pam_axis.atomic import write_file

    if args.out and not args.toml:
        raise InputError("--out goes with --toml")
    if args.json and args.toml:
        raise InputError("--json and --toml: choose one")
    params = PlantParameters()
    if args.plant:
        params = load_parameter_file(args.plant)  # a ParameterFileError is an InputError
    if args.toml:
        header = f"from {Path(args.plant).name} on top of the defaults" if args.plant else ""
        text = dump_parameters(params, header=header)
        if args.out:
            out = Path(args.out)
            if out.exists():
                raise InputError(f"--out {out}: exists (choose another name or remove it)")
            if not out.parent.is_dir():
                raise InputError(f"--out {out}: no such directory {out.parent}")
            write_file(out, text)
            print(f"wrote {out}")
        else:
            print(text, end="")
        return 0
    tree = params.describe()
    if args.json:
        print(json.dumps(tree, indent=2))
        return 0
    for name, entry in _flatten(tree):
        value = entry["value"]
        if isinstance(value, list):
            text = ", ".join(f"{v:.6g}" for v in value)
        elif value is None or isinstance(value, str):  # not given (an optional key), or a choice
            text = "not given" if value is None else value
        else:
            text = f"{value:.6g}"
        print(f"{name:<34} {text:>24} {entry['unit']:<12} {entry['source']}")
    return 0
