"""``make bench``: run every benchmark (or those named) and write bench/results/.

    python -m bench               # all
    python -m bench tracking      # one
    python -m bench cli_timing    # teachrepeat --help start-up time
    python -m bench families      # the route x rover family (issue 13): the longest, tens of minutes
    python -m bench sensing       # families' routes over the switching target, steered by the true pose too
    python -m bench fields        # how much of the demo field's error repeats, flat and on a side hill (issue 30)
    python -m bench compute       # start-up, memory over a 2-hour pass, spline at 1e3-1e5 waypoints (issue 31)
    python -m bench --workers 1 tracking   # every bench's passes in N processes (default: every core)
    python -m bench field_day     # reverse, offsets, resume and join against forward on family routes (issue 29)
    python -m bench learning      # repeat --learn over a family of fields with repeatable disturbances (issue 30)
"""

from __future__ import annotations

import importlib
import sys
import time
from pathlib import Path

BENCHES = ("estimate", "tracking", "cli_timing", "families", "sensing", "fields", "field_day", "learning", "compute")  # sensing reads families.json
RESULTS = Path(__file__).resolve().parent / "results"


def main(argv: list[str]) -> int:
    from bench.common import take_workers

    names = take_workers(argv) or list(BENCHES)
    unknown = [n for n in names if n not in BENCHES]
    if unknown:
        print(f"bench: unknown benchmark(s) {', '.join(unknown)}; choose from {', '.join(BENCHES)}", file=sys.stderr)
        return 2
    RESULTS.mkdir(parents=True, exist_ok=True)
    failed = 0
    for name in names:
        t0 = time.monotonic()
        module = importlib.import_module(f"bench.{name}")
        ok = module.run(RESULTS)
        print(f"bench {name}: {'all targets met' if ok else 'some targets NOT met'} ({time.monotonic() - t0:.0f} s)")
        failed += 0 if ok else 1
    # A target not met is a finding to report, not a crash: exit 0 so the results are kept.
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
