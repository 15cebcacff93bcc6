"""Running the command line on hostile input: exit 2, one line, nothing written, no simulation started."""

from __future__ import annotations

from pathlib import Path

import pytest

from pam_axis.scenarios.cli.main import main
from pam_axis.twin.plant import Twin


def everything_under(path: Path) -> list[str]:
    """Every path below ``path``, relative to it, sorted."""
    return sorted(str(p.relative_to(path)) for p in path.rglob("*"))


def _no_step(self, *args, **kwargs):
    raise AssertionError("a refused input must not start a simulation")


def refuse(argv: list[str], message: str, capsys, root: Path, keep: tuple[str, ...] = ()) -> str:
    """Run the CLI: exit 2, one line containing ``message``, nothing written anywhere under ``root``.

    The twin's step fails the test while the command runs: a refusal comes before any simulation.
    """
    before = set(everything_under(root))
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(Twin, "step", _no_step)
        code = main(argv)
    assert code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("pam-axis: error: "), err
    assert message in err, err
    assert "Traceback" not in err
    assert set(everything_under(root)) == before | set(keep)
    return err
