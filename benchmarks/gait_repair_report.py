"""Repair Table 4-1's gait at several bounds and print before, after, time and the changes.

Run: python benchmarks/gait_repair_report.py [--bounds 5 10 20] [--iterations 25]
         [--trunk-bound 15] [--rate-hz 100] [-o repaired.json]

The figures of the README's "Gait repair" section come from this script.
"""

from __future__ import annotations

import argparse
import json
import sys

from robot_description import default_parameters
from server.gait_repair import RepairSettings, repair_gait
from server.gait_spec import default_gait


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--bounds", type=float, nargs="+", default=[5.0, 10.0, 20.0])
    parser.add_argument("--trunk-bound", type=float, default=RepairSettings.trunk_bound_deg)
    parser.add_argument("--iterations", type=int, default=RepairSettings.max_iterations)
    parser.add_argument("--rate-hz", type=float, default=100.0)
    parser.add_argument("-o", "--output", help="write the last repaired gait here (JSON)")
    args = parser.parse_args()
    params, gait = default_parameters(), default_gait()
    print(
        f"Table 4-1, trunk bound {args.trunk_bound:g}°, {args.iterations} iterations, "
        f"margins at {args.rate_hz:g} Hz"
    )
    print(
        "bound (°) | min margin before → after (mm) | worst at (s, interval) | "
        "ZMP inside before → after | angles changed | largest change (°) | walks | time (s)"
    )
    result = None
    for bound in args.bounds:
        settings = RepairSettings(
            bound_deg=bound, trunk_bound_deg=args.trunk_bound, max_iterations=args.iterations
        )
        result = repair_gait(params, gait, settings, rate_hz=args.rate_hz)
        b, a = result.before.summary, result.after.summary
        largest = max(result.changes, key=lambda c: abs(c.after_deg - c.before_deg), default=None)
        largest_text = (
            f"{largest.after_deg - largest.before_deg:+.1f} ({largest.label} {largest.row})"
            if largest
            else "—"
        )
        print(
            f"{bound:g} | {1000 * b['min_margin_m']:+.1f} → {1000 * a['min_margin_m']:+.1f} | "
            f"{a['min_margin_t_s']:.2f}, {a['min_margin_phase']} | "
            f"{100 * b['zmp_inside_fraction']:.0f} % → {100 * a['zmp_inside_fraction']:.0f} % | "
            f"{len(result.changes)} | {largest_text} | {result.evaluations} | "
            f"{result.seconds:.1f}",
            flush=True,
        )
    if args.output and result is not None:
        with open(args.output, "w", encoding="utf-8") as file:
            json.dump(result.gait.to_dict(), file, indent=2)
        print(f"wrote {args.output}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
