"""Keep only the mutants inside the named functions of a cosmic-ray session; the others are skipped.

A session of a whole module holds hundreds of mutants; on a shared machine one run covers the numeric core
of a module (e.g. ``mass_rls_update``) and leaves its constructors and messages out::

    python tests/mutation/keep_functions.py SESSION.sqlite update mass_rls_update

A mutant whose function cannot be named (module level) is skipped too.
"""

from __future__ import annotations

import sys

from cosmic_ray.work_db import WorkDB, use_db
from cosmic_ray.work_item import WorkerOutcome, WorkResult


def main(argv: list[str]) -> int:
    """Mark the pending mutants outside ``argv[1:]`` (function names) of session ``argv[0]`` skipped."""
    if len(argv) < 2:
        print(__doc__.strip().splitlines()[0], file=sys.stderr)
        return 2
    session, keep = argv[0], set(argv[1:])
    with use_db(session, WorkDB.Mode.open) as db:
        skipped = [
            item.job_id
            for item in db.pending_work_items
            if not any(spec.definition_name in keep for spec in item.mutations)
        ]
        db.set_multiple_results(skipped, WorkResult(WorkerOutcome.SKIPPED, output=f"outside {sorted(keep)}"))
        print(f"{len(skipped)} mutants skipped, {len(db.pending_work_items)} left")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
