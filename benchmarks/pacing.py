"""What the rig loop's pacing choices buy: a 2 ms pacer alone, sleep only or sleep + spin, collector on, off.

Each case ticks :class:`pam_axis.bridge.pacing.Pacer` for ``--ticks`` periods of 2 ms in this process and logs
how late each tick's wait ended (median, p99, p99.9, max, and the share later than 0.5 ms). Between ticks it
does a loop's per-sample Python work: a few hundred small objects made and dropped, some in reference cycles,
so that the collector has something to do when it is on. ``gc frozen`` is what ``pam-axis serve`` and
``control`` do (:func:`pam_axis.bridge.pacing.realtime_process`). The machine's steal time over each case is
printed: on a virtual machine, stalls of the host show as lateness that no choice inside can remove.

``--quick`` runs 500 ticks per case.
"""

from __future__ import annotations

import argparse
import gc
import sys
from typing import Any

import numpy as np

from benchmarks.common import add_output_args, fmt, machine_info, report
from pam_axis.bridge.pacing import Pacer, realtime_process

PERIOD_S = 0.002


def _steal_ticks() -> int:
    try:
        with open("/proc/stat") as fh:
            return int(fh.readline().split()[8])
    except (OSError, IndexError, ValueError):
        return 0


def _work(k: int) -> None:
    """Make a sample's worth of Python garbage, with reference cycles (so the collector has work)."""
    junk = []
    for i in range(300):
        a: dict[str, Any] = {"k": k, "i": i}
        a["self"] = a
        junk.append((a, float(i)))
    del junk


def _case(spin_s: float, frozen: bool, ticks: int) -> dict[str, float]:
    pacer = Pacer(PERIOD_S, spin_s)
    late = np.empty(ticks)
    steal0 = _steal_ticks()
    ctx = realtime_process() if frozen else None
    if ctx is not None:
        ctx.__enter__()
    try:
        pacer.start()
        for k in range(ticks):
            late[k] = pacer.wait(k)
            _work(k)
    finally:
        if ctx is not None:
            ctx.__exit__(None, None, None)
    gc.collect()
    ms = 1e3 * late
    return {
        "median_ms": float(np.median(ms)),
        "p99_ms": float(np.percentile(ms, 99)),
        "p999_ms": float(np.percentile(ms, 99.9)),
        "max_ms": float(ms.max()),
        "late_over_0_5_ms_share": float(np.mean(ms > 0.5)),
        "steal_s": (_steal_ticks() - steal0) / 100.0,
    }


def main(argv: list[str] | None = None) -> int:
    """Run the cases and print / write the table."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="500 ticks per case")
    parser.add_argument("--ticks", type=int, default=5000, help="ticks per case (default 5000: 10 s)")
    add_output_args(parser, "pacing")
    args = parser.parse_args(argv)
    ticks = 500 if args.quick else args.ticks
    cases = [
        ("sleep only, collector on", 0.0, False),
        ("sleep + 0.2 ms spin, collector on", 2e-4, False),
        ("sleep only, collector frozen and off", 0.0, True),
        ("sleep + 0.2 ms spin, collector frozen and off (serve)", 2e-4, True),
    ]
    rows, results = [], []
    for label, spin, frozen in cases:
        r = _case(spin, frozen, ticks)
        r.update(case=label, spin_s=spin, gc_frozen=frozen, ticks=ticks)
        results.append(r)
        rows.append([
            label, fmt(r["median_ms"], ".4f"), fmt(r["p99_ms"], ".3f"), fmt(r["p999_ms"], ".3f"),
            fmt(r["max_ms"], ".3f"), f"{100 * r['late_over_0_5_ms_share']:.2f} %", f"{r['steal_s']:.2f}",
        ])  # fmt: skip
    headers = ["pacer, 2 ms", "late median ms", "p99 ms", "p99.9 ms", "max ms", "> 0.5 ms late", "steal s"]
    note = f"{ticks} ticks of 2 ms per case, one after the other in one process."
    report(args, machine_info(), headers, rows, note, results)
    return 0


if __name__ == "__main__":
    sys.exit(main())
