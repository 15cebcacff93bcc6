"""Copy a cosmic-ray session with only its survivors pending, to run them against the tests as they are now.

The mutants killed before stay killed (tests are only added), those never run are skipped: the copy's score
is the score "after" on the mutants the first run reached::

    python tests/mutation/survivors_again.py SESSION.sqlite AFTER.sqlite
    cosmic-ray exec CONFIG.toml AFTER.sqlite
"""

from __future__ import annotations

import shutil
import sqlite3
import sys

from cosmic_ray.work_db import WorkDB, use_db
from cosmic_ray.work_item import WorkerOutcome, WorkResult


def main(argv: list[str]) -> int:
    """Write ``argv[1]``: session ``argv[0]`` with its survivors pending, its pending mutants skipped."""
    if len(argv) != 2:
        print(__doc__.strip().splitlines()[0], file=sys.stderr)
        return 2
    shutil.copyfile(argv[0], argv[1])
    with use_db(argv[1], WorkDB.Mode.open) as db:
        never = [item.job_id for item in db.pending_work_items]
        db.set_multiple_results(
            never, WorkResult(WorkerOutcome.SKIPPED, output="not run in the first session")
        )
    with sqlite3.connect(argv[1]) as con:  # the results of the survivors removed: pending again
        survived = con.execute("DELETE FROM work_results WHERE test_outcome = 'SURVIVED'").rowcount
    print(f"{survived} survivors pending again, {len(never)} mutants never run skipped")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
