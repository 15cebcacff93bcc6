"""``pam-axis params``: print the plant parameter set."""

from __future__ import annotations

import argparse
import json

from pam_axis.twin.params import PlantParameters


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Declare the arguments of ``pam-axis params``."""
    p.add_argument("--json", action="store_true", help="machine-readable JSON")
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
    """Print the parameters as JSON or as a table."""
    tree = PlantParameters().describe()
    if args.json:
        print(json.dumps(tree, indent=2))
        return 0
    for name, entry in _flatten(tree):
        value = entry["value"]
        text = ", ".join(f"{v:.6g}" for v in value) if isinstance(value, list) else f"{value:.6g}"
        print(f"{name:<34} {text:>24} {entry['unit']:<12} {entry['source']}")
    return 0
