"""``pam-axis list``: the built-in scenarios with their descriptions."""

from __future__ import annotations

import argparse

from pam_axis.errors import input_context
from pam_axis.scenarios.cli.main import EXIT_OK
from pam_axis.scenarios.schema.scenario import builtin_names, load_builtin


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Declare the arguments of ``pam-axis list``."""
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    """Print one line per built-in scenario: its name and description."""
    names = builtin_names()
    width = max((len(n) for n in names), default=0)
    for name in names:
        with input_context(f"built-in scenario {name}"):
            scenario = load_builtin(name)
        print(f"{name:<{width}}  {scenario.description}")
    return EXIT_OK
