"""Running the command line on hostile input: exit 2, one line, nothing written."""

from __future__ import annotations

from pathlib import Path

from pam_axis.scenarios.cli.main import main


def everything_under(path: Path) -> list[str]:
    """Every path below ``path``, relative to it, sorted."""
    return sorted(str(p.relative_to(path)) for p in path.rglob("*"))


def refuse(argv: list[str], message: str, capsys, root: Path, keep: tuple[str, ...] = ()) -> str:
    """Run the CLI: exit 2, one line containing ``message``, nothing written anywhere under ``root``."""
    before = set(everything_under(root))
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("pam-axis: error: "), err
    assert message in err, err
    assert "Traceback" not in err
    assert set(everything_under(root)) == before | set(keep)
    return err
