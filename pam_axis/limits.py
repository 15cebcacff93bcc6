"""Bounds on the work a user's input can ask for, checked before any work starts.

A small file must not be able to plan a simulation of days, a sweep of a billion samples or a process per
sample. Every command checks its inputs against these bounds up front and refuses with one line that names
the bound; within them, memory stays proportional to the output asked for.
"""

from __future__ import annotations

#: Longest simulated time of one run, replay or sweep sample, s (1 h: 1.8 million 2 ms samples, about 250 MB
#: of series).
MAX_SIM_TIME_S = 3600.0
#: Most samples one sweep may have (grid points x Monte Carlo draws).
MAX_SWEEP_SAMPLES = 10_000
#: Most values one grid variation may have.
MAX_GRID_VALUES = 1_000
#: Most worker processes of a sweep on the local engine per core of the machine (a Dask cluster is sized by
#: its owner instead).
MAX_WORKERS_PER_CORE = 1
#: Longest name of a scenario or sweep, characters (it becomes a directory name).
MAX_NAME_LENGTH = 64
#: Deepest nesting of tables and arrays accepted in a TOML input file.
MAX_TOML_DEPTH = 16
#: Largest table file (a recording, bench data) accepted, bytes: a recording of MAX_SIM_TIME_S at 2 ms is
#: about 220 MB of CSV.
MAX_TABLE_BYTES = 256 << 20
#: Most data rows of one table file (a recording of MAX_SIM_TIME_S at 2 ms has 1.8 million).
MAX_TABLE_ROWS = 2_000_000


def check_workers(workers: int | None, engine: str, scheduler: str | None) -> None:
    """Refuse a ``--workers`` below 1, or above :data:`MAX_WORKERS_PER_CORE` per core of this machine.

    With a Dask ``scheduler`` the cluster's owner sizes it, and only the lower bound applies.

    Parameters
    ----------
    workers : int or None
        The option's value (None: the default, one per core).
    engine : str
        ``--engine`` (for the message).
    scheduler : str or None
        ``--scheduler`` (None: the workers are started on this machine).

    Raises
    ------
    InputError
        One line naming the option and the bound.
    """
    import os

    from pam_axis.errors import InputError

    if workers is None:
        return
    if workers < 1:
        raise InputError(f"--workers = {workers} is out of range: must be >= 1")
    cores = os.cpu_count() or 1
    if scheduler is None and workers > cores * MAX_WORKERS_PER_CORE:
        where = "a local Dask cluster" if engine == "dask" else "the local engine"
        raise InputError(
            f"--workers = {workers} is more than the {cores * MAX_WORKERS_PER_CORE} this machine has "
            f"cores for ({where}); give --scheduler to use a Dask cluster's workers"
        )
